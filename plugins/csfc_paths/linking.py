"""Air moves between path pieces: retract, rapid at a safe height, plunge.

A piece ends on the surface; the tool lifts straight up (+z of the part) to
the safe plane, traverses in rapid at that height to above the start of the
next piece and plunges down onto it. The safe plane is ``safe_height`` mm
above the highest surface point of the grid, so a rapid never crosses the
part. (Orientation is not known yet when paths are planned: the lift is
along +z, the usual clearance-plane convention of 3- and 5-axis CAM.)

Examples
--------
>>> import numpy as np
>>> air_points(np.array([0.0, 0.0, 1.0]), np.array([5.0, 0.0, 2.0]), 10.0).tolist()
[[0.0, 0.0, 10.0], [5.0, 0.0, 10.0]]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.schema import NUMBER, Option

FloatArray = NDArray[np.float64]

SAFE_HEIGHT = Option(
    "safe_height",
    NUMBER,
    "Height of the rapid plane above the highest surface point; pieces of a path that are "
    "not adjacent on the surface are joined by retract, rapid and plunge moves through it.",
    default=5.0,
    unit="mm",
    gt=0,
)


def safe_z(points: FloatArray, safe_height: float) -> float:
    """z of the rapid plane: ``safe_height`` above the highest of ``points`` (..., 3)."""
    z = np.asarray(points, float)[..., 2]
    z = z[np.isfinite(z)]
    return float(z.max() + safe_height) if z.size else float(safe_height)


def air_points(p_from: FloatArray, p_to: FloatArray, z: float) -> FloatArray:
    """The retract point above ``p_from`` and the rapid point above ``p_to``, shape (2, 3).

    The moves arriving at them are RETRACT and RAPID; the move arriving at
    ``p_to`` itself is the PLUNGE.
    """
    out = np.array([p_from, p_to], dtype=float)
    out[:, 2] = z
    return out
