"""Ball-end cutter: exact step-over on convex, flat and concave sections.

The ball (radius ``r``) touches the surface section at the CC point, so its
centre is ``(0, r)`` in the cross-section plane whatever the lead and tilt:
ball widths do not depend on the orientation. The cusp is where the ball's
circle ``Y^2 + Z^2 = 2 r Z`` meets the virtual arc
``kappa (Y^2 + Z^2 - h^2) = 2 (Z - h)``; subtracting gives the cusp height in
closed form,

    Z = h (1 - kappa h / 2) / (1 - kappa r),    Y = sqrt(Z (2 r - Z)),

and the half-width is the arc length on the surface up to the cusp's foot
(:func:`~csfc_cutters._common.surface_arc`). This is the law-of-cosines
result of docs/algorithms.md#strip-width-of-a-ball-end (triangle surface centre - ball centre - cusp)
written without ``R = 1/kappa``, so it is continuous through ``kappa = 0``.
A cusp above the ball's equator (``Z > r``, a concave radius only slightly
larger than ``r``) is not on the cutting end: the equator point bounds the
strip there. On a convex section the strip ends where the polar angle about
the section's centre peaks, at the ball's tangent point from that centre,
if the cusp lies beyond it (a large scallop on a tight convex radius). A
concave radius ``<= r`` gouges whatever the orientation: NaN.

Examples
--------
>>> from csfc_core.contracts.model import Cutter
>>> ball = BallCutter(Cutter("ball", 3.0, corner_radius=3.0))
>>> [round(2 * float(ball.strip_halfwidths(k, 0.1, 0.0, 0.0)[0]), 3) for k in (0.0, -1 / 20, 1 / 20)]
[1.536, 1.429, 1.671]
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from csfc_core.contracts.interfaces import CutterModel
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.schema import Schema

from ._common import LENGTH, RADIUS, as_float, check_length_covers, pose_from_offsets, surface_arc


def _check(table: dict[str, Any]) -> None:
    check_length_covers(table, table["radius"], "radius")


class BallCutter(CutterModel):
    """Ball-end cutter of radius ``r``."""

    name = "ball"
    description = "Ball-end cutter: exact cusp-height step-over on curved sections."
    options = Schema([RADIUS, LENGTH], check=_check)

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "BallCutter":
        o = cls.options.validate(options, source=None, section="cutter")
        return cls(Cutter("ball", radius=o["radius"], corner_radius=o["radius"], length=o["length"]))

    @property
    def radius(self) -> float:
        return self.cutter.radius

    def strip_halfwidths(self, kappa: ArrayLike, scallop: float, lead: ArrayLike, tilt: ArrayLike):
        """Equal left and right widths (mm); ``lead`` and ``tilt`` only set the shape."""
        kappa, lead, tilt = as_float(kappa, lead, tilt)
        r, h = self.radius, float(scallop)
        fits = r * kappa < 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = h * (1.0 - 0.5 * kappa * h) / (1.0 - kappa * r)
        above_equator = ~(Z <= r)
        Z = np.where(above_equator, r, Z)
        # Convex section: the polar angle about its centre peaks where the ray
        # from the centre is tangent to the ball, cos psi = r |k| / (1 + r |k|);
        # a cusp beyond that point leaves the strip at the tangent point.
        tangent = np.where(kappa < 0, r / (1.0 + r * np.maximum(-kappa, 0.0)), np.inf)  # r (1 - cos psi)
        Z = np.minimum(Z, tangent)
        Y = np.sqrt(np.maximum(Z * (2.0 * r - Z), 0.0))
        w = np.where(fits & np.isfinite(lead) & np.isfinite(tilt), surface_arc(Y, Z, kappa), np.nan)
        return w, w.copy()

    def min_lead(self, k_max: ArrayLike) -> np.ndarray:
        """0 (a ball needs no inclination) where ``r k_max < 1``, NaN where it gouges."""
        k = np.asarray(k_max, dtype=float)
        return np.where(self.radius * k < 1.0, 0.0, np.nan)

    def tool_pose(self, cc, normal, feed, lead, tilt):
        """Tip = ball centre minus ``r`` along the axis; the centre is ``cc + r n``."""
        return pose_from_offsets(cc, normal, feed, lead, tilt, 0.0, self.radius)
