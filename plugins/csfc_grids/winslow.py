"""Adaptive Winslow / Brackbill–Saltzman grid with a weight from the strip model.

The functional is the discrete Winslow functional (smoothness, the
``G = I`` case of :mod:`.functional`) plus the Brackbill–Saltzman weighted
volume term ``lam_v Σ w J^2`` (docs/algorithms.md#brackbill-saltzman-volume-term), minimised with the same
barrier minimisers and sliding boundary nodes as the harmonic grid. The
volume term asks for cell areas ``J ∝ 1 / w``; with the default weight
``w = (T_ref / T)^2``, ``T`` the narrowest strip at the node and ``T_ref``
the widest over the grid, cells are sized like the square of the strip
width (an isotropic refinement, which the conformally invariant harmonic
functional cannot do). ``weight = "curvature"`` uses ``w = 1 + T_ref |k|``
(largest absolute principal curvature), the classic curvature-driven weight
of the paper's ref. 24. The weight is re-evaluated at the moving nodes every
adaptation step; the node count grows by Eqs. (2)–(3) like the harmonic
grid until ``W <= T`` holds (or ``shape`` fixes it).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from csfc_core.contracts.interfaces import GridGenerator, GridRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.schema import NUMBER, STRING, Option, Schema

from ._common import AdaptiveLoop, Domain, direction_options, minimiser_options, narrow_direction, refinement_options, region_options, validated
from .functional import corner_jacobians
from .minimise import Problem, minimise


class WinslowGrid(GridGenerator):
    """Winslow smoothness + Brackbill–Saltzman volume adaptivity."""

    name: ClassVar[str] = "winslow"
    description: ClassVar[str] = "Adaptive Winslow / Brackbill-Saltzman grid weighted by the strip width."
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "weight",
                STRING,
                "Weight of the volume term: `strip` (w = (T_ref / T)^2) or `curvature` (w = 1 + T_ref |k|).",
                "strip",
                choices=("strip", "curvature"),
            ),
            Option("volume_scale", NUMBER, "lam_v: strength of the volume (adaptivity) term against smoothness.", 1.0, ge=0),
            *refinement_options(adapt_default=4),
            *[o for o in minimiser_options() if o.name != "metric"],
            Option(
                "metric",
                STRING,
                "Coordinates of the functional: `scaled` (parameters scaled to mm) or `parametric` (raw u, v).",
                "scaled",
                choices=("scaled", "parametric"),
            ),
            *direction_options(),
            *region_options(),
        ]
    )

    def generate(self, request: GridRequest) -> Grid:
        opts = validated(self.options, request)
        domain = Domain.build(request, opts)

        def adapt(state, pairs, domain: Domain, mask) -> int:
            return adapt_winslow(state, domain, opts)

        return AdaptiveLoop(request, opts, adapt, lambda shape: {}, static=True).run(domain)


def node_weight(domain: Domain, P: np.ndarray, kind: str, narrow=None) -> np.ndarray:
    """The volume weight ``w >= 1`` at every node.

    ``narrow``: :func:`~._common.narrow_direction` of ``P`` when the caller
    has it already (it is the costly part: four strip evaluations per node).
    """
    _, _, t_narrow, _ = narrow_direction(domain, P) if narrow is None else narrow
    t_ref = float(np.nanmax(t_narrow))
    if kind == "strip":
        return (t_ref / t_narrow) ** 2
    uv = domain.uv(P)
    k1, k2, _, _ = domain.request.surface.principal_curvatures(uv[..., 0], uv[..., 1])
    return 1.0 + t_ref * np.maximum(np.abs(k1), np.abs(k2))


def adapt_winslow(state, domain: Domain, opts: dict[str, Any]) -> int:
    """One step: weights at the current nodes, then minimise. Returns minimiser iterations."""
    P = state.P
    w = node_weight(domain, P, opts["weight"])
    area = float(corner_jacobians(P).mean())
    problem = Problem(None, volume_weight=w / w.mean(), volume_scale=opts["volume_scale"], reference_area=area)
    result = minimise(problem.functional(P.shape[:2]), state.layout, P, method=opts["method"], max_iter=opts["minimise_iterations"], ftol=opts["ftol"])
    state.P = result.P
    return result.iterations
