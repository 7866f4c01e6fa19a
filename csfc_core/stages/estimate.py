"""The size of a job before the heavy stages, and the limits that refuse it instead of a hang.

A unit typo (``scallop = 1e-9``, ``radius = 1e-9``, ``shape = [200000, 200000]``)
would otherwise keep csfc busy for hours or end in an out-of-memory crash. Right
after the strip model is built, csfc samples the region (a 33 x 33 grid over its
bounds) and estimates from the strip widths there:

* **grid nodes**: ``sum dA / (w_u w_v)``, each node owning a patch as wide as
  the strips for feeds along the two parameter directions allow (for an
  explicit ``[grid] shape``: its node count);
* **CL poses**: the nodes plus the chord points of a path as long as the lower
  bound ``sum dA / w_max``, spaced by the chord step ``sqrt(8 delta / kappa)``
  of the largest curvature ``kappa`` (``delta``: the chord tolerance);
* **peak memory**: a base plus a cost per node and per pose, measured on
  csfc itself (:data:`BASE_MB`, :data:`NODE_BYTES`, :data:`POSE_BYTES`; the
  pose cost is the orientation stage's gouge check, which holds every pose's
  tool-bottom points at once).

A job over a ``[limits]`` key is refused with one line naming the field that
most likely holds the typo and the estimate, e.g. ``error: job.toml:
tolerance.scallop: this job needs about 3.1e+12 grid nodes (limit 5e+06);
loosen the tolerance or raise limits.max_nodes``.

Examples
--------
>>> e = Estimate(nodes=2_000, poses=10_000, memory_mb=700.0, area_mm2=100.0, length_mm=50.0,
...              strip_width_mm=(1.0, 2.0))
>>> check_limits(e, {"max_nodes": 1e6, "max_poses": 2e7, "max_memory_mb": 1e4}, scallop=0.1, radius=3.0,
...              shape=None, source="job.toml")
>>> check_limits(e, {"max_nodes": 1e3, "max_poses": 2e7, "max_memory_mb": 1e4}, scallop=0.1, radius=3.0,
...              shape=None, source="job.toml")
Traceback (most recent call last):
    ...
csfc_core.contracts.errors.InputError: job.toml: tolerance.scallop: this job needs about 2e+03 grid nodes (limit 1e+03); loosen the tolerance or raise limits.max_nodes
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import StripModel
from csfc_core.contracts.region import Region
from csfc_core.stages.strip import principal_curvatures

#: Memory model, measured with ``/usr/bin/time -f %M`` on ``csfc run`` of a 200 x 200 mm plane
#: (flat r = 3): ``csfc plugins`` alone peaks at 104 MB; ``--until grid`` with 160 000 and
#: 640 000 nodes at 230 and 616 MB (0.8 kB per node); ``--until orient`` with 24 311 and
#: 93 611 CL poses at 1.51 and 5.19 GB (53 kB per pose).
BASE_MB = 100.0
NODE_BYTES = 800.0
POSE_BYTES = 53_000.0
#: Sample points per side of the region's bounds.
SAMPLES = 33


@dataclass(frozen=True)
class Estimate:
    """How big the job will be (see the module docstring)."""

    nodes: float
    poses: float
    memory_mb: float
    area_mm2: float
    length_mm: float
    #: Smallest and largest strip width over the samples (mm).
    strip_width_mm: tuple[float, float]

    def as_report(self) -> dict[str, Any]:
        out = asdict(self)
        out["strip_width_mm"] = list(self.strip_width_mm)
        return out

    def describe(self) -> str:
        return (
            f"estimate: {self.nodes:.3g} grid nodes, {self.poses:.3g} CL poses, about {self.memory_mb:.0f} MB "
            f"(strip {self.strip_width_mm[0]:.3g}..{self.strip_width_mm[1]:.3g} mm, area {self.area_mm2:.4g} mm2)"
        )


def region_samples(region: Region) -> tuple[np.ndarray, np.ndarray, float, float]:
    """``(u, v, du, dv)``: the centres of a ``SAMPLES`` x ``SAMPLES`` grid over the region's bounds
    that lie in the region, and the grid's steps."""
    u0, v0, u1, v1 = region.bounds
    du, dv = (u1 - u0) / SAMPLES, (v1 - v0) / SAMPLES
    U, V = np.meshgrid(u0 + du * (np.arange(SAMPLES) + 0.5), v0 + dv * (np.arange(SAMPLES) + 0.5), indexing="ij")
    inside = region.contains(U, V)
    return U[inside], V[inside], du, dv


