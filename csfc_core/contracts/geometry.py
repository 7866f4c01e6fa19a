"""Parametric surfaces S(u, v) and the differential geometry every stage needs.

A surface plugin implements one method, :meth:`Surface.derivatives`, which
returns S and its partial derivatives up to second order, vectorised over
arrays of parameters. Everything else (normal, fundamental forms, normal and
principal curvatures) is computed here once for all surface kinds.

Sign convention: curvatures are taken with respect to the unit normal
``n = Su x Sv / |Su x Sv|``, which points to the side the tool comes from.
A positive normal curvature means the surface bends towards the tool
(concave, e.g. the inside of a bowl); negative means convex.

Examples
--------
A paraboloid bowl ``z = (x^2 + y^2) / 2`` has curvature +1 at its bottom in
every direction:

>>> import numpy as np
>>> class Bowl(Surface):
...     domain = ((-1.0, 1.0), (-1.0, 1.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         o, l = np.zeros_like(u), np.ones_like(u)
...         S = np.stack([u, v, (u * u + v * v) / 2], -1)
...         Su, Sv = np.stack([l, o, u], -1), np.stack([o, l, v], -1)
...         Suu, Suv, Svv = np.stack([o, o, l], -1), np.stack([o, o, o], -1), np.stack([o, o, l], -1)
...         return Derivatives(S, Su, Sv, Suu, Suv, Svv)
>>> k1, k2, d1, d2 = Bowl().principal_curvatures(0.0, 0.0)
>>> float(k1), float(k2)
(1.0, 1.0)
>>> float(Bowl().normal_curvature(0.0, 0.0, 1.0, 0.0))
1.0
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

#: Below this |Su x Sv| (relative to |Su||Sv|) the parametrisation is singular.
SINGULAR_RELATIVE_AREA = 1e-12


@dataclass(frozen=True)
class Derivatives:
    """S and its partial derivatives at a batch of parameters; each (..., 3)."""

    S: FloatArray
    Su: FloatArray
    Sv: FloatArray
    Suu: FloatArray | None = None
    Suv: FloatArray | None = None
    Svv: FloatArray | None = None


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...i,...i->...", a, b)


class Surface(ABC):
    """A parametric surface over the rectangle ``domain = ((u0, u1), (v0, v1))``.

    Subclasses set :attr:`domain` and implement :meth:`derivatives`. A surface
    read from CAD may also carry its own trimming loops as :attr:`trim_region`.
    """

    domain: tuple[tuple[float, float], tuple[float, float]]
    #: Trimming loops that come with the surface (STEP/IGES faces), else None.
    trim_region: "Region | None" = None
    #: Human-readable origin used in error messages (e.g. ``"job.toml: surface"``).
    origin: ClassVar[str] = "surface"

    @abstractmethod
    def derivatives(self, u: ArrayLike, v: ArrayLike, order: int = 2) -> Derivatives:
        """Return S (order 0), plus Su, Sv (order >= 1), plus Suu, Suv, Svv (order 2).

        ``u`` and ``v`` broadcast together; every returned array has shape
        ``broadcast(u, v).shape + (3,)``. Su and Sv are always returned.
        """

    # -- points and frames -------------------------------------------------
    def point(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """S(u, v), shape (..., 3), in millimetres."""
        return self.derivatives(u, v, order=0).S

    def normal(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Unit normal ``Su x Sv / |Su x Sv|``, shape (..., 3)."""
        d = self.derivatives(u, v, order=1)
        return _unit_normal(d)

    def first_fundamental_form(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(E, F, G) = (Su.Su, Su.Sv, Sv.Sv)."""
        d = self.derivatives(u, v, order=1)
        return _dot(d.Su, d.Su), _dot(d.Su, d.Sv), _dot(d.Sv, d.Sv)

    def second_fundamental_form(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(L, M, N) = (Suu.n, Suv.n, Svv.n) with the unit normal n."""
        d = self.derivatives(u, v, order=2)
        n = _unit_normal(d)
        return _dot(d.Suu, n), _dot(d.Suv, n), _dot(d.Svv, n)

    def fundamental_forms(self, u: ArrayLike, v: ArrayLike) -> "LocalGeometry":
        """Everything at once (one derivative evaluation): see :class:`LocalGeometry`."""
        return LocalGeometry.from_derivatives(self.derivatives(u, v, order=2))

    # -- curvature ------------------------------------------------------------
    def normal_curvature(self, u: ArrayLike, v: ArrayLike, du: ArrayLike, dv: ArrayLike) -> FloatArray:
        """Normal curvature in the tangent direction ``du Su + dv Sv``.

        ``II(d, d) / I(d, d)`` in 1/mm; positive where the surface bends
        towards the normal (concave as seen by the tool).
        """
        return self.fundamental_forms(u, v).normal_curvature(du, dv)

    def principal_curvatures(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(k1, k2, d1, d2): k1 >= k2 and their unit 3-D tangent directions."""
        g = self.fundamental_forms(u, v)
        return g.principal()


@dataclass(frozen=True)
class LocalGeometry:
    """Derivatives, normal and both fundamental forms at a batch of points."""

    d: Derivatives
    n: FloatArray
    E: FloatArray
    F: FloatArray
    G: FloatArray
    L: FloatArray
    M: FloatArray
    N: FloatArray

    @classmethod
    def from_derivatives(cls, d: Derivatives) -> "LocalGeometry":
        if d.Suu is None or d.Suv is None or d.Svv is None:
            raise ValueError("second derivatives are required")
        n = _unit_normal(d)
        return cls(
            d,
            n,
            _dot(d.Su, d.Su),
            _dot(d.Su, d.Sv),
            _dot(d.Sv, d.Sv),
            _dot(d.Suu, n),
            _dot(d.Suv, n),
            _dot(d.Svv, n),
        )

    def normal_curvature(self, du: ArrayLike, dv: ArrayLike) -> FloatArray:
        """II(d, d) / I(d, d) for the parameter direction (du, dv)."""
        du, dv = np.asarray(du, float), np.asarray(dv, float)
        two = self.L * du * du + 2 * self.M * du * dv + self.N * dv * dv
        one = self.E * du * du + 2 * self.F * du * dv + self.G * dv * dv
        return two / one

    def tangent_to_parameters(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Parameter direction (du, dv) whose image du Su + dv Sv is the
        projection of the 3-D vector ``t`` onto the tangent plane."""
        t = np.asarray(t, float)
        a, b = _dot(t, self.d.Su), _dot(t, self.d.Sv)
        det = self.E * self.G - self.F * self.F
        return (self.G * a - self.F * b) / det, (self.E * b - self.F * a) / det

    def normal_curvature_3d(self, t: ArrayLike) -> FloatArray:
        """Normal curvature in the tangent direction of the 3-D vector ``t``."""
        du, dv = self.tangent_to_parameters(t)
        return self.normal_curvature(du, dv)

    def principal(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Principal curvatures k1 >= k2 and unit 3-D principal directions.

        ``(d1, d2, n)`` is a right-handed orthonormal frame; at umbilics
        (every direction principal) ``d1`` is along Su.
        """
        # The second fundamental form in the orthonormal tangent frame
        # e1 = Su/|Su|, e2 = n x e1 is the symmetric matrix [[a, b], [b, c]].
        # Its eigen-decomposition has no cancellation, unlike k = H +- sqrt(H^2 - K),
        # whose square root turns rounding into 1e-8 errors near umbilics.
        E, F, L, M, N = self.E, self.F, self.L, self.M, self.N
        det_i = E * self.G - F * F
        a = L / E
        b = (E * M - F * L) / (E * np.sqrt(det_i))
        c = (L * F * F - 2 * M * F * E + N * E * E) / (E * det_i)
        mean, half_gap = (a + c) / 2, np.hypot((a - c) / 2, b)
        theta = 0.5 * np.arctan2(2 * b, a - c)
        e1 = self.d.Su / np.sqrt(E)[..., None]
        e2 = np.cross(self.n, e1)
        cos, sin = np.cos(theta)[..., None], np.sin(theta)[..., None]
        return mean + half_gap, mean - half_gap, cos * e1 + sin * e2, cos * e2 - sin * e1


def _unit_normal(d: Derivatives) -> FloatArray:
    c = np.cross(d.Su, d.Sv)
    length = np.linalg.norm(c, axis=-1, keepdims=True)
    return c / np.where(length > 0, length, 1.0)


def singular_mask(d: Derivatives) -> NDArray[np.bool_]:
    """True where the normal vanishes or any value is not finite."""
    c = np.linalg.norm(np.cross(d.Su, d.Sv), axis=-1)
    scale = np.linalg.norm(d.Su, axis=-1) * np.linalg.norm(d.Sv, axis=-1)
    finite = np.all(np.isfinite(d.S), -1) & np.all(np.isfinite(d.Su), -1) & np.all(np.isfinite(d.Sv), -1)
    for extra in (d.Suu, d.Suv, d.Svv):
        if extra is not None:
            finite &= np.all(np.isfinite(extra), -1)
    return ~finite | ~(c > SINGULAR_RELATIVE_AREA * scale) | ~(scale > 0)


def uv_step(Su: FloatArray, Sv: FloatArray, vec: FloatArray) -> FloatArray:
    """The (u, v) step (..., 2) whose image ``du Su + dv Sv`` is nearest to the 3-D vector ``vec``
    (least squares: exact for a tangent vector)."""
    E, F, G = _dot(Su, Su), _dot(Su, Sv), _dot(Sv, Sv)
    a, b = _dot(Su, vec), _dot(Sv, vec)
    det = E * G - F * F
    return np.stack([(G * a - F * b) / det, (E * b - F * a) / det], axis=-1)
