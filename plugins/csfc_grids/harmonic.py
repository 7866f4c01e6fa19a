"""The paper's scallop-adapted harmonic grid (Makhanov 2009, §2; docs/algorithms.md#grids).

Algorithm (§2.6), as implemented:

1. A coarse boundary-conforming convex grid: Coons patch of the four sides,
   smoothed until convex and inside. Its spacing is the widest strip, so it
   violates ``W <= T`` wherever strips are narrower (as the paper asks);
   ``shape`` fixes the node count instead.
2. Repeat up to ``adapt_iterations`` times: evaluate ``W`` and ``T`` on all
   active node pairs; stop when no pair violates; otherwise update the
   artificial derivatives ``f_u``, ``f_v`` per node by ``+lambda_plus`` /
   ``-lambda_minus`` from ``s_u``, ``s_v`` (clamped to ``[0, f_max]``) and
   minimise the discrete Eq. (1), ``G = I + p p^T`` (corrected cross term),
   with the infinite barrier, for ``minimise_iterations`` iterations.
3. Still violated: insert ``ceil(alpha_rel * n_add)`` lines per family,
   ``n_add`` from Eqs. (2)–(3) with the widest strip as divisor, by
   resampling the mapping and ``f_u``, ``f_v`` at the new uniform
   computational grid; go to 2 (at most ``refinements`` times).

The report lists the worst remaining violations when the budget ends.

Where the defaults depart from the literal paper, and why (measured with
``benchmarks/grids.py`` on the built-in examples; the node counts are in
docs/algorithms.md#grids, written from ``docs/measured/grids.json``):

* ``control = "aligned"``. With ``p = (f_u, f_v)`` literally (``"paper"``)
  both derivatives grow wherever both grid families are violated (all along
  Example 1's diagonal ridge); ``p`` then points along (1, 1), nearly along
  the ridge, and compressing the grid there *widens* the spacing across it,
  so the violation grows, ``f`` grows and the grid starves elsewhere: with
  Eq. (1) alone the literal variant ends its budget infeasible, on more than
  twice the nodes of the default. The harmonic functional is conformally invariant, so only the
  direction of ``p`` can move nodes; the aligned control keeps the paper's
  ``f_u``, ``f_v`` updates but points ``p`` along the direction where the
  strip is narrowest (from the strip model,
  :func:`~._common.narrow_direction`), with magnitude ``max(f_u, f_v)``
  times the strip anisotropy ``1 - T_narrow / T_wide`` (0 where the
  constraint is isotropic and no anisotropy can help). With the volume term
  below both controls converge, the aligned one on fewer nodes (Example 1,
  ``pocket``).
* ``volume_scale = 1``: the Brackbill–Saltzman volume term of the
  ``winslow`` generator is added. Being conformally invariant, Eq. (1)
  alone cannot make cells smaller in every direction, and the harmonic map
  has large cells at acute corners; the volume term fixes both (Example 1
  and ``blade`` need over a third fewer nodes with it; set 0 for the paper's
  functional alone).
* ``boundary = "equidistribute"``: boundary nodes are placed along each side
  by the strip width and held fixed (see :mod:`._common`).

* ``patience = k > 0``: a refinement stage ends after ``k`` adaptation steps
  without progress (no new fewest violating pairs, no new smallest total
  excess) instead of always running all ``adapt_iterations``. Measured
  before the swept strip (the figures are that run's): with 3,
  Example 1 takes 199 instead of 570 adaptation steps (grid stage 14 s ->
  5 s on 2 shared cores) and ends with 1218 instead of 1271 nodes, feasible;
  but the grid is less settled, and the Example 1 zigzag on it fails its
  verdict (max scallop 0.118 mm over the 0.11 mm limit, and a kinematic
  error of 0.54 mm near v = 1) where the full budget's grid passes. The
  default is therefore 0, the full budget per stage.

On Example 1 the harmonic grid needs the fewest nodes of the three
generators; on the irregular ``pocket`` and ``blade`` regions the masked
bounding-box iso-parametric grid needs fewer than any boundary-conforming
grid (``benchmarks/grids.py``; docs/algorithms.md#grids has the counts).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from csfc_core.contracts.interfaces import GridGenerator, GridRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.schema import BOOLEAN, NUMBER, STRING, Option, Schema

from ._common import AdaptiveLoop, Domain, narrow_direction, direction_options, minimiser_options, refinement_options, region_options, validated
from .control import node_excess, update_control
from .functional import Metric, corner_jacobians
from .minimise import Problem, minimise
from .winslow import node_weight


class HarmonicGrid(GridGenerator):
    """Adaptive harmonic grid: artificial control derivatives + track insertion."""

    name: ClassVar[str] = "harmonic"
    description: ClassVar[str] = "Scallop-adapted harmonic grid (the paper's Eq. 1 with artificial derivatives)."
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "lambda_plus",
                NUMBER,
                "Increment of f_u (f_v) at nodes whose xi (eta) neighbours are too far apart "
                "(a slope in scaled coordinates, mm/mm).",
                0.25,
                gt=0,
            ),
            Option("lambda_minus", NUMBER, "Decrement of f_u, f_v elsewhere (about lambda_plus / 10).", 0.025, ge=0),
            Option(
                "cross_term",
                BOOLEAN,
                "Keep the 2 f_u f_v cross term of Eq. (1) (G = I + p p^T); false: G = diag(1 + f_u^2, 1 + f_v^2).",
                True,
            ),
            Option(
                "control",
                STRING,
                "How f_u, f_v act: `aligned` (p along the direction where the strip is narrowest, |p| = "
                "max(f_u, f_v) times the strip anisotropy), `paper` (p = (f_u, f_v) as in Eq. 1) or `strip` "
                "(no feedback: p = sqrt((T_wide / T_narrow)^2 - 1) along that direction).",
                "aligned",
                choices=("aligned", "paper", "strip"),
            ),
            Option("f_max", NUMBER, "Upper clamp of f_u, f_v (keeps cells from degenerating).", 5.0, gt=0),
            Option(
                "volume_scale",
                NUMBER,
                "Weight of the Brackbill-Saltzman volume term lam_v sum w J^2 (strip weight of the `winslow` "
                "generator) added to Eq. (1); 0: the paper's functional alone.",
                1.0,
                ge=0,
            ),
            *refinement_options(adapt_default=25),
            *minimiser_options(),
            *direction_options(),
            *region_options(),
        ]
    )

    def generate(self, request: GridRequest) -> Grid:
        opts = validated(self.options, request)
        domain = Domain.build(request, opts)

        def adapt(state, pairs, domain: Domain, mask) -> int:
            return adapt_harmonic(state, pairs, domain, opts)

        def fields(shape):
            return {"f_u": np.zeros(shape), "f_v": np.zeros(shape)}

        return AdaptiveLoop(request, opts, adapt, fields, static=opts["control"] == "strip").run(domain)


def adapt_harmonic(state, pairs, domain: Domain, opts: dict[str, Any]) -> int:
    """One adaptation step: update the control, minimise Eq. (1). Returns minimiser iterations."""
    P = state.P
    control = opts["control"]
    # The strip's narrow direction at the nodes serves the control and the
    # volume weight alike: evaluated once per step.
    narrow = narrow_direction(domain, P) if control != "paper" or opts["volume_scale"] > 0 else None
    if control == "strip":
        dx, dy, t_narrow, t_wide = narrow
        m = np.sqrt(np.maximum((t_wide / t_narrow) ** 2 - 1.0, 0.0))
        p_u, p_v = m * dx, m * dy
    else:
        s_u, s_v = node_excess(*pairs, P.shape[:2])
        f_u, f_v = update_control(state.fields["f_u"], state.fields["f_v"], s_u, s_v, opts["lambda_plus"], opts["lambda_minus"])
        if opts["f_max"] is not None:
            f_u, f_v = np.minimum(f_u, opts["f_max"]), np.minimum(f_v, opts["f_max"])
        state.fields["f_u"], state.fields["f_v"] = f_u, f_v
    base = domain.base_metric(P)
    if control == "aligned":
        dx, dy, t_narrow, t_wide = narrow
        a = np.clip(1.0 - t_narrow / t_wide, 0.0, 1.0)
        m = a * np.maximum(f_u, f_v)
        p_u, p_v = m * dx, m * dy
    elif control == "paper":
        p_u, p_v = f_u, f_v
    metric = Metric.from_control(p_u, p_v, cross_term=opts["cross_term"], base=base)
    problem = Problem(metric)
    if opts["volume_scale"] > 0:
        w = node_weight(domain, P, "strip", narrow)
        problem = Problem(metric, w / w.mean(), opts["volume_scale"], float(corner_jacobians(P).mean()))
    functional = problem.functional(P.shape[:2])
    result = minimise(functional, state.layout, P, method=opts["method"], max_iter=opts["minimise_iterations"], ftol=opts["ftol"])
    state.P = result.P
    return result.iterations
