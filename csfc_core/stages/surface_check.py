"""Reject surfaces that cannot be machined: non-finite values or a vanishing normal.

Every later stage divides by ``|Su x Sv|`` and by the first fundamental form,
so a surface must be finite with a well-defined normal everywhere in the
region. :func:`check_surface` samples the region densely (a regular grid over
its bounding box, kept where the region contains it, plus points along every
boundary loop) and names the first bad sample in the error.

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> class Cone(Surface):  # apex at u = 0, where Sv = 0
...     domain = ((0.0, 1.0), (0.0, 6.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         c, s, o = np.cos(v), np.sin(v), np.zeros_like(u)
...         return Derivatives(np.stack([u * c, u * s, u], -1), np.stack([c, s, o + 1], -1),
...                            np.stack([-u * s, u * c, o], -1), np.stack([o, o, o], -1),
...                            np.stack([-s, c, o], -1), np.stack([-u * c, -u * s, o], -1))
>>> check_surface(Cone(), None, source="job.toml")
Traceback (most recent call last):
...
csfc_core.contracts.errors.InputError: job.toml: surface: normal vanishes (Su x Sv = 0) at u=0, v=0 (and 128 other samples)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Derivatives, Surface, singular_mask
from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]


def sample_points(region: Region, samples: int = 129) -> tuple[FloatArray, FloatArray]:
    """(u, v) samples: a ``samples x samples`` grid inside the region plus its boundary.

    Boundary loops are sampled with about the grid spacing, vertices included,
    so singular edges (a cone apex, a sphere pole) are always hit.
    """
    u0, v0, u1, v1 = region.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, samples), np.linspace(v0, v1, samples), indexing="ij")
    inside = region.contains(U, V)
    us, vs = [U[inside]], [V[inside]]
    step = max(u1 - u0, v1 - v0) / (samples - 1)
    for loop in region.boundary_curves():
        edges = np.diff(loop, axis=0)
        pieces = np.maximum(np.ceil(np.hypot(edges[:, 0], edges[:, 1]) / step), 1).astype(int)
        t = np.concatenate([np.arange(n) / n for n in pieces])
        start = np.repeat(np.arange(len(edges)), pieces)
        points = loop[start] + t[:, None] * edges[start]
        us.append(points[:, 0])
        vs.append(points[:, 1])
    # Boundary samples of a rectangle repeat grid samples: count each point once.
    uv = np.unique(np.column_stack([np.concatenate(us), np.concatenate(vs)]), axis=0)
    return uv[:, 0], uv[:, 1]


def check_surface(surface: Surface, region: Region | None, *, source: str | None, samples: int = 129,
                  field: str = "surface") -> None:
    """Raise :class:`InputError` where the surface is non-finite or singular in the region.

    Parameters
    ----------
    surface : Surface
        The surface to check (with second derivatives, which curvature needs).
    region : Region or None
        The part to machine; None means the whole parametric domain.
    source, field : str
        Named in the error, e.g. ``job.toml: surface: ...``.
    samples : int
        Grid samples per parameter direction.
    """
    if region is None:
        region = Region.whole_domain(surface.domain)
    u, v = sample_points(region, samples)
    with np.errstate(all="ignore"):  # non-finite values are what we are looking for
        d = surface.derivatives(u, v, order=2)
        bad = singular_mask(d)
    if not np.any(bad):
        return
    # Report the most basic failure: values, then derivatives, then the normal.
    value_bad = ~np.all(np.isfinite(d.S), axis=-1)
    derivative_bad = ~_finite(d) & ~value_bad
    if np.any(value_bad):
        bad = value_bad
    elif np.any(derivative_bad):
        bad = derivative_bad
    where = np.flatnonzero(bad)
    k = where[np.lexsort((v[where], u[where]))[0]]  # report the sample with the smallest u, then v
    if value_bad[k]:
        values = ", ".join(f"{c} = {d.S[k, i]}" for i, c in enumerate("xyz") if not np.isfinite(d.S[k, i]))
        what = f"is not finite ({values})"
    elif derivative_bad[k]:
        what = "has non-finite derivatives (no normal or curvature)"
    else:
        what = "normal vanishes (Su x Sv = 0)"
    others = len(where) - 1
    more = f" (and {others} other sample{'s' if others != 1 else ''})" if others else ""
    raise InputError(f"{what} at u={u[k]:.6g}, v={v[k]:.6g}{more}", source=source, field=field)


def _finite(d: Derivatives) -> NDArray[np.bool_]:
    ok = np.ones(d.S.shape[:-1], bool)
    for a in (d.S, d.Su, d.Sv, d.Suu, d.Suv, d.Svv):
        if a is not None:
            ok &= np.all(np.isfinite(a), axis=-1)
    return ok