def estimate(strip: StripModel, region: Region, *, chord: float, shape: tuple[int, int] | None) -> Estimate:
    """The estimate for one job (strip model, region, chord tolerance, explicit grid shape)."""
    u, v, du, dv = region_samples(region)
    d = strip.surface.derivatives(u, v, order=1)
    dA = np.linalg.norm(np.cross(d.Su, d.Sv), axis=-1) * du * dv
    with np.errstate(all="ignore"):
        w_u = strip.width_uv(u, v, 1.0, 0.0)
        w_v = strip.width_uv(u, v, 0.0, 1.0)
        _, w_max = strip.best_direction(u, v, samples=12)
        ok = np.isfinite(w_u) & np.isfinite(w_v) & np.isfinite(w_max) & np.isfinite(dA)
        widths = np.concatenate([w_u[ok], w_v[ok], w_max[ok]])
        nodes = float(np.sum(dA[ok] / (w_u[ok] * w_v[ok])))
        length = float(np.sum(dA[ok] / w_max[ok]))
        step = _chord_step(strip, u[ok], v[ok], chord)
        poses = nodes + (length / step if step > 0 else math.inf)
    if shape is not None:
        nodes = float(shape[0]) * float(shape[1])
        poses = max(poses, nodes)
    memory = BASE_MB + (nodes * NODE_BYTES + poses * POSE_BYTES) / 1e6
    span = (float(widths.min()), float(widths.max())) if widths.size else (math.nan, math.nan)
    return Estimate(nodes, poses, memory, float(dA.sum()), length, span)


def _chord_step(strip: StripModel, u: np.ndarray, v: np.ndarray, chord: float) -> float:
    """The chord step ``sqrt(8 delta / kappa)`` of the largest curvature over the samples (inf when flat)."""
    if u.size == 0:
        return math.inf
    k1, k2 = principal_curvatures(strip.surface.fundamental_forms(u, v))
    kappa = np.maximum(np.abs(k1), np.abs(k2))
    kappa = float(np.nanmax(kappa)) if np.isfinite(kappa).any() else 0.0
    return math.sqrt(8.0 * chord / kappa) if kappa > 0 else math.inf


def default_memory_mb() -> float:
    """Half of this machine's RAM (MB): the default of ``limits.max_memory_mb``."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2e6
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not a POSIX system
        return 8_000.0


def check_limits(
    e: Estimate,
    limits: Mapping[str, Any],
    *,
    scallop: float,
    radius: float,
    shape: tuple[int, int] | None,
    source: str | None,
) -> None:
    """Raise :class:`InputError` naming the likely field when the estimate is over a limit."""
    # The typo is in the explicit shape if there is one, else in the smaller of tolerance and radius.
    if shape is not None:
        field, advice = "grid.shape", "use fewer nodes"
    elif radius < scallop:
        field, advice = "cutter.radius", "check the cutter radius (mm)"
    else:
        field, advice = "tolerance.scallop", "loosen the tolerance"
    memory_limit = limits["max_memory_mb"] or default_memory_mb()
    checks = (
        (e.nodes, limits["max_nodes"], "grid nodes", "max_nodes"),
        (e.poses, limits["max_poses"], "CL poses", "max_poses"),
        (e.memory_mb, memory_limit, "MB of memory", "max_memory_mb"),
    )
    for value, limit, what, key in checks:
        if not value <= limit:  # also catches NaN and infinity
            raise InputError(
                f"this job needs about {value:.2g} {what} (limit {limit:.2g}); {advice} or raise limits.{key}",
                source=source,
                field=field,
            )
