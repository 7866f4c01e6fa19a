"""``csfc compare``: one job, a matrix of grid generators x path strategies.

Each cell is a full run of the job (grid, path, orientation, programs and
virtual machining) with ``[grid] generator`` and ``[path] strategy``
replaced; its own files (``toolpath.cl``, ``report.json``, programs, plots,
``scallop.png``, ``report.html``) go to ``DIR/<grid>-<strategy>/``.

A cell's grid and path sections: the cell's generator (strategy), the job's
own options of that section if the job names the same plugin, then
``[compare] grid_options`` (``path_options``) for the plugin and for the cell
(``"<grid>-<strategy>"``), later ones winning. Cells whose grid sections agree
share one grid, made once (by default: one grid per generator). Groups of
cells sharing a grid run in parallel processes (``--jobs``, default one per
core); a cell that fails is reported
in its row (``status``) and does not stop the others.

Files in ``DIR``: ``compare.json`` (every figure of every cell), ``compare.md``,
``compare.csv``, ``compare_lengths.png`` (bar charts of lengths and
estimated machining times), ``report.html`` (the table and every plot,
self-contained) and ``timing.json``. Computation times differ from run to
run, so they are kept out of every file except ``timing.json`` (per cell and
stage, in seconds) and the table printed on the terminal: the same job gives
byte-identical ``compare.*`` files, cell folders and ``report.html``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Mapping

from csfc_core.contracts.errors import CsfcError, InputError
from csfc_core.contracts.job import CORE_SECTIONS, Job, validate_job
from csfc_core.output.files import OutputSet, json_bytes
from csfc_core.contracts.registry import Registry, default_registry

#: The paper's Table 1 (mm), for the unimodal example.
PAPER_TABLE1 = {
    ("iso-parametric", "zigzag"): 4716.91,
    ("iso-parametric", "csfc"): 3066.87,
    ("harmonic", "zigzag"): 2557.74,
    ("harmonic", "csfc"): 2508.25,
}

#: Columns of the tables (key in a row, heading). compare.json has every key of a row.
COLUMNS = [
    ("grid", "grid"),
    ("strategy", "strategy"),
    ("path_length_mm", "path length (mm)"),
    ("ratio_to_bound", "length / bound"),
    ("turns", "turns"),
    ("retracts", "retracts"),
    ("machining_time_s", "machining time (s)"),
    ("max_scallop_mm", "max scallop (mm)"),
    ("p99_scallop_mm", "p99 scallop (mm)"),
    ("max_gouge_mm", "max gouge (mm)"),
    ("uncut_fraction", "uncut fraction"),
    ("status", "status"),
    ("folder", "folder"),
]
PAPER_COLUMNS = [("paper_mm", "paper (mm)"), ("ratio_to_paper", "length / paper")]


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
    return [Cell(g, s) for g in dict.fromkeys(grids) for s in dict.fromkeys(strategies)]


# ---------------------------------------------------------------- cell jobs
def _option_tables(job: Job, registry: Registry, key: str, kind: str) -> dict[str, dict[str, Any]]:
    """``[compare] grid_options`` / ``path_options``, checked: known keys, table values."""
    tables = job["compare"][key] or {}
    plugins = registry.names(kind)
    cells = {Cell(g, s).folder for g in registry.names("grid") for s in registry.names("path")}
    for name, value in tables.items():
        where = f"compare.{key}.{name}"
        if name not in plugins and name not in cells:
            from csfc_core.contracts.schema import _did_you_mean

            hint = _did_you_mean(name, [*plugins, *cells])
            raise InputError(f"is neither a {kind} plugin nor a cell '<grid>-<strategy>'{hint}", source=job.source, field=where)
        if not isinstance(value, dict):
            raise InputError(f"must be a table of {kind} options, got {type(value).__name__}", source=job.source, field=where)
    return tables


def _cell_section(job: Job, section: str, plugin: str, *extra: Mapping[str, Any]) -> dict[str, Any]:
    key = CORE_SECTIONS[section].plugin_key
    assert key is not None
    raw = dict(job.raw.get(section, {}))
    if job.plugin_name(section) != plugin:  # the job's options belong to another plugin
        core = set(CORE_SECTIONS[section].schema.names())
        raw = {k: v for k, v in raw.items() if k in core}
    raw[key] = plugin
    for table in extra:
        raw.update(table)
    return raw


def cell_jobs(job: Job, registry: Registry, cells: list[Cell]) -> list[Job]:
    """The validated job of every cell (bad options fail here, before anything runs)."""
    grid_options = _option_tables(job, registry, "grid_options", "grid")
    path_options = _option_tables(job, registry, "path_options", "path")
    jobs = []
    for cell in cells:
        raw = {k: dict(v) if isinstance(v, dict) else v for k, v in job.raw.items()}
        raw["grid"] = _cell_section(job, "grid", cell.grid, grid_options.get(cell.grid, {}), grid_options.get(cell.folder, {}))
        raw["path"] = _cell_section(job, "path", cell.strategy, path_options.get(cell.strategy, {}), path_options.get(cell.folder, {}))
        try:
            jobs.append(validate_job(raw, source=job.source, base_dir=job.base_dir, registry=registry, name=job.name))
        except InputError as exc:
            raise InputError(f"{exc.reason} (in cell {cell.folder})", source=exc.source, field=exc.field) from None
    return jobs


def grid_key(job: Job) -> str:
    """Cells with equal keys can share a grid (they differ only after the grid stage)."""
    return json.dumps(job.sections["grid"], sort_keys=True, default=str)


# ------------------------------------------------------------------ running
#: Row statuses of cells that ran (the rest are ``error: ...`` or ``internal error: ...``).
RAN = ("pass", "fail", "unverified")


def ran(row: Mapping[str, Any]) -> bool:
    """Whether the cell produced a result (whatever its verdict)."""
    return str(row.get("status", "")).split(":")[0] in RAN


def failed(row: Mapping[str, Any]) -> bool:
    """Whether the cell has no passing result: its verdict failed, or it did not run."""
    status = str(row.get("status", "")).split(":")[0]
    return status != "pass" and status != "unverified"


def row_status(report: Mapping[str, Any]) -> str:
    """``pass``, ``fail: reasons`` or ``unverified: why``, from the run's verdict."""
    from csfc_core.stages.verdict import summary

    return summary(report["verdict"])


