"""Flat-end cutter: Lee's machining-strip evaluation (docs/algorithms.md#strip-width-of-a-flat-end).

The bottom rim of radius ``r`` touches the surface at the CC point; swept
along the feed it leaves, in the cross-section plane, the lower arc of the
projected rim, the ellipse

    Y(t) = r [cos om cos t - cos lam sin om (1 - sin t)],
    Z(t) = r sin lam (1 - sin t)

(the CC point is ``t = pi/2``). The strip edge on each side is the first point
of the lower arc, scanned from ``t = pi/2`` towards the extreme points
``t0* = atan(cos lam tan om)`` (left, +y_l) and ``t1* = t0* + pi`` (right),
where the arc leaves the tolerance, i.e. crosses the virtual arc
``G(t) = kappa (Y^2 + Z^2 - h^2) - 2 (Z - h) = 0``. With no crossing on a side,
the extreme point bounds the strip there. Restricting the scan to the lower
arc is essential: a naive root search finds the far intersection. The width
is measured as arc length on the section (see :mod:`csfc_cutters._common`);
on a flat section that is the paper's ``w = |Y(t)|``.

The scan, the root and the half-widths are compiled, one point at a time
(:mod:`csfc_cutters.flat_kernel`): ``G`` is a trigonometric polynomial of degree
2 in ``t``, sampled from the CC point outwards on a fixed grid until it changes
sign, and the bracket is polished by a safeguarded Newton iteration in the
half-angle variable to 1e-12 of the bracket or until G is at rounding level.
Without tilt only one side is computed (symmetry).

Examples
--------
>>> from csfc_core.contracts.model import Cutter
>>> import numpy as np
>>> flat = FlatCutter(Cutter("flat", 3.0))
>>> wl, wr = flat.strip_halfwidths(0.0, 0.1, np.radians(5.0), 0.0)
>>> round(float(wl + wr), 2)   # closed form 2 r sqrt(1 - s^2), s = 1 - h / (r sin lam)
4.72
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from csfc_core.contracts.interfaces import CutterModel
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.schema import Schema

from ._common import LENGTH, RADIUS, as_float, pose_from_offsets
from .flat_kernel import lee_halfwidths


class FlatCutter(CutterModel):
    """Flat-end (cylindrical) cutter of radius ``r``."""

    name = "flat"
    description = "Flat-end cutter: Lee's machining strip of the inclined bottom rim."
    options = Schema([RADIUS, LENGTH])

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "FlatCutter":
        o = cls.options.validate(options, source=None, section="cutter")
        return cls(Cutter("flat", radius=o["radius"], corner_radius=0.0, length=o["length"]))

    @property
    def radius(self) -> float:
        return self.cutter.radius

    def strip_halfwidths(self, kappa: ArrayLike, scallop: float, lead: ArrayLike, tilt: ArrayLike):
        """Left and right strip widths (mm) as arc lengths on the surface section.

        NaN where the concave section is tighter than the cutter
        (``r kappa >= 1``): no inclination avoids gouging there.
        """
        kappa, lead, tilt = as_float(kappa, lead, tilt)
        shape = kappa.shape
        k, lam, om = kappa.ravel(), lead.ravel(), tilt.ravel()
        bad = ~(self.radius * k < 1.0) | ~np.isfinite(lam) | ~np.isfinite(om)
        if bad.any():  # keep the kernel's index arithmetic finite; masked below
            k, lam, om = (np.where(bad, 0.0, a) for a in (k, lam, om))
        wl, wr = lee_halfwidths(self.radius, k, float(scallop), lam, om)
        wl, wr = np.where(bad, np.nan, wl), np.where(bad, np.nan, wr)
        return wl.reshape(shape), wr.reshape(shape)

    def min_lead(self, k_max: ArrayLike) -> np.ndarray:
        """``asin(r k_max)`` for a concave section, 0 if convex, NaN if ``r k_max >= 1``.

        The rim then stays above the osculating surface in every direction
        (docs/algorithms.md#gouge-free-lead); the tilt does not change that, as ``Rz(om)``
        turns the whole pose about the normal through the CC point.
        """
        rk = self.radius * np.maximum(np.asarray(k_max, dtype=float), 0.0)
        with np.errstate(invalid="ignore"):
            return np.where(rk < 1.0, np.arcsin(np.minimum(rk, 1.0)), np.nan)

    def tool_pose(self, cc, normal, feed, lead, tilt):
        """Tip = centre of the bottom disc, ``cc - r e1`` (the rim point at t = pi/2 is the CC point)."""
        return pose_from_offsets(cc, normal, feed, lead, tilt, self.radius, 0.0)
