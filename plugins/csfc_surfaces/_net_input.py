"""Checking a B-spline control net as a user wrote it (TOML, JSON or npz).

Every rule names the offending field, down to the row and point, so a user
with a 40 x 40 net sees ``job.toml: surface.control_points[7][3]: must be
[x, y, z] (3 numbers), got [1.0, 2.0]`` instead of a numpy broadcasting error.

Examples
--------
>>> net = check_net([1, 1], [0, 0, 1, 1], [0, 0, 1, 1],
...                 [[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]])
>>> net.degree, net.control_points.shape, net.weights is None
((1, 1), (2, 2, 3), True)
>>> check_net([1, 1], [0, 0, 1, 1], [0, 1, 0.5, 1],
...           [[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]], source="job.toml")
Traceback (most recent call last):
...
csfc_core.contracts.errors.InputError: job.toml: surface.knots_v: must be non-decreasing, knots_v[2] = 0.5 < knots_v[1] = 1
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError

FloatArray = NDArray[np.float64]

#: Largest control net accepted (rows x columns): a guard against typos such as 10**9.
MAX_POLES = 4_000_000


@dataclass(frozen=True)
class Net:
    """A checked tensor-product control net."""

    degree: tuple[int, int]
    knots_u: FloatArray
    knots_v: FloatArray
    control_points: FloatArray  # (n_u, n_v, 3)
    weights: FloatArray | None  # (n_u, n_v) or None for a polynomial B-spline


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def _describe(value: Any) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 50 else text[:47] + "..."


def _is_list(x: Any) -> bool:
    return isinstance(x, (list, tuple)) or (isinstance(x, np.ndarray) and x.ndim >= 1)


def _numeric_array(value: Any, ndim: int, fail) -> FloatArray | None:
    """``value`` as a float array if it is already a numeric ndarray of ``ndim`` dims, else None."""
    if not isinstance(value, np.ndarray):
        return None
    if value.dtype.kind not in "iuf":
        raise fail(f"must hold numbers, got an array of {value.dtype}")
    if value.ndim != ndim:
        raise fail(f"must be a {ndim}-dimensional array, got shape {value.shape}")
    return value.astype(float)


def check_degree(value: Any, *, source: str | None, field: str) -> tuple[int, int]:
    fail = _failer(source, field)
    items = list(value.tolist() if isinstance(value, np.ndarray) else value) if _is_list(value) else None
    if items is None or len(items) != 2:
        raise fail(f"must be [p, q] (the degrees in u and v), got {_describe(value)}")
    out = []
    for k, d in enumerate(items):
        if isinstance(d, float) and d.is_integer():
            d = int(d)  # JSON writers sometimes emit 3.0
        if not isinstance(d, (int, np.integer)) or isinstance(d, bool):
            raise fail(f"item {k}: must be an integer, got {_describe(d)}")
        if d < 1:
            raise fail(f"item {k}: must be >= 1, got {d}")
        out.append(int(d))
    return out[0], out[1]


def check_knots(value: Any, n: int, p: int, *, source: str | None, field: str, rows: str) -> FloatArray:
    """A knot vector for ``n`` control points of degree ``p``."""
    fail = _failer(source, field)
    t = _numeric_array(value, 1, fail)
    if t is None:
        if not _is_list(value):
            raise fail(f"must be a list of numbers, got {_describe(value)}")
        for k, x in enumerate(value):
            if not _is_number(x):
                raise fail(f"item {k}: must be a number, got {_describe(x)}")
        t = np.array(value, dtype=float)
    if not np.all(np.isfinite(t)):
        raise fail(f"item {int(np.flatnonzero(~np.isfinite(t))[0])}: must be finite")
    name = field.rsplit(".", 1)[-1]
    if len(t) != n + p + 1:
        raise fail(f"must have {rows} + degree + 1 = {n} + {p} + 1 = {n + p + 1} knots "
                   f"({n} control points, degree {p}), got {len(t)}")
    drops = np.flatnonzero(np.diff(t) < 0)
    if drops.size:
        k = int(drops[0]) + 1
        raise fail(f"must be non-decreasing, {name}[{k}] = {t[k]:g} < {name}[{k - 1}] = {t[k - 1]:g}")
    lo, hi = t[p], t[n]
    if not lo < hi:
        raise fail(f"the parametric domain [{name}[{p}], {name}[{n}]] = [{lo:g}, {hi:g}] is empty")
    values, counts = np.unique(t, return_counts=True)
    inner = (values > lo) & (values < hi)
    if np.any(counts[inner] > p):
        x, c = values[inner][counts[inner] > p][0], counts[inner][counts[inner] > p][0]
        raise fail(f"interior knot {x:g} is repeated {c} times, at most degree = {p} allowed "
                   "(more would make the surface discontinuous)")
    if np.count_nonzero(t <= lo) > p + 1 or np.count_nonzero(t >= hi) > p + 1:
        raise fail(f"an end knot is repeated more than degree + 1 = {p + 1} times "
                   "(a control point would have no influence)")
    return t


def check_points(value: Any, *, source: str | None, field: str) -> FloatArray:
    """A control net: n_u rows of n_v [x, y, z] points, shape (n_u, n_v, 3)."""
    fail = _failer(source, field)
    P = _numeric_array(value, 3, fail)
    if P is not None:
        if P.shape[2] != 3 or P.shape[0] == 0 or P.shape[1] == 0:
            raise fail(f"must have shape (n_u, n_v, 3), got {P.shape}")
    else:
        if not _is_list(value) or len(value) == 0:
            raise fail(f"must be a list of rows: n_u rows of n_v [x, y, z] points, got {_describe(value)}")
        first = value[0]
        if _is_list(first) and len(first) > 0 and all(_is_number(x) for x in first):
            raise fail("must be n_u rows of n_v [x, y, z] points (a list of lists of points), "
                       "got a single list of points")
        n_v = None
        for i, row in enumerate(value):
            if not _is_list(row) or len(row) == 0:
                raise _failer(source, f"{field}[{i}]")(f"must be a non-empty list of [x, y, z] points, got {_describe(row)}")
            if n_v is None:
                n_v = len(row)
            elif len(row) != n_v:
                raise _failer(source, f"{field}[{i}]")(f"has {len(row)} points, row 0 has {n_v}: every row needs n_v points")
            for j, point in enumerate(row):
                if not (_is_list(point) and len(point) == 3 and all(_is_number(c) for c in point)):
                    raise _failer(source, f"{field}[{i}][{j}]")(f"must be [x, y, z] (3 numbers), got {_describe(point)}")
        P = np.array(value, dtype=float)
    if P.shape[0] * P.shape[1] > MAX_POLES:
        raise fail(f"has {P.shape[0]} x {P.shape[1]} points, more than {MAX_POLES}")
    bad = ~np.all(np.isfinite(P), axis=-1)
    if np.any(bad):
        i, j = np.argwhere(bad)[0]
        raise _failer(source, f"{field}[{i}][{j}]")("has non-finite coordinates")
    return P


def check_weights(value: Any, shape: tuple[int, int], *, source: str | None, field: str) -> FloatArray:
    """NURBS weights, one positive number per control point."""
    fail = _failer(source, field)
    W = _numeric_array(value, 2, fail)
    if W is None:
        if not _is_list(value):
            raise fail(f"must be n_u rows of n_v numbers, got {_describe(value)}")
        if len(value) != shape[0]:
            raise fail(f"must have n_u = {shape[0]} rows like control_points, got {len(value)}")
        for i, row in enumerate(value):
            where = _failer(source, f"{field}[{i}]")
            if not _is_list(row):
                raise where(f"must be a list of {shape[1]} numbers, got {_describe(row)}")
            if len(row) != shape[1]:
                raise where(f"has {len(row)} weights, control_points has n_v = {shape[1]} points per row")
            for j, w in enumerate(row):
                if not _is_number(w):
                    raise _failer(source, f"{field}[{i}][{j}]")(f"must be a number, got {_describe(w)}")
        W = np.array(value, dtype=float)
    elif W.shape != shape:
        raise fail(f"must have shape (n_u, n_v) = {shape} like control_points, got {W.shape}")
    bad = ~(np.isfinite(W) & (W > 0))
    if np.any(bad):
        i, j = np.argwhere(bad)[0]
        raise _failer(source, f"{field}[{i}][{j}]")(f"must be > 0 and finite, got {W[i, j]:g}")
    return W


def check_net(degree: Any, knots_u: Any, knots_v: Any, control_points: Any, weights: Any = None, *,
              source: str | None = None, prefix: str = "surface") -> Net:
    """Check every part of a net; errors name ``prefix.<key>`` (prefix may be empty)."""
    def f(key: str) -> str:
        return f"{prefix}.{key}" if prefix else key

    p, q = check_degree(degree, source=source, field=f("degree"))
    P = check_points(control_points, source=source, field=f("control_points"))
    n_u, n_v = P.shape[:2]
    for n, d, axis, key in ((n_u, p, "u", "control_points"), (n_v, q, "v", "control_points[0]")):
        if n < d + 1:
            raise InputError(f"has {n} points along {axis}, degree {d} needs at least {d + 1}",
                             source=source, field=f(key))
    tu = check_knots(knots_u, n_u, p, source=source, field=f("knots_u"), rows="n_u")
    tv = check_knots(knots_v, n_v, q, source=source, field=f("knots_v"), rows="n_v")
    W = None if weights is None else check_weights(weights, (n_u, n_v), source=source, field=f("weights"))
    return Net((p, q), tu, tv, P, W)


def _failer(source: str | None, field: str):
    def fail(reason: str) -> InputError:
        return InputError(reason, source=source, field=field or None)

    return fail
