"""Tensor-product B-spline and NURBS surfaces, inline in the job or in a JSON/npz file.

A surface of degree (p, q) over knot vectors ``knots_u`` (n_u + p + 1 knots)
and ``knots_v`` (n_v + q + 1 knots) with control points ``P[i][j]`` and
optional weights ``w[i][j]`` (NURBS)::

    S(u, v) = sum_ij N_i,p(u) N_j,q(v) w_ij P_ij / sum_ij N_i,p(u) N_j,q(v) w_ij

The parametric domain is the knot span ``[knots_u[p], knots_u[-p-1]] x
[knots_v[q], knots_v[-q-1]]``; knot vectors need not be clamped. Evaluation
uses scipy's tensor-product B-splines (:class:`scipy.interpolate.NdBSpline`,
scipy >= 1.12), vectorised and exact for every derivative up to order 2. A NURBS surface is
evaluated in homogeneous coordinates (w P, w) and divided out with the quotient
rule, so its derivatives are exact too.

A file (``file = "net.json"`` or ``.npz``) holds the same keys (``degree``,
``knots_u``, ``knots_v``, ``control_points``, optional ``weights``); errors in
it name the file and the key.

Examples
--------
A bilinear patch is the bilinear interpolation of its four corners:

>>> s = BSplineSurface([1, 1], [0, 0, 1, 1], [0, 0, 2, 2],
...                    [[[0, 0, 0], [0, 10, 0]], [[10, 0, 0], [10, 10, 5]]])
>>> s.domain
((0.0, 1.0), (0.0, 2.0))
>>> s.point(0.5, 1.0).tolist()
[5.0, 5.0, 1.25]

A NURBS quarter circle of radius 10, extruded along z, is exactly circular:

>>> c = 2 ** -0.5
>>> arc = BSplineSurface([2, 1], [0, 0, 0, 1, 1, 1], [0, 0, 1, 1],
...                      [[[10, 0, 0], [10, 0, 5]], [[10, 10, 0], [10, 10, 5]], [[0, 10, 0], [0, 10, 5]]],
...                      weights=[[1, 1], [c, c], [1, 1]])
>>> x, y, z = arc.point(0.3, 0.5)
>>> round(float(x * x + y * y), 12)
100.0
"""

from __future__ import annotations

import difflib
import json
import os
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import LoadContext, SurfaceLoader
from csfc_core.contracts.schema import BOOLEAN, INTEGER, NUMBER, PATH, ListOf, Option, Schema, ValueType

from ._net_input import Net, check_net

FloatArray = NDArray[np.float64]

#: The keys of a control net, inline or in a file.
NET_KEYS = ("degree", "knots_u", "knots_v", "control_points", "weights")
#: Evaluation runs in slices of this many points to bound temporary memory.
CHUNK = 1 << 18


