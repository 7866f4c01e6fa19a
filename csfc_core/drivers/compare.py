"""``csfc compare``: one job, a matrix of grid generators x path strategies.

Each cell is a full run of the job (grid, path, orientation, programs and
virtual machining) with ``[grid] generator`` and ``[path] strategy``
replaced; its own files (``toolpath.cl``, ``report.json``, programs, plots,
``scallop.png``, ``report.html``) go to ``DIR/<grid>-<strategy>/``.

A cell's grid and path sections: the cell's generator (strategy), the job's
own options of that section if the job names the same plugin, then
``[compare] grid_options`` (``path_options``) for the plugin and for the cell
(``"<grid>-<strategy>"``), later ones winning; the grid's ``direction``, unless
set, is the one the cell's path feeds along (:func:`~csfc_core.drivers.steps.grid_options`),
as in a run. Cells whose grid sections agree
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
    ("status", "verdict"),
    ("path_length_mm", "CC path length (mm)"),
    ("ratio_to_bound", "length / bound"),
    ("cl_feed_length_mm", "CL feed length (mm)"),
    ("turn_share", "turn share of CL length"),
    ("machining_time_s", "machining time (s)"),
    ("max_scallop_mm", "max scallop (mm)"),
    ("p99_scallop_mm", "p99 scallop (mm)"),
    ("max_gouge_mm", "max gouge (mm)"),
    ("uncut_fraction", "uncut fraction"),
    ("turns", "turns"),
    ("retracts", "retracts"),
    ("folder", "folder"),
]
PAPER_COLUMNS = [("paper_mm", "paper (mm)"), ("ratio_to_paper", "length / paper")]

#: Internal diagnostics of a row: in compare.json and csv, and collapsed in the pages.
DIAGNOSTIC_COLUMNS = [
    ("grid_nodes", "grid nodes"),
    ("worst_ratio", "worst W/T"),
    ("violating_pairs", "violating pairs"),
    ("cutting_length_mm", "CC cutting length (mm)"),
    ("cutting_time_s", "cutting time (s)"),
    ("within_tolerance_fraction", "within tolerance"),
    ("rapids_through_part", "rapids through part"),
]

#: What the columns measure, under every table.
NOTES = [
    "CC path length: the cutter-contact point's path on the surface (cutting moves and the links "
    "between them); the paper's Table 1 measures this.",
    "CL feed length: the tool tip's path over the cutting moves, as the program runs it; longer than "
    "the CC length where the tip swings round the contact point as the tool axis turns.",
    "Machining time: estimated from the feed, the acceleration and the machine's axis limits, rapids included.",
    "Scallop, gouge and uncut fraction: measured by virtual machining (the verdict's limits: scallop "
    "tolerance + sampling slack, gouge up to the chord tolerance, nothing uncut).",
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
    from csfc_core.drivers.steps import grid_options

    grid_tables = _option_tables(job, registry, "grid_options", "grid")
    path_options = _option_tables(job, registry, "path_options", "path")
    jobs = []
    for cell in cells:
        raw = {k: dict(v) if isinstance(v, dict) else v for k, v in job.raw.items()}
        raw["grid"] = _cell_section(job, "grid", cell.grid, grid_tables.get(cell.grid, {}), grid_tables.get(cell.folder, {}))
        raw["path"] = _cell_section(job, "path", cell.strategy, path_options.get(cell.strategy, {}), path_options.get(cell.folder, {}))
        try:
            cell_job = validate_job(raw, source=job.source, base_dir=job.base_dir, registry=registry, name=job.name)
            # The grid follows the path's families, as in a run; written into the cell's job, so
            # that cells share a grid only where their grids agree.
            direction = grid_options(cell_job, registry).get("direction")
            if direction is not None and "direction" not in raw["grid"]:
                raw["grid"]["direction"] = direction
                cell_job = validate_job(raw, source=job.source, base_dir=job.base_dir, registry=registry, name=job.name)
            jobs.append(cell_job)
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
        "cl_feed_length_mm": report.get("cl_path", {}).get("cutting_length_mm"),
        "turn_share": report.get("cl_path", {}).get("turn_share"),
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


def run_group(jobs: list[Job], keys: list[str] | None = None, sink: Any = None) -> list[Outcome]:
    """Make the group's grid once and run every cell on it (in a worker process); never raises.

    ``keys`` name the cells in progress events sent to ``sink`` (a queue, or a callable here).
    """
    from csfc_core.drivers.pipeline import run_job
    from csfc_core.drivers.progress import Events
    from csfc_core.drivers.steps import make_grid, prepare

    events = [Events(sink, key) for key in (keys or [j.name for j in jobs])]
    registry = default_registry()
    clock = time.perf_counter()
    try:
        setup = prepare(jobs[0], registry)
        grid = make_grid(setup, registry, lambda d, t, m="": events[0].step(d, t, f"grid: {m}"))
    except Exception as exc:  # the whole group fails, the table goes on
        seconds = time.perf_counter() - clock
        failed = [_failed(exc, seconds, jobs[0].source) for _ in jobs]
        for e, outcome in zip(events, failed):
            e.done(outcome.row["status"], seconds)
        return failed
    grid_seconds = time.perf_counter() - clock
    outcomes = []
    for job, e in zip(jobs, events):
        clock = time.perf_counter()
        try:
            # The setup is shared; the path and later stages read the cell's own job from it.
            reuse = (dataclasses.replace(setup, job=job), grid, grid_seconds)
            result = run_job(job, registry, verify=True, reuse=reuse, progress=e.step)
        except Exception as exc:
            outcomes.append(_failed(exc, grid_seconds + time.perf_counter() - clock, job.source))
            e.done(outcomes[-1].row["status"], outcomes[-1].timing["compute_s"])
            continue
        row = {"status": row_status(result.report), **row_metrics(result.report)}
        timing = {k: float(v) for k, v in result.timing.items()}
        timing["compute_s"] = grid_seconds + time.perf_counter() - clock
        files = {name: data for name, data in result.outputs.files.items() if name != "timing.json"}
        outcomes.append(Outcome(row, files, timing))
        e.done(row["status"], timing["compute_s"])
    return outcomes


def _run_groups(groups: list[list[Job]], workers: int, progress=None, keys: list[list[str]] | None = None) -> list[list[Outcome]]:
    """Every group's outcomes, in group order; ``progress`` (:class:`~csfc_core.drivers.progress.CellProgress`)
    is shown the cells' events as they come."""
    from csfc_core.drivers.progress import CellProgress

    progress = progress or CellProgress(None, 0)
    keys = keys or [[j.name for j in g] for g in groups]
    with progress:
        if workers <= 1 or len(groups) <= 1:
            return [run_group(g, k, progress) for g, k in zip(groups, keys)]
        import multiprocessing

        results: list[list[Outcome]] = []
        with multiprocessing.Manager() as manager, ProcessPoolExecutor(max_workers=min(workers, len(groups))) as pool:
            sink = manager.Queue()
            futures = [pool.submit(run_group, g, k, sink) for g, k in zip(groups, keys)]
            progress.drain(sink, lambda: all(f.done() for f in futures))
            for group, names, future in zip(groups, keys, futures):
                try:
                    results.append(future.result())
                except Exception as exc:  # the worker died (e.g. out of memory): its cells fail
                    results.append([_failed(exc, 0.0) for _ in group])
                    for name, outcome in zip(names, results[-1]):
                        progress(("done", name, outcome.row["status"], 0.0))
        return results


