"""Bull-nose (toroidal) cutter: radius ``R``, corner radius ``rc``.

Derivation of the cutting profile
---------------------------------
Below the plane of its corner centres, a bull-nose cutter is the Minkowski
sum of a flat disc of radius ``R0 = R - rc`` (the circle of corner centres,
``rc`` above the tip) and a ball of radius ``rc``. Projection along the feed
commutes with the Minkowski sum, so the swept cross-section is the projected
disc (an ellipse ``E``, exactly Lee's rim ellipse of radius ``R0``) thickened
by a disc of radius ``rc``. Its lower envelope is the parallel curve of the
lower arc of ``E`` at distance ``rc``:

    P(t) = E(t) + rc N(t),   N = unit outward normal of E,

from the lowest point (the CC point, ``t = pi/2``) to the extreme points
``t*`` of E, where N is horizontal (the equators of the corner torus). The
strip edge is the first crossing of ``P`` with the virtual arc, scanned
outwards from the CC point as for the flat end; with none, the extreme point
bounds the strip. Limits: ``rc = 0`` is Lee's flat-end strip and ``R0 = 0``
is a ball of radius ``R`` (E shrinks to a point and P sweeps a quarter circle),
so the model is continuous on ``0 <= rc <= R``.

At ``lam = 0`` the ellipse degenerates to a segment and N turns through 90
degrees at its ends in no time. The scan therefore stops a hair (``1e-7`` of
the arc) before ``t*`` and finishes with the corner's circular cap around the
extreme corner centre ``E(t*)``, swept by the normal angle from where the scan
stopped up to horizontal. The cap is all but empty for ``lam > 0`` (its start
is off the scan's end by at most ``1e-7 R0 sin lam``; its end, the extreme
point, is exact) and is the full quarter circle at ``lam = 0``, so the width
is continuous in ``lam`` as well. Samples are spaced geometrically towards
``t*`` so that the fast turn of N at small ``lam`` is resolved.

Gouging: the corner centres must clear the surface offset by ``rc``, whose
concave curvature is ``k / (1 - rc k)``; the flat-end rule for the disc of
radius ``R0`` on that offset gives ``lam_min = asin(R0 k / (1 - rc k))``,
possible only while ``R k < 1``.

Examples
--------
>>> from csfc_core.contracts.model import Cutter
>>> bull = BullCutter(Cutter("bull", 3.0, corner_radius=3.0))
>>> round(2 * float(bull.strip_halfwidths(0.0, 0.1, 0.1, 0.0)[0]), 3)   # the ball value
1.536
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import CutterModel
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.schema import NUMBER, REQUIRED, Option, Schema

from ._common import (
    LENGTH,
    RADIUS,
    FloatArray,
    as_float,
    check_length_covers,
    first_crossing,
    peak_along,
    pose_from_offsets,
    surface_arc,
    virtual_arc,
)

#: Fraction of the arc to t* left to the corner cap (see the module notes).
CAP_GAP = 1e-7
#: Scan of the ellipse part: uniform, plus geometric towards t*.
_ARC_FRACTIONS = np.unique(np.concatenate([np.linspace(0.0, 1.0, 41), 1.0 - 2.0 ** -np.arange(1.0, 25.0)]))
_CAP_FRACTIONS = np.linspace(0.0, 1.0, 33)
#: Points per batch (the scan holds a few (batch, samples) arrays).
CHUNK = 8192


def _check(table: dict[str, Any]) -> None:
    if table["corner_radius"] > table["radius"]:
        raise InputError(
            f"must be <= radius ({table['radius']:g} mm), got {table['corner_radius']:g}", field="corner_radius"
        )
    check_length_covers(table, table["corner_radius"], "corner radius")


class _Section:
    """Per-point data of one side of the profile in the cross-section plane."""

    def __init__(self, ring: float, corner: float, kappa, h: float, lead, tilt, side: int):
        self.ring, self.corner, self.kappa, self.h, self.side = ring, corner, kappa, h, side
        self.cl, self.sl = np.cos(lead), np.sin(lead)
        self.cw, self.sw = np.cos(tilt), np.sin(tilt)
        t0 = np.arctan2(self.cl * self.sw, self.cw)  # extreme point of the left side
        t_star = t0 if side > 0 else t0 + np.pi
        self.span = (1.0 - CAP_GAP) * (t_star - 0.5 * np.pi)

    def arc_point(self, index, g):
        """Profile point on the offset ellipse at fraction ``g`` of the scan."""
        t = 0.5 * np.pi + g * self.span[index, None]
        c, s = np.cos(t), np.sin(t)
        cl, sl, cw, sw = (a[index, None] for a in (self.cl, self.sl, self.cw, self.sw))
        y = cw * c - cl * sw * (1.0 - s)
        z = sl * (1.0 - s)
        ny, nz = sl * c, -cw * s + cl * sw * c
        length = np.hypot(ny, nz)
        ny, nz = ny / length, nz / length
        return self.ring * y + self.corner * ny, self.corner + self.ring * z + self.corner * nz

    def cap_start(self):
        """The cap: centred on the extreme corner centre E(t*), from the normal
        angle where the scan stopped to horizontal (exact extreme point)."""
        t = 0.5 * np.pi + self.span
        c, s = np.cos(t), np.sin(t)
        ny, nz = self.sl * c, -self.cw * s + self.cl * self.sw * c
        self.psi0 = np.arctan2(ny, -nz)  # angle of N from straight down, towards +y
        self.psi1 = np.full_like(self.psi0, 0.5 * np.pi * self.side)
        t = 0.5 * np.pi + self.span / (1.0 - CAP_GAP)
        c, s = np.cos(t), np.sin(t)
        self.cap_y = self.ring * (self.cw * c - self.cl * self.sw * (1.0 - s))
        self.cap_z = self.corner + self.ring * self.sl * (1.0 - s)

    def cap_point(self, index, g):
        psi = self.psi0[index, None] + g * (self.psi1 - self.psi0)[index, None]
        return self.cap_y[index, None] + self.corner * np.sin(psi), self.cap_z[index, None] - self.corner * np.cos(psi)

    def g_arc(self, index, g):
        Y, Z = self.arc_point(index, g)
        return virtual_arc(Y, Z, self.kappa[index, None], self.h)

    def g_cap(self, index, g):
        Y, Z = self.cap_point(index, g)
        return virtual_arc(Y, Z, self.kappa[index, None], self.h)

    def arc_measure(self, index, g):
        Y, Z = self.arc_point(index, g)
        return surface_arc(Y, Z, self.kappa[index, None])

    def cap_measure(self, index, g):
        Y, Z = self.cap_point(index, g)
        return surface_arc(Y, Z, self.kappa[index, None])


def torus_halfwidths(ring: float, corner: float, kappa, h: float, lead, tilt) -> list[FloatArray]:
    """Left and right half-widths of the bull-nose strip for 1-D inputs.

    The edge is the first crossing of the profile with the virtual arc; the
    half-width is the largest arc measure (polar angle about the section's
    centre) on the profile up to it (see :func:`~csfc_cutters._common.peak_along`).
    """
    out = []
    n = kappa.size
    for side in (1, -1):
        sec = _Section(ring, corner, kappa, h, lead, tilt, side)
        # One evaluation of the scan serves the crossing and the measure.
        Y, Z = sec.arc_point(np.arange(n), np.broadcast_to(_ARC_FRACTIONS, (n, len(_ARC_FRACTIONS))))
        k = kappa[:, None]
        g, on_arc = first_crossing(sec.g_arc, n, _ARC_FRACTIONS, sampled=virtual_arc(Y, Z, k, h))
        width = peak_along(
            sec.arc_measure, n, _ARC_FRACTIONS, np.where(on_arc, g, 1.0), sampled=surface_arc(Y, Z, k)
        )
        rest = np.flatnonzero(~on_arc)
        if rest.size:
            sec.cap_start()
            cap = _Sub(sec, rest)
            g_cap, _ = first_crossing(cap.g_cap, rest.size, _CAP_FRACTIONS)
            width[rest] = np.maximum(width[rest], peak_along(cap.cap_measure, rest.size, _CAP_FRACTIONS, g_cap))
        out.append(width)
    return out


class _Sub:
    """Restrict a section's cap evaluation to a subset of its rows."""

    def __init__(self, sec: _Section, rows):
        self.sec, self.rows = sec, rows

    def g_cap(self, index, g):
        return self.sec.g_cap(self.rows[index], g)

    def cap_measure(self, index, g):
        return self.sec.cap_measure(self.rows[index], g)