class BSplineSurface(Surface):
    """A tensor-product B-spline (or NURBS, with ``weights``) surface.

    Parameters
    ----------
    degree : (p, q)
        Degrees in u and v, each >= 1.
    knots_u, knots_v : sequence of float
        Full knot vectors, ``n_u + p + 1`` and ``n_v + q + 1`` values, non-decreasing.
    control_points : (n_u, n_v, 3) array_like
        ``n_u`` rows of ``n_v`` points (mm); row ``i`` goes with ``N_i,p(u)``.
    weights : (n_u, n_v) array_like, optional
        Positive NURBS weights; omitted for a polynomial B-spline.
    source, section : str, optional
        Where the net comes from, for error messages.
    """

    def __init__(self, degree: ArrayLike, knots_u: ArrayLike, knots_v: ArrayLike, control_points: ArrayLike,
                 weights: ArrayLike | None = None, *, source: str | None = None, section: str = "surface"):
        net = check_net(degree, knots_u, knots_v, control_points, weights, source=source, prefix=section)
        self._setup(net)
        self.origin = ": ".join(p for p in (source, section) if p)

    @classmethod
    def from_net(cls, net: Net, origin: str = "surface") -> "BSplineSurface":
        """Build from an already checked :class:`~._net_input.Net` (no second check)."""
        surface = cls.__new__(cls)
        surface._setup(net)
        surface.origin = origin
        return surface

    def _setup(self, net: Net) -> None:
        self.net = net
        p, q = net.degree
        tu, tv = net.knots_u, net.knots_v
        self.domain = ((float(tu[p]), float(tu[-p - 1])), (float(tv[q]), float(tv[-q - 1])))
        P = net.control_points
        if net.weights is None:
            coefficients = P
        else:
            # Homogeneous coordinates (w x, w y, w z, w): a polynomial spline in R^4.
            coefficients = np.concatenate([P * net.weights[..., None], net.weights[..., None]], axis=-1)
        # Imported here, not with the module: scipy.interpolate takes about half a
        # second to import, and every csfc command registers this plugin.
        from scipy.interpolate import NdBSpline

        # Extrapolating keeps values finite just outside the domain, where grid
        # generators and foot-point searches may probe.
        self._spline = NdBSpline((tu, tv), np.ascontiguousarray(coefficients), (p, q), extrapolate=True)

    # -- the net --------------------------------------------------------------
    @property
    def degree(self) -> tuple[int, int]:
        return self.net.degree

    @property
    def knots(self) -> tuple[FloatArray, FloatArray]:
        return self.net.knots_u, self.net.knots_v

    @property
    def control_points(self) -> FloatArray:
        return self.net.control_points

    @property
    def weights(self) -> FloatArray | None:
        return self.net.weights

    @property
    def is_rational(self) -> bool:
        return self.net.weights is not None

    def __repr__(self) -> str:
        kind = "NURBS" if self.is_rational else "B-spline"
        n_u, n_v = self.control_points.shape[:2]
        return f"BSplineSurface({kind}, degree={self.degree}, poles={n_u}x{n_v}, domain={self.domain})"

    def reversed_v(self) -> "BSplineSurface":
        """The same surface run backwards in v: ``S'(u, v) = S(u, v0 + v1 - v)``.

        Exact (the knots are mirrored and the columns reversed); it flips the
        normal ``Su x Sv`` and keeps the domain.
        """
        n = self.net
        (v0, v1) = self.domain[1]
        knots_v = (v0 + v1) - n.knots_v[::-1]
        W = None if n.weights is None else n.weights[:, ::-1].copy()
        flipped = Net(n.degree, n.knots_u, knots_v, n.control_points[:, ::-1].copy(), W)
        return BSplineSurface.from_net(flipped, self.origin)

    def to_dict(self) -> dict[str, Any]:
        """The net as JSON-ready lists (the inline job keys and the file format)."""
        out: dict[str, Any] = {
            "degree": list(self.degree),
            "knots_u": self.net.knots_u.tolist(),
            "knots_v": self.net.knots_v.tolist(),
            "control_points": self.control_points.tolist(),
        }
        if self.weights is not None:
            out["weights"] = self.weights.tolist()
        return out

    # -- evaluation -----------------------------------------------------------
    def derivatives(self, u: ArrayLike, v: ArrayLike, order: int = 2) -> Derivatives:
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        shape = u.shape
        xi = np.stack([u.ravel(), v.ravel()], axis=-1)
        wanted = [(0, 0), (1, 0), (0, 1)] + ([(2, 0), (1, 1), (0, 2)] if order >= 2 else [])
        out = np.empty((len(wanted), len(xi), 3))
        for start in range(0, len(xi), CHUNK):
            part = slice(start, start + CHUNK)
            values = [self._spline(xi[part], nu=nu) for nu in wanted]
            out[:, part] = _divide_weights(values) if self.is_rational else values
        return Derivatives(*(a.reshape(shape + (3,)) for a in out))


def _divide_weights(h: list[FloatArray]) -> list[FloatArray]:
    """Cartesian derivatives from homogeneous ones (A = w S, w): the quotient rule.

    ``h`` holds (A, w) stacked as (..., 4) for the derivative orders (0,0),
    (1,0), (0,1) and optionally (2,0), (1,1), (0,2).
    """
    A, w = [x[..., :3] for x in h], [x[..., 3:] for x in h]
    S = A[0] / w[0]
    Su = (A[1] - w[1] * S) / w[0]
    Sv = (A[2] - w[2] * S) / w[0]
    if len(h) == 3:
        return [S, Su, Sv]
    Suu = (A[3] - 2 * w[1] * Su - w[3] * S) / w[0]
    Suv = (A[4] - w[1] * Sv - w[2] * Su - w[4] * S) / w[0]
    Svv = (A[5] - 2 * w[2] * Sv - w[5] * S) / w[0]
    return [S, Su, Sv, Suu, Suv, Svv]


