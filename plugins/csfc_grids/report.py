"""The grid report: size, cell quality and the scallop constraint, as plain JSON data.

Every generator stores ``grid_report(...)`` in ``grid.info["report"]``; the
pipeline copies it into the job report and the CLI prints it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from csfc_core.contracts.model import Grid

from .control import PairField, grid_pairs

#: How many of the worst violations the report lists.
WORST = 5


def grid_report(
    grid: Grid,
    strip,
    elapsed: float,
    *,
    families: str = "both",
    iterations: int | None = None,
    pairs: tuple[PairField, PairField] | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Summarise a grid for the user (JSON-serialisable).

    Parameters
    ----------
    grid : Grid
        The finished grid (parameters in ``U``, ``V``).
    strip : StripModel
        Supplies ``chord`` (W) and ``spacing_limit`` (T).
    elapsed : float
        Wall time of the generator in seconds.
    families : {"both", "xi", "eta"}
        Which node pairs the constraint applies to (see :mod:`.control`).
    iterations : int, optional
        Adaptation iterations the generator ran.
    pairs : (xi, eta), optional
        Pair fields already evaluated on this grid (saves the strip calls).
    extra : dict, optional
        Generator-specific entries, merged in last.

    Returns
    -------
    dict
        ``nodes``, ``cells`` (active / total), ``node_shape``,
        ``min_jacobian`` / ``max_jacobian`` (corner cross products over
        active cells, in (u, v) units), ``folded_cells``, ``pairs`` (checked),
        ``worst_ratio`` (largest W/T), ``violating_pairs``,
        ``pairs_without_strip`` (T undefined: no gouge-free orientation
        there; these cannot be fixed by the grid), ``feasible``,
        ``worst_violations`` (up to five, with the (u, v) of the chord
        midpoint, W and T in mm, the family and the node indices),
        ``iterations`` and ``time_s``.
    """
    if pairs is None:
        pairs = grid_pairs(grid.nodes(), grid.active, strip, families)
    report: dict[str, Any] = {
        **_cell_quality(grid),
        "families": families,
        **_constraint(*pairs),
        "iterations": None if iterations is None else int(iterations),
        "time_s": float(elapsed),
    }
    if extra:
        report.update(extra)
    return report


def _cell_quality(grid: Grid) -> dict[str, Any]:
    """Node and cell counts and the corner Jacobians of the active cells
    (the first entries of the report, in its order)."""
    active = grid.active
    J = grid.corner_jacobians().min(axis=0)
    # A node is active when one of the (up to four) cells around it is.
    node_active = np.zeros(grid.node_shape, bool)
    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
        node_active[di : di + active.shape[0], dj : dj + active.shape[1]] |= active
    Ja = J[active]
    return {
        "node_shape": [int(grid.node_shape[0]), int(grid.node_shape[1])],
        "nodes": int(node_active.sum()),
        "nodes_total": int(np.prod(grid.node_shape)),
        "cells": int(active.sum()),
        "cells_total": int(active.size),
        "min_jacobian": float(Ja.min()) if Ja.size else float("nan"),
        "max_jacobian": float(Ja.max()) if Ja.size else float("nan"),
        "folded_cells": int((J <= 0).sum()),
    }


def _constraint(xi: PairField, eta: PairField) -> dict[str, Any]:
    """The scallop constraint W <= T over both pair families, worst violations first."""
    records: list[dict[str, Any]] = []
    checked = 0
    violating = 0
    no_strip = 0
    worst_ratio = 0.0
    for name, field in (("xi", xi), ("eta", eta)):
        act = field.active
        checked += int(act.sum())
        no_strip += int((act & ~np.isfinite(field.T)).sum())
        if not np.any(act):
            continue
        family_worst, family_violating, family_records = _family_violations(name, field)
        worst_ratio = max(worst_ratio, family_worst)
        violating += family_violating
        records.extend(family_records)
    records.sort(key=lambda r: -r["ratio"])
    return {
        "pairs": checked,
        "worst_ratio": worst_ratio,
        "violating_pairs": violating,
        "pairs_without_strip": no_strip,
        "feasible": violating == 0,
        "worst_violations": records[:WORST],
    }


def _family_violations(name: str, field: PairField) -> tuple[float, int, list[dict[str, Any]]]:
    """Largest W/T, number of violations and the ``WORST`` worst ones of one
    family: per family, so that the report can list the worst of both."""
    act = field.active
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(act, field.W / field.T, -np.inf)
    bad = act & (field.W > field.T)
    records = []
    for flat in np.argsort(ratio, axis=None)[::-1][:WORST]:
        idx = np.unravel_index(flat, ratio.shape)
        if not bad[idx]:
            break
        i, j = int(idx[0]), int(idx[1])
        other = [i + 1, j] if name == "xi" else [i, j + 1]
        mid = 0.5 * (field.a[idx] + field.b[idx])
        records.append(
            {
                "family": name,
                "nodes": [[i, j], other],
                "uv": [float(mid[0]), float(mid[1])],
                "W_mm": float(field.W[idx]),
                "T_mm": float(field.T[idx]),
                "ratio": float(ratio[idx]),
            }
        )
    return float(ratio.max()), int(bad.sum()), records


def summary_line(report: dict[str, Any]) -> str:
    """One line for logs and progress messages.

    Examples
    --------
    >>> summary_line({"node_shape": [3, 4], "worst_ratio": 1.25, "violating_pairs": 2, "time_s": 0.5})
    '3x4 nodes, worst W/T 1.250, 2 violating pairs, 0.50 s'
    """
    nx, ny = report["node_shape"]
    return f"{nx}x{ny} nodes, worst W/T {report['worst_ratio']:.3f}, {report['violating_pairs']} violating pairs, {report['time_s']:.2f} s"