def lower_bound_of(job: Job, registry: Registry, setup=None) -> dict[str, Any] | None:
    """The job's lower bound on the path length (``csfc_core.stages.bound``), or None if it cannot be had."""
    from csfc_core.stages.bound import lower_bound
    from csfc_core.drivers.steps import prepare

    setup = setup or prepare(job, registry)
    try:
        return lower_bound(setup.strip, setup.region)
    except CsfcError:
        return None


def matrix_asked(job: Job, cells: list[Cell], surface=None, region=None) -> dict[str, str]:
    """What a compare asks: the job's parameters, with the matrix in place of its grid and path."""
    from csfc_core.output.summary import asked

    what = asked(job, surface, region)
    grids = list(dict.fromkeys(c.grid for c in cells))
    strategies = list(dict.fromkeys(c.strategy for c in cells))
    what["grid and path"] = f"grids {', '.join(grids)} x strategies {', '.join(strategies)} ({len(cells)} cells)"
    return what


def verdicts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """How many cells (points) passed, and the status of every one that did not."""
    passed = [r["folder"] for r in rows if str(r.get("status", "")).split(":")[0] == "pass"]
    return {
        "passed": len(passed),
        "of": len(rows),
        "not_passed": {r["folder"]: r.get("status") for r in rows if r["folder"] not in passed},
    }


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
    from csfc_core.drivers.steps import prepare

    setup = prepare(job, registry)  # bad input (surface, cutter) fails here, before any cell runs
    bound = lower_bound_of(job, registry, setup)
    what = matrix_asked(job, cells, setup.surface, setup.region)
    workers = worker_count(processes or job["compare"]["processes"])
    keys = list(dict.fromkeys(grid_key(j) for j in jobs))
    members = [[i for i, j in enumerate(jobs) if grid_key(j) == key] for key in keys]
    from csfc_core.drivers.progress import CellProgress

    group_outcomes = _run_groups([[jobs[i] for i in idx] for idx in members], workers, CellProgress(console, len(cells)),
                                 [[cells[i].folder for i in idx] for idx in members])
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

    summary = {
        "asked": what,
        "verdict": verdicts(rows),
        "job": job.name,
        "lower_bound": bound,
        "cells": rows,
        "matrix": {"grids": list(dict.fromkeys(c.grid for c in cells)), "strategies": list(dict.fromkeys(c.strategy for c in cells))},
    }
    outputs.add("compare.json", json_bytes(summary))
    outputs.add("compare.md", markdown(job.name, rows, bound, asked=what))
    outputs.add("compare.csv", csv_text(rows, asked=what))
    chart = _chart(job.name, rows, bound)
    outputs.add("compare_lengths.png", chart)
    outputs.add("report.html", _html(job.name, rows, bound, outputs.files, what))
    outputs.add("timing.json", json_bytes({"cells": timing, "wall_s": time.perf_counter() - started}))
    outputs.commit(out)
    if console is not None:
        print_table(console, job.name, rows, bound, timing, asked=what)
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


