"""Plain typed data that flows between the stages: cutter, grid, tool path, machine.

Units at these interfaces are millimetres and degrees; arrays inside hold
radians where an angle is stored (the field name says ``_rad``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------- cutter
@dataclass(frozen=True)
class Cutter:
    """Geometry of a milling cutter in the APT sense.

    ``kind`` names the cutter plugin (``"flat"``, ``"ball"``, ``"bull"`` or a
    third-party one). ``corner_radius`` is 0 for a flat end, equal to
    ``radius`` for a ball end, and in between for a bull nose (torus).

    Examples
    --------
    >>> Cutter("bull", radius=5.0, corner_radius=1.0).diameter
    10.0
    """

    kind: str
    radius: float
    corner_radius: float = 0.0
    length: float = 50.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius


# ----------------------------------------------------------------------- grid
@dataclass
class Grid:
    """A structured curvilinear grid of cutter-contact points in (u, v).

    ``U`` and ``V`` have shape ``(n_xi + 1, n_eta + 1)``: node ``(i, j)`` is
    ``(U[i, j], V[i, j])``; ``i`` runs along the first (xi) grid family.
    ``mask`` has shape ``(n_xi, n_eta)`` and is True for cells to machine
    (None: every cell). Cell ``(i, j)`` has corners ``(i, j), (i+1, j),
    (i+1, j+1), (i, j+1)``, counter-clockwise for a right-handed grid.

    Examples
    --------
    >>> g = Grid.uniform((0, 1), (0, 1), (3, 2))
    >>> g.node_shape, g.cell_shape
    ((3, 2), (2, 1))
    >>> bool(g.corner_jacobians().min() > 0)
    True
    """

    U: FloatArray
    V: FloatArray
    mask: NDArray[np.bool_] | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.U = np.asarray(self.U, dtype=float)
        self.V = np.asarray(self.V, dtype=float)
        if self.U.shape != self.V.shape or self.U.ndim != 2 or min(self.U.shape) < 2:
            raise ValueError(f"U and V must be equal 2-D arrays of at least 2x2 nodes, got {self.U.shape} and {self.V.shape}")
        if self.mask is not None:
            self.mask = np.asarray(self.mask, dtype=bool)
            if self.mask.shape != self.cell_shape:
                raise ValueError(f"mask must have the cell shape {self.cell_shape}, got {self.mask.shape}")

    @classmethod
    def uniform(cls, u_range: tuple[float, float], v_range: tuple[float, float], nodes: tuple[int, int]) -> "Grid":
        """An iso-parametric grid with ``nodes = (n_u, n_v)`` nodes."""
        u = np.linspace(u_range[0], u_range[1], nodes[0])
        v = np.linspace(v_range[0], v_range[1], nodes[1])
        U, V = np.meshgrid(u, v, indexing="ij")
        return cls(U, V)

    @property
    def node_shape(self) -> tuple[int, int]:
        return self.U.shape  # type: ignore[return-value]

    @property
    def cell_shape(self) -> tuple[int, int]:
        return (self.U.shape[0] - 1, self.U.shape[1] - 1)

    @property
    def active(self) -> NDArray[np.bool_]:
        """Cell mask with None expanded to all True."""
        return np.ones(self.cell_shape, bool) if self.mask is None else self.mask

    def nodes(self) -> FloatArray:
        """Node parameters, shape (n_xi + 1, n_eta + 1, 2)."""
        return np.stack([self.U, self.V], axis=-1)

    def cell_centres(self) -> FloatArray:
        """Mean of each cell's four corners in (u, v), shape (n_xi, n_eta, 2)."""
        P = self.nodes()
        return 0.25 * (P[:-1, :-1] + P[1:, :-1] + P[1:, 1:] + P[:-1, 1:])

    def corner_jacobians(self) -> FloatArray:
        """Cross products of the four corner triangles of every cell, shape (4, n_xi, n_eta).

        A cell is strictly convex (not folded) exactly when all four are > 0.
        """
        P = self.nodes()
        p00, p10, p11, p01 = P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]

        def cross(a: FloatArray, b: FloatArray) -> FloatArray:
            return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

        return np.stack(
            [
                cross(p10 - p00, p01 - p00),
                cross(p11 - p10, p00 - p10),
                cross(p01 - p11, p10 - p11),
                cross(p00 - p01, p11 - p01),
            ]
        )

    def folded_cells(self) -> NDArray[np.bool_]:
        """True for active cells with a non-positive corner Jacobian."""
        return (self.corner_jacobians().min(axis=0) <= 0) & self.active

    def quality(self) -> dict[str, float]:
        """Min/max corner Jacobian over active cells and their ratio."""
        J = self.corner_jacobians().min(axis=0)[self.active]
        if J.size == 0:
            return {"min_jacobian": float("nan"), "max_jacobian": float("nan")}
        return {"min_jacobian": float(J.min()), "max_jacobian": float(J.max())}


