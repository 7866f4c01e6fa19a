"""The ``adaptive-sfc`` strategy (after Anotaipaiboon & Makhanov 2005).

Cover-and-merge over the cell centres, as ``csfc``, but the merge costs
favour the locally optimal feed direction: the direction of the widest
machining strip, ``request.strip.best_direction(u, v)``.

Cost model (a reconstruction: the 2005 paper's weighting is not available)
-------------------------------------------------------------------------
At each cell the optimal 3-D feed is quantised to the grid family it is
closer to (the larger ``|cos|`` with the cell's xi or eta direction, taken
from its corner points). An edge between two neighbouring cells then weighs

    ``|e| * (1 + beta * m)``,   ``m`` = share of its two end cells whose
    optimal direction is *across* the edge (0, 1/2 or 1).

A merge replaces two edges of one family by two of the other, so with
Eq. (4) merges that create edges along the optimal direction become cheap
(``-2 beta |e|`` for a uniform field) and those that create edges across it
expensive. The minimum spanning tree therefore joins the circuits into long
straight two-row runs along the optimal direction inside each zone where
that direction is constant, and turns where it changes. ``beta = 0`` is the
plain ``csfc``. Reported lengths are true 3-D lengths; the cost-weighted
totals appear as ``weighted_*`` in ``info``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.schema import NUMBER, Option, Schema

from .csfc import COVER_MERGE_OPTIONS, CsfcStrategy, _check_start


def optimal_along_xi(request: PathRequest, uv: np.ndarray) -> np.ndarray:
    """(n, m) bool: the widest-strip feed at each cell centre is closer to the xi family."""
    grid = request.grid
    feed, _ = request.strip.best_direction(uv[..., 0], uv[..., 1])
    Pn = request.surface.point(grid.U, grid.V)
    e_xi = 0.5 * (Pn[1:, :-1] + Pn[1:, 1:] - Pn[:-1, :-1] - Pn[:-1, 1:])
    e_eta = 0.5 * (Pn[:-1, 1:] + Pn[1:, 1:] - Pn[:-1, :-1] - Pn[1:, :-1])

    def cos(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        den = np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
        return np.abs(np.einsum("...i,...i->...", a, b)) / np.where(den > 0, den, 1.0)

    return cos(feed, e_xi) >= cos(feed, e_eta)


class AdaptiveSfcStrategy(CsfcStrategy):
    """Cover-and-merge with merge costs that favour the widest-strip feed direction."""

    name: ClassVar[str] = "adaptive-sfc"
    description: ClassVar[str] = (
        "Adaptive SFC: cover-and-merge whose merge costs favour the locally optimal (widest-strip) feed direction."
    )
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "beta",
                NUMBER,
                "Extra cost factor of an edge that runs across the locally optimal feed direction "
                "(its weight is multiplied by 1 + beta).",
                default=1.0,
                ge=0,
            ),
            *COVER_MERGE_OPTIONS,
        ],
        check=_check_start,
    )

    def merge_weights(self, request, uv, P, w_xi, w_eta, opts) -> tuple[Any, Any, dict[str, Any]]:
        along_xi = optimal_along_xi(request, uv).astype(float)
        beta = opts["beta"]
        # Edge along xi is across the optimum at a cell whose optimum is eta, and vice versa.
        across_xi = 0.5 * ((1 - along_xi[:-1, :]) + (1 - along_xi[1:, :]))
        across_eta = 0.5 * (along_xi[:, :-1] + along_xi[:, 1:])
        active = request.grid.active
        info = {
            "beta": beta,
            "optimal_along_xi_share": float(along_xi[active].mean()),
        }
        return w_xi * (1 + beta * across_xi), w_eta * (1 + beta * across_eta), info
