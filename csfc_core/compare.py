"""``csfc compare``: one job, a matrix of grid generators x path strategies.

Each cell is an ordinary run of the job with ``[grid] generator`` and
``[path] strategy`` replaced; its own files go to ``DIR/<grid>-<strategy>/``.
The table (the paper's Table 1, extended) goes to ``compare.json``,
``compare.md`` and ``compare.csv``. Cells run in parallel processes; a cell
that fails is reported in its row and does not stop the others.
"""

from __future__ import annotations

import csv
import io
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import CsfcError
from .job import Job
from .output import OutputSet, json_bytes
from .registry import Registry, default_registry

#: The paper's Table 1 (mm), for the unimodal example.
PAPER_TABLE1 = {
    ("iso-parametric", "zigzag"): 4716.91,
    ("iso-parametric", "csfc"): 3066.87,
    ("harmonic", "zigzag"): 2557.74,
    ("harmonic", "csfc"): 2508.25,
}

COLUMNS = [
    ("grid", "grid"),
    ("strategy", "strategy"),
    ("path_length_mm", "path length (mm)"),
    ("ratio_to_bound", "length / bound"),
    ("turns", "turns"),
    ("retracts", "retracts"),
    ("grid_nodes", "grid nodes"),
    ("worst_ratio", "worst W/T"),
    ("compute_s", "compute (s)"),
    ("status", "status"),
]


@dataclass(frozen=True)
class Cell:
    grid: str
    strategy: str

    @property
    def folder(self) -> str:
        return f"{self.grid}-{self.strategy}"


def matrix(job: Job, registry: Registry, grids: list[str] | None, strategies: list[str] | None) -> list[Cell]:
    """The cells to run: CLI lists, else the job's ``[compare]``, else everything installed."""
    section = job["compare"]
    grids = grids or section["grids"] or registry.names("grid")
    strategies = strategies or section["strategies"] or registry.names("path")
    for kind, names in (("grid", grids), ("path", strategies)):
        for name in names:
            registry.get(kind, name)  # unknown names are input errors before anything runs
    return [Cell(g, s) for g in grids for s in strategies]


def _run_group(job: Job, grid_name: str, strategies: list[str]) -> list[tuple[dict[str, Any], dict[str, bytes]]]:
    """Make one grid and run every strategy on it (in a worker process); never raises."""
    from .pipeline import make_grid, prepare, run_job

    registry = default_registry()
    cells = [Cell(grid_name, s) for s in strategies]
    clock = time.perf_counter()
    try:
        grid_job = job.with_overrides(registry, grid={"generator": grid_name})
        setup = prepare(grid_job, registry)
        grid = make_grid(setup, registry)
    except Exception as exc:  # the whole row group fails, the table goes on
        seconds = time.perf_counter() - clock
        return [(_failed(cell, exc, seconds), {}) for cell in cells]
    grid_seconds = time.perf_counter() - clock
    return [_run_cell(grid_job, cell, registry, (setup, grid, grid_seconds)) for cell in cells]


def _failed(cell: Cell, exc: BaseException, seconds: float) -> dict[str, Any]:
    row: dict[str, Any] = {"grid": cell.grid, "strategy": cell.strategy, "folder": cell.folder, "compute_s": seconds}
    if isinstance(exc, CsfcError):
        row["status"] = f"error: {exc}"
    else:  # a bug in one plugin must not sink the table
        row["status"] = f"internal error: {type(exc).__name__}: {exc}"
        row["traceback"] = "".join(traceback.format_exception(exc))
    return row


def _run_cell(job: Job, cell: Cell, registry: Registry, reuse: tuple) -> tuple[dict[str, Any], dict[str, bytes]]:
    from .pipeline import run_job

    clock = time.perf_counter()
    try:
        cell_job = job.with_overrides(registry, path={"strategy": cell.strategy})
        result = run_job(cell_job, registry, until="path", verify=False, reuse=reuse)
    except Exception as exc:
        return _failed(cell, exc, reuse[2] + time.perf_counter() - clock), {}
    path = result.report.get("path", {})
    grid = result.report.get("grid", {})
    row: dict[str, Any] = {"grid": cell.grid, "strategy": cell.strategy, "folder": cell.folder}
    row.update(
        status="ok",
        path_length_mm=path.get("cutting_length_mm", 0.0) + path.get("other_length_mm", 0.0),
        rapid_length_mm=path.get("rapid_length_mm", 0.0),
        turns=path.get("turns"),
        retracts=path.get("retracts"),
        grid_nodes=grid.get("nodes"),
        worst_ratio=grid.get("worst_ratio"),
        violating_pairs=grid.get("violating_pairs"),
        compute_s=reuse[2] + time.perf_counter() - clock,
    )
    return row, result.outputs.files