# ------------------------------------------------------------------- tool path
class MoveKind(IntEnum):
    """How the tool arrives at a point of a :class:`Toolpath`."""

    RAPID = 0  #: positioning move in the air, G0
    PLUNGE = 1  #: feed move towards the part before cutting
    FEED = 2  #: cutting move on the surface
    RETRACT = 3  #: feed move away from the part after cutting


@dataclass
class Toolpath:
    """An ordered sequence of tool positions.

    Every array has one row per point. ``uv`` and ``points`` are the
    cutter-contact (CC) points; ``normals`` the unit surface normals there;
    ``feed`` the unit feed directions (tangent to the surface). ``kinds[k]``
    is the :class:`MoveKind` of the move that *arrives* at point ``k``.
    Orientation fills ``axes`` (unit tool axis, tip to spindle) and ``tips``
    (CL points: the tool tip, APT convention) and ``lead_rad``/``tilt_rad``.
    ``min_lead_rad`` is the least lead a path strategy asks for at a point
    (NaN: none; the passes round a hole ask for one, see the path plugins'
    boundary passes); orientation leans the tool at least that far.
    Points that are not on the surface (rapid and retract positions) have NaN
    ``uv``.
    """

    uv: FloatArray
    points: FloatArray
    normals: FloatArray
    feed: FloatArray
    kinds: NDArray[np.int8]
    axes: FloatArray | None = None
    tips: FloatArray | None = None
    lead_rad: FloatArray | None = None
    tilt_rad: FloatArray | None = None
    cells: NDArray[np.int64] | None = None
    min_lead_rad: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    #: The per-row fields besides ``points``.
    ROWS: ClassVar[tuple[str, ...]] = ("uv", "normals", "feed", "kinds", "axes", "tips", "lead_rad", "tilt_rad", "cells", "min_lead_rad")

    def __post_init__(self) -> None:
        n = len(self.points)
        for name in self.ROWS:
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"Toolpath.{name} has {len(value)} rows, points has {n}")

    def __len__(self) -> int:
        return len(self.points)

    def with_orientation(self, tips: FloatArray, axes: FloatArray, lead_rad: FloatArray, tilt_rad: FloatArray) -> "Toolpath":
        """A copy with CL points, tool axes, lead and tilt (tip before axis, as everywhere)."""
        return replace(self, tips=tips, axes=axes, lead_rad=lead_rad, tilt_rad=tilt_rad)

    def metrics(self, turn_threshold_deg: float = 30.0) -> dict[str, Any]:
        """Cutting and rapid length (mm), turns, turn-angle histogram, retracts.

        A turn is a change of direction larger than ``turn_threshold_deg``
        between consecutive feed segments. ``turn_length_mm`` is the feed
        length travelled while the CC point stays put: the tool turning about
        its contact point at a corner of the path (0 for a CC path), and
        ``turn_share`` its share of the cutting length.
        """
        P = self.tips if self.tips is not None else self.points
        seg = np.diff(P, axis=0)
        length = np.linalg.norm(seg, axis=1)
        arrive = self.kinds[1:]
        cutting = arrive == MoveKind.FEED
        rapid = arrive == MoveKind.RAPID
        angles = np.empty(0)
        if len(seg) >= 2:
            a, b = seg[:-1], seg[1:]
            both = cutting[:-1] & cutting[1:] & (length[:-1] > 0) & (length[1:] > 0)
            cosang = np.einsum("ij,ij->i", a[both], b[both]) / (length[:-1][both] * length[1:][both])
            angles = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
        hist, edges = np.histogram(angles, bins=np.arange(0.0, 181.0, 15.0))
        with np.errstate(invalid="ignore"):
            stays = np.linalg.norm(np.diff(self.points, axis=0), axis=1) <= 1e-9
        return {
            "points": int(len(P)),
            "cutting_length_mm": float(length[cutting].sum()),
            "rapid_length_mm": float(length[rapid].sum()),
            "other_length_mm": float(length[~cutting & ~rapid].sum()),
            "turn_length_mm": float(length[cutting & stays].sum()),
            "turn_share": float(length[cutting & stays].sum() / length[cutting].sum()) if cutting.any() else 0.0,
            "turns": int(np.count_nonzero(angles > turn_threshold_deg)),
            "turn_histogram_deg": {"edges": edges.tolist(), "counts": hist.tolist()},
            "retracts": int(np.count_nonzero(self.kinds == MoveKind.RETRACT)),
        }


