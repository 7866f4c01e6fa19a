"""Colour map of the remaining material on the part's x, y (mm), as PNG bytes.

The scale covers the measured range and the tolerance h (marked on the bar):
viridis up to h, a red ramp above it; gouges blue, uncut samples grey; z as
contours; the highest scallop (the verifier's sharpened maximum) marked and
labelled. Large sample grids are reduced by blocks for the picture, keeping
each block's highest value (a peak is never averaged away) and its gouges.
The drawing is :func:`csfc_core.output.plots.scallop_map_png`; the same input
gives the same bytes.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Largest number of cells per side of the picture's grid.
MAX_CELLS = 300


def _block_reduce(a: FloatArray, f: int, how) -> FloatArray:
    """``how`` over f x f blocks of ``a`` (padded with NaN)."""
    nu, nv = a.shape
    pu, pv = -(-nu // f) * f, -(-nv // f) * f
    padded = np.full((pu, pv), np.nan)
    padded[:nu, :nv] = a
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks (outside the region) stay NaN
        return how(padded.reshape(pu // f, f, pv // f, f), axis=(1, 3))


def picture_grid(u: FloatArray, v: FloatArray, grid: FloatArray, gouge_tolerance: float):
    """The sample grid reduced to at most :data:`MAX_CELLS` per side: block centres in (u, v) and
    each block's highest value, or a gouge value where the block has a gouge."""
    f = max(1, -(-max(grid.shape) // MAX_CELLS))
    if f == 1:
        return u, v, grid
    top = _block_reduce(grid, f, np.nanmax)
    low = _block_reduce(grid, f, np.nanmin)
    top = np.where(low < -gouge_tolerance, low, top)
    return _centres(u, f), _centres(v, f), top


def _centres(x: FloatArray, f: int) -> FloatArray:
    n = -(-len(x) // f) * f
    padded = np.concatenate([x, x[-1] + (x[1] - x[0] if len(x) > 1 else 1.0) * np.arange(1, n - len(x) + 1)])
    return padded.reshape(-1, f).mean(axis=1)


def scallop_png(
    u: FloatArray,
    v: FloatArray,
    grid: FloatArray,
    tolerance: float,
    *,
    gouge_tolerance: float = 1e-3,
    title: str = "",
    surface=None,
    peak: tuple[float, float, float] | None = None,
) -> bytes:
    """PNG of the remaining-material grid ``grid`` (nu, nv) over ``u`` x ``v``, drawn on the
    ``surface``'s x, y (mm; without a surface, x = u and y = v).

    ``grid`` holds NaN outside the region and +inf where uncut (the verifier's
    convention); ``peak`` = (u, v, height) is the maximum to mark (default: the grid's).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([[0.0, 0.05], [np.inf, -0.2]])
    >>> png = scallop_png(np.array([0.25, 0.75]), np.array([0.25, 0.75]), g, 0.1)
    >>> png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
    """
    from csfc_core.output.plots import scallop_map_png

    u, v, values = picture_grid(np.asarray(u, float), np.asarray(v, float), np.asarray(grid, float), gouge_tolerance)
    U, V = np.meshgrid(u, v, indexing="ij")
    if surface is not None:
        P = np.asarray(surface.point(U, V), dtype=float)
        X, Y, Z = P[..., 0], P[..., 1], P[..., 2]
        at = None if peak is None else np.asarray(surface.point(peak[0], peak[1]), dtype=float).ravel()
        peak_xy = None if at is None else (float(at[0]), float(at[1]), float(peak[2]))
    else:
        X, Y, Z = U, V, np.zeros_like(U)
        peak_xy = peak
    return scallop_map_png(X, Y, Z, values, tolerance, gouge_tolerance=gouge_tolerance, title=title, peak=peak_xy)
