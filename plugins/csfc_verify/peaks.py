"""Sharpen the extremes of a sampled field: pattern search in (u, v).

A cusp between two passes is a ridge with a V-shaped cross-section, so grid
samples miss its crest by up to half a spacing and underestimate the scallop
by ``spacing / 2`` times the flank slope (a third of the scallop for a ball
end at usual step-overs). Starting from the largest grid local maxima, each
point moves to the best of its 8 neighbours at half the grid step, then a
quarter, and so on, evaluating the true remaining material at every trial
point. The same search, with the sign flipped, finds the deepest gouge.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

_OFFSETS = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)], float)


def local_extremes(grid: FloatArray, sign: float, count: int, threshold: float) -> NDArray[np.intp]:
    """Flat indices (into ``grid``) of up to ``count`` cells where ``sign * grid``
    is a finite local maximum (over 8 neighbours) above ``threshold``, largest first.

    Examples
    --------
    >>> g = np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0], [2.0, 0.0, np.nan]])
    >>> local_extremes(g, +1.0, 5, 0.1).tolist()
    [6, 1]
    """
    score = np.where(np.isfinite(grid), sign * grid, -np.inf)
    padded = np.pad(score, 1, constant_values=-np.inf)
    nu, nv = score.shape
    is_max = np.isfinite(score) & (score > threshold)
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            if (a, b) != (0, 0):
                is_max &= score >= padded[1 + a : 1 + a + nu, 1 + b : 1 + b + nv]
    flat = np.flatnonzero(is_max)
    order = np.argsort(-score.ravel()[flat], kind="stable")
    return flat[order[:count]]


def climb(
    evaluate: Callable[[FloatArray], FloatArray],
    region: Region,
    uv: FloatArray,
    value: FloatArray,
    steps: tuple[float, float],
    sign: float,
    levels: int = 6,
) -> tuple[FloatArray, FloatArray]:
    """Maximise ``sign * evaluate(uv)`` by pattern search from each start.

    ``evaluate`` maps (m, 2) parameters to values (+inf or NaN: not usable).
    Returns the final points and their values; a point only moves to a
    strictly better one, so the values never get worse than ``value``.

    Examples
    --------
    >>> f = lambda p: -((p[:, 0] - 0.33) ** 2 + (p[:, 1] - 0.71) ** 2)
    >>> box = Region.whole_domain(((0.0, 1.0), (0.0, 1.0)))
    >>> uv, val = climb(f, box, np.array([[0.3, 0.7]]), f(np.array([[0.3, 0.7]])), (0.1, 0.1), +1.0)
    >>> bool(np.all(np.abs(uv - [0.33, 0.71]) < 0.1 / 2**6))
    True
    """
    uv = np.array(uv, float)
    score = sign * np.asarray(value, float)
    step0 = np.asarray(steps, float)
    K = len(uv)
    if K == 0:
        return uv, np.asarray(value, float)
    for level in range(1, levels + 1):
        step = step0 / 2.0**level
        for _ in range(3):  # a few moves per level: the start may be off by more than one step
            trial = (uv[:, None, :] + _OFFSETS[None] * step).reshape(-1, 2)
            inside = region.contains(trial[:, 0], trial[:, 1])
            got = np.full(len(trial), -np.inf)
            if inside.any():
                s = sign * evaluate(trial[inside])
                got[inside] = np.where(np.isfinite(s), s, -np.inf)
            got = got.reshape(K, len(_OFFSETS))
            pick = np.argmax(got, axis=1)
            top = got[np.arange(K), pick]
            better = top > score
            if not better.any():
                break
            uv[better] = trial.reshape(K, -1, 2)[better, pick[better]]
            score[better] = top[better]
    return uv, sign * score