def air_breaks(kinds: NDArray[np.integer]) -> NDArray[np.intp]:
    """Points reached by a rapid move: there a continuous rotary axis may be unwound by whole turns
    (the tool is in the air).

    Examples
    --------
    >>> air_breaks(np.array([MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED, MoveKind.RETRACT, MoveKind.RAPID]))
    array([4])
    """
    k = np.asarray(kinds)
    out = np.flatnonzero(k == MoveKind.RAPID)
    return out[out > 0]


# -------------------------------------------------------------------- machine
@dataclass(frozen=True)
class RotaryAxis:
    """A rotary axis: its letter, the machine axis it turns about, its limits.

    ``carrier`` is ``"table"`` (turns the part) or ``"head"`` (turns the tool).
    Limits are in degrees; ``None`` for a continuous axis.
    """

    letter: str
    about: str
    carrier: str
    limits_deg: tuple[float, float] | None


@dataclass(frozen=True)
class Machine:
    """A five-axis machine described as data (read from a machine TOML).

    ``chain`` names the kinematic chain understood by the machine plugin
    (e.g. ``"xyzac-trt"``); ``pivot`` and ``offsets`` are its parameters in
    mm. ``tcp`` is True when the controller runs tool-centre-point control.
    ``velocity`` and ``acceleration`` are the axis limits by letter (``X``,
    ``Y``, ``Z`` and the rotary letters): mm/min and mm/s^2 for linear axes,
    deg/min and deg/s^2 for rotary ones; an axis without an entry is not
    limited.
    """

    name: str
    chain: str
    rotary: tuple[RotaryAxis, ...]
    linear_limits_mm: dict[str, tuple[float, float]]
    pivot_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offsets_mm: dict[str, float] = field(default_factory=dict)
    tcp: bool = False
    description: str = ""
    velocity: dict[str, float] = field(default_factory=dict)
    acceleration: dict[str, float] = field(default_factory=dict)


@dataclass
class Poses:
    """Tool poses of ``N`` cutter-contact points, one row each (what orientation produces).

    ``points``, ``normals`` and ``feed`` are the CC point, the unit surface
    normal and the unit feed there; ``tips`` and ``axes`` the CL point (tool
    tip) and the unit tool axis; ``lead`` and ``tilt`` the inclination and the
    tilt in radians. Rows of points in the air are NaN.

    Examples
    --------
    >>> p = Poses.empty(3)
    >>> p.tips.shape, bool(np.isnan(p.lead).all())
    ((3, 3), True)
    """

    points: FloatArray
    normals: FloatArray
    feed: FloatArray
    tips: FloatArray
    axes: FloatArray
    lead: FloatArray
    tilt: FloatArray

    #: Field names in order; vectors have 3 columns, angles none.
    VECTORS: ClassVar[tuple[str, ...]] = ("points", "normals", "feed", "tips", "axes")
    ANGLES: ClassVar[tuple[str, ...]] = ("lead", "tilt")

    @classmethod
    def empty(cls, n: int) -> "Poses":
        """``n`` poses, every value NaN."""
        vectors = {name: np.full((n, 3), np.nan) for name in cls.VECTORS}
        return cls(**vectors, **{name: np.full(n, np.nan) for name in cls.ANGLES})

    def __len__(self) -> int:
        return len(self.tips)

    def fields(self) -> dict[str, FloatArray]:
        """The arrays by name, in field order."""
        return {name: getattr(self, name) for name in self.VECTORS + self.ANGLES}

    def assign(self, rows: NDArray[np.int_] | NDArray[np.bool_], other: "Poses") -> None:
        """Overwrite ``rows`` with the poses of ``other`` (in place)."""
        for name, column in self.fields().items():
            column[rows] = getattr(other, name)

    def take(self, rows: NDArray[np.int_] | NDArray[np.bool_]) -> "Poses":
        """The poses of ``rows``, copied."""
        return Poses(**{name: column[rows] for name, column in self.fields().items()})

    def gather(self, source_row: NDArray[np.int_]) -> "Poses":
        """One pose per entry of ``source_row``: that row's pose, NaN where it is negative."""
        keep = source_row >= 0
        picked = np.maximum(source_row, 0)
        return Poses(
            **{
                name: np.where(keep[:, None] if column.ndim == 2 else keep, column[picked], np.nan)
                for name, column in self.fields().items()
            }
        )