def row_metrics(report: Mapping[str, Any]) -> dict[str, Any]:
    """The table's figures from a run report."""
    path = report.get("path", {})
    grid = report.get("grid", {})
    row: dict[str, Any] = {
        "path_length_mm": path.get("cutting_length_mm", 0.0) + path.get("other_length_mm", 0.0),
        "cutting_length_mm": path.get("cutting_length_mm"),
        "rapid_length_mm": path.get("rapid_length_mm"),
        "turns": path.get("turns"),
        "retracts": path.get("retracts"),
        "grid_nodes": grid.get("nodes"),
        "worst_ratio": grid.get("worst_ratio"),
        "violating_pairs": grid.get("violating_pairs"),
    }
    timing = report.get("machining_time")
    if timing is not None:
        row["machining_time_s"] = timing["total_s"]
        row["cutting_time_s"] = timing["cutting_s"]
    verification = report.get("verification", {})
    row["verified"] = verification.get("status") == "done"
    for key in ("max_scallop_mm", "p99_scallop_mm", "max_gouge_mm", "uncut_fraction", "within_tolerance_fraction", "rapids_through_part"):
        if key in verification:
            row[key] = verification[key]
    return row


def failed_row(exc: BaseException, source: str | None = None) -> tuple[dict[str, Any], str | None]:
    """``status`` of a failed cell (one line, naming the job file) and, for a bug, the traceback."""
    if isinstance(exc, InputError):
        return {"status": f"error: {exc.located(source=source)}"}, None
    if isinstance(exc, CsfcError):
        return {"status": f"error: {exc}"}, None
    return {"status": f"internal error: {type(exc).__name__}: {exc}"}, "".join(traceback.format_exception(exc))


@dataclass
class Outcome:
    """What one cell gives back from its worker: row, files, stage times."""

    row: dict[str, Any]
    files: dict[str, bytes]
    timing: dict[str, float]


def worker_count(requested: int | None) -> int:
    """Worker processes: ``requested``, or by default one per core this process may use.

    The outputs do not depend on it: cells are gathered in matrix order and
    each is computed the same way in any process.
    """
    if requested:
        return int(requested)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _failed(exc: BaseException, seconds: float, source: str | None = None) -> Outcome:
    row, trace = failed_row(exc, source)
    files = {"error.txt": trace.encode()} if trace else {}
    return Outcome(row, files, {"compute_s": seconds})