# ---------------------------------------------------------------------- loader
class _NestedList(ValueType):
    """A nested list checked in full by :mod:`._net_input` (which names row and point)."""

    def __init__(self, name: str):
        self.name = name

    def convert(self, value):
        if not isinstance(value, list):
            raise ValueError(f"must be {self.name}, got {type(value).__name__}")
        return value


def _check_inline_or_file(table: dict[str, Any]) -> None:
    given = [k for k in NET_KEYS if table[k] is not None]
    if table["file"] is not None:
        if given:
            raise InputError("give either file or the inline net, not both", field=given[0])
        return
    for key in NET_KEYS[:4]:
        if table[key] is None:
            raise InputError("is required (or give the net in a file: file = \"net.json\")", field=key)


def _net_options() -> list[Option]:
    return [
        Option("degree", ListOf(INTEGER, length=2), "Degrees [p, q] in u and v.", ge=1),
        Option("knots_u", ListOf(NUMBER), "Full knot vector in u: n_u + p + 1 non-decreasing values."),
        Option("knots_v", ListOf(NUMBER), "Full knot vector in v: n_v + q + 1 non-decreasing values."),
        Option("control_points", _NestedList("list of n_u rows of n_v [x, y, z] points"),
               "Control net: n_u rows (along u) of n_v points [x, y, z].", unit="mm"),
        Option("weights", _NestedList("list of n_u rows of n_v numbers"),
               "NURBS weights (> 0), one per control point; omit for a polynomial B-spline."),
    ]


class BSplineSurfaceLoader(SurfaceLoader):
    """The ``bspline`` surface kind (B-spline and NURBS)."""

    name: ClassVar[str] = "bspline"
    description: ClassVar[str] = "Tensor-product B-spline or NURBS surface, inline or from a JSON/npz file"
    options: ClassVar[Schema] = Schema(
        [
            Option("file", PATH, "JSON or npz file holding degree, knots_u, knots_v, control_points "
                   "and optionally weights (instead of the inline keys)."),
            *_net_options(),
            Option("flip_normal", BOOLEAN, "Reverse the surface normal (tool side) by running v backwards: "
                   "(u, v) in the job means S(u, v0 + v1 - v) of the net.", default=False),
        ],
        check=_check_inline_or_file,
    )

    def load(self, options: dict[str, Any], context: LoadContext) -> BSplineSurface:
        # Validated options carry None for keys not given: drop them before checking again.
        table = {k: val for k, val in options.items() if k != "kind" and val is not None}
        o = self.options.validate(table, source=context.source, section=context.section, base_dir=context.base_dir)
        if o["file"] is not None:
            data, source = read_net_file(o["file"], context)
            net = check_net(**data, source=source, prefix="")
        else:
            net = check_net(*(o[k] for k in NET_KEYS), source=context.source, prefix=context.section)
        surface = BSplineSurface.from_net(net, ": ".join(p for p in (context.source, context.section) if p))
        return surface.reversed_v() if o["flip_normal"] else surface


def shown_name(path: str | os.PathLike, base_dir: Path) -> str:
    """A file name as the user would write it: relative to the job's folder when inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path(base_dir).resolve()))
    except ValueError:
        return str(p)


def read_net_file(path: str, context: LoadContext) -> tuple[dict[str, Any], str]:
    """The net keys of a JSON or npz file, and the file's name for messages."""
    name = shown_name(path, context.base_dir)
    where = f"{context.section}.file" if context.section else "file"
    suffix = Path(path).suffix.lower()
    try:
        if suffix == ".json":
            with open(path, encoding="utf-8") as handle:
                data = json.load(handle)
            if not isinstance(data, dict):
                raise InputError(f"must hold a JSON object with the keys {', '.join(NET_KEYS)}", source=name)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                data = {k: archive[k] for k in archive.files}
        else:
            raise InputError(f"must be a .json or .npz file, got {Path(path).name!r}",
                             source=context.source, field=where)
    except FileNotFoundError:
        raise InputError(f"file not found: {name}", source=context.source, field=where) from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:  # json.JSONDecodeError is a ValueError
        raise InputError(f"cannot read {name}: {exc}", source=context.source, field=where) from None
    for key in data:
        if key not in NET_KEYS:
            close = difflib.get_close_matches(str(key), NET_KEYS, n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InputError(f"unknown key{hint}", source=name, field=key)
    for key in NET_KEYS[:4]:
        if key not in data:
            raise InputError("is required", source=name, field=key)
    return {k: data.get(k) for k in NET_KEYS}, name