def run_compare(
    job: Job,
    registry: Registry,
    out: Path,
    *,
    grids: list[str] | None = None,
    strategies: list[str] | None = None,
    processes: int | None = None,
    console: Any = None,
) -> list[dict[str, Any]]:
    """Run the matrix, write the tables and each cell's files; return the rows."""
    from .pipeline import prepare

    cells = matrix(job, registry, grids, strategies)
    setup = prepare(job, registry)  # bad input fails here, before any cell runs
    bound = _lower_bound(setup)
    workers = processes or job["compare"]["processes"]
    grid_names = list(dict.fromkeys(c.grid for c in cells))
    strategy_names = list(dict.fromkeys(c.strategy for c in cells))
    if workers > 1 and len(grid_names) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(grid_names))) as pool:
            groups = list(pool.map(_run_group, [job] * len(grid_names), grid_names, [strategy_names] * len(grid_names)))
    else:
        groups = [_run_group(job, g, strategy_names) for g in grid_names]
    results = [item for group in groups for item in group]
    rows = []
    outputs = OutputSet()
    for cell, (row, files) in zip(cells, results):
        if bound and row.get("path_length_mm"):
            row["ratio_to_bound"] = row["path_length_mm"] / bound["lower_bound_mm"]
        paper = PAPER_TABLE1.get((cell.grid, cell.strategy)) if job.name == "unimodal" else None
        if paper:
            row["paper_mm"] = paper
        rows.append(row)
        for name, data in files.items():
            if name != "timing.json":
                outputs.add(f"{cell.folder}/{name}", data)
    summary = {"job": job.name, "lower_bound": bound, "cells": rows}
    deterministic = [{k: v for k, v in r.items() if k not in ("compute_s", "traceback")} for r in rows]
    outputs.add("compare.json", json_bytes({**summary, "cells": deterministic}))
    outputs.add("compare.md", _markdown(job, rows, bound))
    outputs.add("compare.csv", _csv(rows))
    outputs.add("timing.json", json_bytes({r["folder"]: r.get("compute_s") for r in rows}))
    outputs.commit(out)
    if console is not None:
        _print_table(console, job, rows, bound)
    return rows


def _lower_bound(setup) -> dict[str, Any] | None:
    try:
        from .bound import lower_bound
    except ModuleNotFoundError:
        return None
    return lower_bound(setup.strip, setup.region)


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def _markdown(job: Job, rows: list[dict[str, Any]], bound: dict[str, Any] | None) -> str:
    cols = [c for c in COLUMNS if c[0] != "compute_s"]
    has_paper = any("paper_mm" in r for r in rows)
    head = [title for _, title in cols] + (["paper (mm)"] if has_paper else [])
    lines = [f"# csfc compare: {job.name}", ""]
    if bound:
        lines.append(f"Lower bound on path length (integral of dA / w_max): {bound['lower_bound_mm']:.1f} mm.")
        lines.append("")
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for r in rows:
        cells = [_fmt(r.get(key)) for key, _ in cols] + ([_fmt(r.get("paper_mm"))] if has_paper else [])
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    keys = [k for k, _ in COLUMNS if k != "compute_s"] + ["paper_mm", "folder"]
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: _fmt(r.get(k)) for k in keys})
    return buf.getvalue()


def _print_table(console: Any, job: Job, rows: list[dict[str, Any]], bound: dict[str, Any] | None) -> None:
    from rich.table import Table

    title = f"csfc compare: {job.name}"
    if bound:
        title += f" (lower bound {bound['lower_bound_mm']:.1f} mm)"
    table = Table(title=title)
    has_paper = any("paper_mm" in r for r in rows)
    for _, heading in COLUMNS:
        table.add_column(heading)
    if has_paper:
        table.add_column("paper (mm)")
    for r in rows:
        values = [_fmt(r.get(key)) for key, _ in COLUMNS]
        if has_paper:
            values.append(_fmt(r.get("paper_mm")))
        table.add_row(*values)
    console.print(table)