def _verdict_lines(rows: list[dict[str, Any]], what: str = "cells") -> list[str]:
    v = verdicts(rows)
    lines = [f"{v['passed']} of {v['of']} {what} passed."]
    lines += [f"- {folder}: {status}" for folder, status in v["not_passed"].items()]
    return lines


def _md_table(columns: list[tuple[str, str]], rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)).replace("|", "\\|") for k, _ in columns) + " |")
    return lines


def markdown(
    name: str,
    rows: list[dict[str, Any]],
    bound: dict[str, Any] | None,
    title: str = "csfc compare",
    *,
    asked: Mapping[str, str] | None = None,
    columns: list[tuple[str, str]] | None = None,
    what: str = "cells",
) -> str:
    """compare.md (sweep.md): what was asked, the verdicts, the table, what its columns measure,
    and the diagnostics in a collapsed details block."""
    cols = columns or _columns(rows)
    lines = [f"# {title}: {name}", ""]
    if asked:
        lines += ["## What was asked", ""] + [f"- {k}: {v}" for k, v in asked.items()] + [""]
    lines += ["## Verdict", ""] + _verdict_lines(rows, what) + [""]
    lines += ["## Results", ""]
    if bound is not None or columns is None:
        lines += [_bound_line(bound), ""]
    lines += _md_table(cols, rows) + [""] + [f"- {n}" for n in NOTES]
    lines += ["", "<details><summary>Details: internal diagnostics</summary>", ""]
    lines += _md_table([("folder", "folder"), *DIAGNOSTIC_COLUMNS], rows)
    lines += ["", "</details>", "", "Computation times are in timing.json (they differ between runs, the other files do not)."]
    return "\n".join(lines) + "\n"


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def csv_text(
    rows: list[dict[str, Any]], columns: list[tuple[str, str]] | None = None, *, asked: Mapping[str, str] | None = None
) -> str:
    """The table as CSV: ``#`` lines first (what was asked, the verdicts; spreadsheets and
    ``pandas.read_csv(comment="#")`` skip them), then one row per cell with its diagnostics."""
    keys = [k for k, _ in (columns or _columns(rows))] + [k for k, _ in DIAGNOSTIC_COLUMNS]
    buf = io.StringIO()
    for k, v in (asked or {}).items():
        buf.write(f"# {k}: {v}\n")
    v = verdicts(rows)
    buf.write(f"# verdict: {v['passed']} of {v['of']} passed\n")
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: _csv_value(r.get(k)) for k in keys})
    return buf.getvalue()


def read_csv(text: str) -> list[dict[str, str]]:
    """The rows of a compare.csv / sweep.csv (the ``#`` lines skipped)."""
    return list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))