def run_group(jobs: list[Job]) -> list[Outcome]:
    """Make the group's grid once and run every cell on it (in a worker process); never raises."""
    from csfc_core.drivers.pipeline import run_job
    from csfc_core.drivers.steps import make_grid, prepare

    registry = default_registry()
    clock = time.perf_counter()
    try:
        setup = prepare(jobs[0], registry)
        grid = make_grid(setup, registry)
    except Exception as exc:  # the whole group fails, the table goes on
        seconds = time.perf_counter() - clock
        return [_failed(exc, seconds, jobs[0].source) for _ in jobs]
    grid_seconds = time.perf_counter() - clock
    outcomes = []
    for job in jobs:
        clock = time.perf_counter()
        try:
            # The setup is shared; the path and later stages read the cell's own job from it.
            reuse = (dataclasses.replace(setup, job=job), grid, grid_seconds)
            result = run_job(job, registry, verify=True, reuse=reuse)
        except Exception as exc:
            outcomes.append(_failed(exc, grid_seconds + time.perf_counter() - clock, job.source))
            continue
        row = {"status": row_status(result.report), **row_metrics(result.report)}
        timing = {k: float(v) for k, v in result.timing.items()}
        timing["compute_s"] = grid_seconds + time.perf_counter() - clock
        files = {name: data for name, data in result.outputs.files.items() if name != "timing.json"}
        outcomes.append(Outcome(row, files, timing))
    return outcomes


def _run_groups(groups: list[list[Job]], workers: int) -> list[list[Outcome]]:
    if workers <= 1 or len(groups) <= 1:
        return [run_group(g) for g in groups]
    results: list[list[Outcome]] = []
    with ProcessPoolExecutor(max_workers=min(workers, len(groups))) as pool:
        futures = [pool.submit(run_group, g) for g in groups]
        for group, future in zip(groups, futures):
            try:
                results.append(future.result())
            except Exception as exc:  # the worker died (e.g. out of memory): its cells fail
                results.append([_failed(exc, 0.0) for _ in group])
    return results


def lower_bound_of(job: Job, registry: Registry) -> dict[str, Any] | None:
    """The job's lower bound on the path length (``csfc_core.stages.bound``), or None if it cannot be had."""
    from csfc_core.stages.bound import lower_bound
    from csfc_core.drivers.steps import prepare

    setup = prepare(job, registry)
    try:
        return lower_bound(setup.strip, setup.region)
    except CsfcError:
        return None


def run_compare(
    job: Job,
    registry: Registry,
    out,
    *,
    grids: list[str] | None = None,
    strategies: list[str] | None = None,
    processes: int | None = None,
    console: Any = None,
) -> list[dict[str, Any]]:
    """Run the matrix, write the tables and each cell's files into ``out``; return the rows."""
    started = time.perf_counter()
    cells = matrix(job, registry, grids, strategies)
    jobs = cell_jobs(job, registry, cells)
    bound = lower_bound_of(job, registry)  # bad input (surface, cutter) fails here, before any cell runs
    workers = worker_count(processes or job["compare"]["processes"])
    keys = list(dict.fromkeys(grid_key(j) for j in jobs))
    members = [[i for i, j in enumerate(jobs) if grid_key(j) == key] for key in keys]
    group_outcomes = _run_groups([[jobs[i] for i in idx] for idx in members], workers)
    outcomes: list[Outcome | None] = [None] * len(cells)
    for idx, got in zip(members, group_outcomes):
        for i, outcome in zip(idx, got):
            outcomes[i] = outcome

    rows, timing, outputs = [], {}, OutputSet()
    for cell, outcome in zip(cells, outcomes):
        assert outcome is not None
        row: dict[str, Any] = {"grid": cell.grid, "strategy": cell.strategy, "folder": cell.folder, **outcome.row}
        if bound and row.get("path_length_mm"):
            row["ratio_to_bound"] = row["path_length_mm"] / bound["lower_bound_mm"]
        paper = PAPER_TABLE1.get((cell.grid, cell.strategy)) if job.name == "unimodal" else None
        if paper:
            row["paper_mm"] = paper
            if row.get("path_length_mm"):
                row["ratio_to_paper"] = row["path_length_mm"] / paper
        rows.append(row)
        timing[cell.folder] = outcome.timing
        for name, data in outcome.files.items():
            outputs.add(f"{cell.folder}/{name}", data)

    summary = {"job": job.name, "lower_bound": bound, "cells": rows, "matrix": {"grids": list(dict.fromkeys(c.grid for c in cells)), "strategies": list(dict.fromkeys(c.strategy for c in cells))}}
    outputs.add("compare.json", json_bytes(summary))
    outputs.add("compare.md", markdown(job.name, rows, bound))
    outputs.add("compare.csv", csv_text(rows))
    chart = _chart(job.name, rows, bound)
    outputs.add("compare_lengths.png", chart)
    outputs.add("report.html", _html(job.name, rows, bound, outputs.files))
    outputs.add("timing.json", json_bytes({"cells": timing, "wall_s": time.perf_counter() - started}))
    outputs.commit(out)
    if console is not None:
        print_table(console, job.name, rows, bound, timing)
    return rows