class BullCutter(CutterModel):
    """Bull-nose (torus) cutter: radius ``R`` and corner radius ``rc``, ``0 <= rc <= R``."""

    name = "bull"
    description = "Bull-nose (toroidal) cutter: offset of Lee's rim ellipse by the corner radius."
    options = Schema(
        [
            RADIUS,
            Option(
                "corner_radius",
                NUMBER,
                "Corner (torus tube) radius; 0 gives the flat-end strip, `radius` the ball-end strip.",
                REQUIRED,
                unit="mm",
                ge=0,
            ),
            LENGTH,
        ],
        check=_check,
    )

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "BullCutter":
        o = cls.options.validate(options, source=None, section="cutter")
        return cls(Cutter("bull", radius=o["radius"], corner_radius=o["corner_radius"], length=o["length"]))

    @property
    def radius(self) -> float:
        return self.cutter.radius

    @property
    def corner_radius(self) -> float:
        return self.cutter.corner_radius

    @property
    def ring_radius(self) -> float:
        """Radius ``R0 = R - rc`` of the circle of corner centres."""
        return max(self.cutter.radius - self.cutter.corner_radius, 0.0)

    def strip_halfwidths(self, kappa: ArrayLike, scallop: float, lead: ArrayLike, tilt: ArrayLike):
        """Left and right strip widths (mm) as arc lengths on the surface section."""
        kappa, lead, tilt = as_float(kappa, lead, tilt)
        shape = kappa.shape
        k, lam, om = kappa.ravel(), lead.ravel(), tilt.ravel()
        ok = (self.radius * k < 1.0) & np.isfinite(lam) & np.isfinite(om)
        wl, wr = np.full(k.shape, np.nan), np.full(k.shape, np.nan)
        idx = np.flatnonzero(ok)
        for start in range(0, idx.size, CHUNK):
            part = idx[start : start + CHUNK]
            wl[part], wr[part] = torus_halfwidths(
                self.ring_radius, self.corner_radius, k[part], float(scallop), lam[part], om[part]
            )
        return wl.reshape(shape), wr.reshape(shape)

    def min_lead(self, k_max: ArrayLike) -> np.ndarray:
        """``asin(R0 k / (1 - rc k))`` for concave ``k``, 0 if convex, NaN where ``R k >= 1``."""
        k = np.maximum(np.asarray(k_max, dtype=float), 0.0)
        fits = self.radius * k < 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            s = self.ring_radius * k / (1.0 - self.corner_radius * k)
            return np.where(fits, np.arcsin(np.clip(s, 0.0, 1.0)), np.nan)

    def tool_pose(self, cc, normal, feed, lead, tilt):
        """Tip = centre of the flat bottom: ``cc + rc n - R0 e1 - rc a``."""
        return pose_from_offsets(cc, normal, feed, lead, tilt, self.ring_radius, self.corner_radius)