#: The terminal's table: (key, heading, format); the label column (cell or point) comes first.
TERMINAL = [
    ("status", "verdict", lambda v: str(v).split(":")[0]),
    ("path_length_mm", "CC\nlength\nmm", lambda v: f"{v:.1f}"),
    ("cl_feed_length_mm", "CL\nfeed\nmm", lambda v: f"{v:.1f}"),
    ("machining_time_s", "time\nmin", lambda v: f"{v / 60:.1f}"),
    ("max_scallop_mm", "max\nscallop\nmm", lambda v: f"{v:.3f}"),
    ("p99_scallop_mm", "p99\nscallop\nmm", lambda v: f"{v:.3f}"),
    ("max_gouge_mm", "max\ngouge\nmm", lambda v: f"{v:.4f}"),
    ("uncut_fraction", "uncut\n%", lambda v: f"{100 * v:.2f}"),
]


def terminal_table(labels: list[str], rows: list[dict[str, Any]], timing: Mapping[str, Any], label: str = "cell"):
    """A rich table that reads at 80 columns: labels stacked over lines, short headings that wrap,
    numbers never folded; the reasons of a failed verdict go under the table, not in it."""
    from rich import box
    from rich.table import Table

    table = Table(box=box.SIMPLE_HEAD, padding=0, pad_edge=False)
    body = []
    for text, r in zip(labels, rows):
        cells = [fmt(r[key]) if r.get(key) is not None else "-" for key, _, fmt in TERMINAL]
        if not ran(r):
            cells[0] = "error"
        seconds = timing.get(r["folder"], {}).get("compute_s")
        body.append([text, *cells, f"{seconds:.0f}" if seconds is not None else ""])
    headings = [label, *(h for _, h, _ in TERMINAL), "run\ns"]
    for k, heading in enumerate(headings):
        # Never narrower than its longest word or value: headings wrap between words, numbers never fold.
        words = [w for line in [heading, *(b[k] for b in body)] for w in line.replace("\n", " ").split()]
        table.add_column(heading, justify="left" if k == 0 else "right", min_width=max(map(len, words), default=1))
    for b in body:
        table.add_row(*b)
    return table


def print_table(
    console: Any,
    name: str,
    rows: list[dict[str, Any]],
    bound: dict[str, Any] | None,
    timing: dict[str, Any],
    columns: list[tuple[str, str]] | None = None,
    title: str = "csfc compare",
    *,
    asked: Mapping[str, str] | None = None,
    labels: list[str] | None = None,
    label: str = "cell",
) -> None:
    """The terminal's report: what was asked, the table (see :func:`terminal_table`), the verdicts
    with their reasons. Piped output is the same text, never squeezed below 80 columns."""
    if not console.is_terminal or console.width < 80:
        from rich.console import Console

        console = Console(file=console.file, width=80, highlight=False, soft_wrap=False)
    console.print(f"{title}: {name}", markup=False)
    for k, v in (asked or {}).items():
        console.print(f"  {k}: {v}", markup=False)
    if bound:
        console.print(f"  lower bound on the CC path length: {bound['lower_bound_mm']:.1f} mm", markup=False)
    labels = labels or [f"{r['grid']}\n{r['strategy']}" for r in rows]
    console.print(terminal_table(labels, rows, timing, label))
    for line in _verdict_lines(rows, "cells" if label == "cell" else "points"):
        console.print(line, markup=False)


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


def _html(name: str, rows: list[dict[str, Any]], bound: dict[str, Any] | None, files: Mapping[str, bytes],
          asked: Mapping[str, str] | None = None) -> str:
    from csfc_core.output.report_html import CAPTIONS, table_page

    images = [("path lengths and estimated machining times", files["compare_lengths.png"])]
    seen_grids: set[bytes] = set()
    for r in rows:
        for picture in PICTURES:
            data = files.get(f"{r['folder']}/{picture}")
            if data is None or (picture.startswith("grid.") and data in seen_grids):
                continue  # cells sharing a grid show it once
            if picture.startswith("grid."):
                seen_grids.add(data)
            images.append((f"{r['folder']}: {CAPTIONS.get(picture, picture)}", data))
    intro = f"{_bound_line(bound)} Each cell's own report is in its folder (report.html, report.json)."
    return table_page(f"csfc compare: {name}", _columns(rows), rows, intro=intro, images=images, asked=asked,
                      notes=NOTES, diagnostics=DIAGNOSTIC_COLUMNS)


#: A cell's pictures, in the order the compare page shows them.
PICTURES = ("grid.svg", "grid.png", "toolpath.svg", "toolpath.png", "scallop.svg", "scallop.png")