# ------------------------------------------------------------------- tables
def _columns(rows: list[dict[str, Any]]) -> list[tuple[str, str]]:
    return COLUMNS + (PAPER_COLUMNS if any("paper_mm" in r for r in rows) else [])


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if value != 0 and abs(value) < 0.01:
            return f"{value:.2e}"
        return f"{value:.4f}" if abs(value) < 10 else f"{value:.1f}"
    return str(value)


def _bound_line(bound: dict[str, Any] | None) -> str:
    if not bound:
        return "Lower bound on path length: not available."
    return f"Lower bound on path length (integral of dA / w_max): {bound['lower_bound_mm']:.1f} mm."


def markdown(name: str, rows: list[dict[str, Any]], bound: dict[str, Any] | None, title: str = "csfc compare") -> str:
    cols = _columns(rows)
    lines = [f"# {title}: {name}", "", _bound_line(bound), ""]
    lines.append("| " + " | ".join(h for _, h in cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        cells = [_fmt(r.get(key)) for key, _ in cols]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    lines += ["", "Computation times are in timing.json (they differ between runs, the other files do not)."]
    return "\n".join(lines) + "\n"


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def csv_text(rows: list[dict[str, Any]], columns: list[tuple[str, str]] | None = None) -> str:
    keys = [k for k, _ in (columns or _columns(rows))]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: _csv_value(r.get(k)) for k in keys})
    return buf.getvalue()


#: Short headings for the terminal, where width is scarce.
SHORT = {
    "path_length_mm": "length (mm)",
    "ratio_to_bound": "/ bound",
    "machining_time_s": "time (s)",
    "max_scallop_mm": "max scallop",
    "p99_scallop_mm": "p99 scallop",
    "max_gouge_mm": "max gouge",
    "uncut_fraction": "uncut",
    "paper_mm": "paper (mm)",
    "ratio_to_paper": "/ paper",
}


def print_table(
    console: Any,
    name: str,
    rows: list[dict[str, Any]],
    bound: dict[str, Any] | None,
    timing: dict[str, Any],
    columns: list[tuple[str, str]] | None = None,
    title: str = "csfc compare",
) -> None:
    """The rich table on the terminal: the file columns (without the folder) plus computation times."""
    from rich.table import Table

    heading = f"{title}: {name}"
    if bound:
        heading += f" (lower bound {bound['lower_bound_mm']:.1f} mm)"
    table = Table()
    cols = [c for c in (columns or _columns(rows)) if c[0] not in ("folder", "status")]
    for key, text in cols:
        table.add_column(SHORT.get(key, text), overflow="fold")
    table.add_column("compute (s)")
    table.add_column("status", overflow="fold")
    for r in rows:
        seconds = timing.get(r["folder"], {}).get("compute_s")
        table.add_row(*[_fmt(r.get(key)) for key, _ in cols], _fmt(seconds), str(r.get("status", "")))
    if not console.is_terminal:  # piped: do not squeeze the table into 80 columns
        from rich.console import Console

        console = Console(file=console.file, width=200, highlight=False)
    console.print(heading, markup=False)
    console.print(table)


def _chart(name: str, rows: list[dict[str, Any]], bound: dict[str, Any] | None) -> bytes:
    from csfc_core.output.plots import compare_bars_png

    return compare_bars_png(
        [r["folder"] for r in rows],
        [r.get("path_length_mm") if ran(r) else None for r in rows],
        [r.get("machining_time_s") for r in rows],
        bound_mm=bound["lower_bound_mm"] if bound else None,
        paper_mm=[r.get("paper_mm") for r in rows],
        title=f"csfc compare: {name}",
    )


def _html(name: str, rows: list[dict[str, Any]], bound: dict[str, Any] | None, files: Mapping[str, bytes]) -> str:
    from csfc_core.output.report_html import table_page

    images = [("path lengths and estimated machining times", files["compare_lengths.png"])]
    seen_grids: set[bytes] = set()
    for r in rows:
        for picture in ("grid.png", "toolpath.png", "scallop.png"):
            data = files.get(f"{r['folder']}/{picture}")
            if data is None or (picture == "grid.png" and data in seen_grids):
                continue  # cells sharing a grid show it once
            if picture == "grid.png":
                seen_grids.add(data)
            images.append((f"{r['folder']}: {picture}", data))
    intro = f"Job {name}. {_bound_line(bound)} Each cell's own report is in its folder (report.html, report.json)."
    return table_page(f"csfc compare: {name}", _columns(rows), rows, intro=intro, images=images)
