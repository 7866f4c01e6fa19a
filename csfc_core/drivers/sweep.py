"""``csfc sweep``: one job over ranges of tolerances, cutters, strategies... (the cartesian product).

A sweep file is TOML with one ``[sweep]`` table::

    [sweep]
    job = "job.toml"        # the base job: a job file (relative to this file) or a built-in example name
    scallop = [0.05, 0.1, 0.2]            # short for tolerance.scallop
    cutter.radius = [2.0, 3.0, 4.0]       # any job key as "section.key"
    strategy = ["zigzag", "csfc"]         # short for path.strategy

    # optional settings
    processes = 2           # local worker processes (default: one per core; 1 runs in this process)
    until = "verify"        # last stage of every run: a stage name, e.g. grid, path, post, verify
    plots = false           # write each point's PNGs (grid, path, scallop map)
    bound = true            # compute each point's lower bound on the path length
    x = "scallop"           # parameter on the x axis of sweep.png (default: the first numeric one)

Every other key of ``[sweep]`` is a parameter: a non-empty list of values.
Write job keys as ``section.key`` (TOML dotted keys, e.g. ``grid.shape``,
``post.feed``, ``orientation.lead``) or by the short names ``scallop``
(``tolerance.scallop``), ``lead`` (``orientation.lead``), ``strategy``
(``path.strategy``), ``grid`` (``grid.generator``) and ``cutter``
(``cutter.kind``). The points are the cartesian product of the lists, in the
order the parameters are written (the last one varies fastest). Swept values
replace the base job's; where a point changes a section's plugin (strategy,
generator, cutter kind...) the base job's options of the old plugin are
dropped. Every point is validated before anything runs, and errors name the
sweep file and the parameter (``sweep.toml: sweep.cutter.radius: must be >
0, got -3``).

Points run in a local process pool, or on a Dask cluster with ``--dask
ADDRESS`` (the ``dask`` extra; workers must see the job's files at the same
paths, e.g. a shared file system). The results go to ``DIR``: ``sweep.json``,
``sweep.md``, ``sweep.csv`` (one row per point: parameters, path length,
ratio to the lower bound, turns, retracts, estimated machining time, verified
scallop, gouge and uncut fraction, status), ``sweep.png`` (length and time
against the x parameter, one line per setting of the others), ``report.html``,
``timing.json`` (computation times, the only file that differs between runs
of the same sweep) and each point's own run files in ``DIR/<index>/``.
"""

from __future__ import annotations

import itertools
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from csfc_core.drivers.compare import (
    COLUMNS,
    DIAGNOSTIC_COLUMNS,
    NOTES,
    Outcome,
    csv_text,
    failed_row,
    markdown,
    ran,
    row_metrics,
    row_status,
    verdicts,
    worker_count,
)
from csfc_core.drivers.pipeline import stage_names
from csfc_core.contracts.errors import InputError, NotAvailableError
from csfc_core.contracts.job import CORE_SECTIONS, Job, load_job, load_job_text, read_toml_file, validate_job
from csfc_core.output.files import OutputSet, json_bytes
from csfc_core.contracts.registry import Registry
from csfc_core.contracts.schema import BOOLEAN, INTEGER, STRING, Option, Schema, _did_you_mean

#: Short parameter names and the job keys they stand for.
ALIASES = {
    "scallop": "tolerance.scallop",
    "lead": "orientation.lead",
    "strategy": "path.strategy",
    "grid": "grid.generator",
    "cutter": "cutter.kind",
}
SETTINGS = Schema(
    [
        Option("job", STRING, "The base job: a job file (relative to the sweep file) or a built-in example name."),
        Option("processes", INTEGER, "Local worker processes (default: one per core; 1: in this process).", ge=1),
        Option("until", STRING, "Last stage of every run (see the pipeline page).", "verify", choices=stage_names()),
        Option("plots", BOOLEAN, "Write each point's PNG plots.", False),
        Option("bound", BOOLEAN, "Compute each point's lower bound on the path length.", True),
        Option("x", STRING, "Parameter on the x axis of sweep.png (default: the first numeric one)."),
    ]
)
#: Sections a sweep may not change (they configure other commands).
NOT_SWEPT = ("compare",)

#: The result columns of a sweep: compare's, less the matrix coordinates.
RESULT_COLUMNS = [c for c in COLUMNS if c[0] not in ("grid", "strategy", "folder")]


@dataclass(frozen=True)
class Parameter:
    """One swept key: the name as written, the job key (section, key) and the values."""

    name: str
    section: str
    key: str
    values: tuple[Any, ...]

    @property
    def path(self) -> str:
        return f"{self.section}.{self.key}"


@dataclass
class Sweep:
    """A validated sweep: the base job, the parameters and the settings."""

    source: str
    job: Job
    parameters: list[Parameter]
    settings: dict[str, Any]
    points: list[Job] = field(default_factory=list)
    _tmp: Any = field(default=None, repr=False)  #: keeps a materialised example's folder alive

    def values(self) -> list[tuple[Any, ...]]:
        """Parameter values of every point, in order."""
        return list(itertools.product(*(p.values for p in self.parameters)))


# ------------------------------------------------------------------ reading
def _parameters(table: dict[str, Any], source: str) -> list[Parameter]:
    params: list[Parameter] = []
    known = [*SETTINGS.names(), *ALIASES, *(s for s in CORE_SECTIONS if s not in NOT_SWEPT)]

    def add(name: str, path: str, values: Any) -> None:
        if not isinstance(values, list) or not values:
            raise InputError(f"must be a non-empty list of values, got {values!r}", source=source, field=f"sweep.{name}")
        section, key = path.split(".", 1)
        params.append(Parameter(name, section, key, tuple(values)))

    for name, value in table.items():
        if name in SETTINGS.names():
            continue
        if isinstance(value, dict):
            if name not in CORE_SECTIONS or name in NOT_SWEPT:
                hint = _did_you_mean(name, known)
                raise InputError(f"is not a job section that can be swept{hint}", source=source, field=f"sweep.{name}")
            for key, values in value.items():
                if isinstance(values, dict):
                    raise InputError("must be a list of values (one level: section.key)", source=source, field=f"sweep.{name}.{key}")
                add(f"{name}.{key}", f"{name}.{key}", values)
        elif name in ALIASES:
            add(name, ALIASES[name], value)
        else:
            hint = _did_you_mean(name, known)
            where = "is not a setting or a short parameter name; write job keys as section.key"
            raise InputError(f"{where}{hint}", source=source, field=f"sweep.{name}")
    paths = [p.path for p in params]
    for p in params:
        if paths.count(p.path) > 1:
            raise InputError(f"sweeps {p.path} twice", source=source, field=f"sweep.{p.name}")
    if not params:
        raise InputError("names no parameter to sweep (e.g. scallop = [0.05, 0.1])", source=source, field="sweep")
    return params


def _base_job(name: str, sweep_path: Path, source: str, registry: Registry) -> tuple[Job, Any]:
    """The base job from a file next to the sweep file, or a built-in example (materialised)."""
    candidate = sweep_path.parent / name
    looks_like_file = name.endswith(".toml") or "/" in name or "\\" in name
    if looks_like_file or candidate.exists() or name not in registry.names("example"):
        if not candidate.exists():
            raise InputError(f"no job file {name!r} next to the sweep file (and no built-in example has that name)", source=source, field="sweep.job")
        return load_job(candidate, registry), None
    example = registry.load("example", name)
    tmp = tempfile.TemporaryDirectory(prefix="csfc-sweep-")
    folder = Path(tmp.name)
    for fname, data in example.files.items():
        (folder / fname).write_bytes(data)
    job = load_job_text(example.text, source=f"{example.name}.toml", base_dir=folder, registry=registry, name=example.name)
    return job, tmp


def load_sweep(path: str | Path, registry: Registry) -> Sweep:
    """Read and validate a sweep file and every job it makes (nothing runs)."""
    path = Path(path)
    raw, source = read_toml_file(path, "sweep file")
    for key in raw:
        if key != "sweep":
            raise InputError(f"unknown section{_did_you_mean(key, ['sweep'])} (a sweep file has one [sweep] table)", source=source, field=key)
    table = raw.get("sweep")
    if not isinstance(table, dict):
        raise InputError("section [sweep] is required", source=source, field="sweep")
    settings = SETTINGS.validate({k: v for k, v in table.items() if k in SETTINGS.names()}, source=source, section="sweep")
    if settings["job"] is None:
        raise InputError("is required: the base job file or example name", source=source, field="sweep.job")
    params = _parameters(table, source)
    job, tmp = _base_job(settings["job"], path, source, registry)
    if settings["x"] is not None and settings["x"] not in {p.name for p in params} | {p.path for p in params}:
        hint = _did_you_mean(settings["x"], [p.name for p in params])
        raise InputError(f"is not one of the swept parameters{hint}", source=source, field="sweep.x")
    sweep = Sweep(source, job, params, settings, _tmp=tmp)
    sweep.points = [point_job(sweep, values, registry) for values in sweep.values()]
    return sweep


def point_job(sweep: Sweep, values: tuple[Any, ...], registry: Registry) -> Job:
    """The validated job of one point; errors name the sweep file and the parameter."""
    job = sweep.job
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in job.raw.items()}
    for param, value in zip(sweep.parameters, values):
        section = raw.setdefault(param.section, {})
        plugin_key = CORE_SECTIONS[param.section].plugin_key
        if param.key == plugin_key and value != job.plugin_name(param.section):
            core = set(CORE_SECTIONS[param.section].schema.names())
            raw[param.section] = section = {k: v for k, v in section.items() if k in core}
        section[param.key] = value
    try:
        return validate_job(raw, source=job.source, base_dir=job.base_dir, registry=registry, name=job.name)
    except InputError as exc:
        described = ", ".join(f"{p.name} = {v!r}" for p, v in zip(sweep.parameters, values))
        for param in sweep.parameters:
            if exc.field == param.path or (exc.field or "").startswith(param.path + "."):
                raise InputError(exc.reason, source=sweep.source, field=f"sweep.{param.name}") from None
        raise InputError(f"{exc.reason} (at sweep point {described})", source=exc.source, field=exc.field) from None


# ------------------------------------------------------------------ running
def run_point(job: Job, until: str, plots: bool, bound: bool, key: str | None = None, sink: Any = None) -> Outcome:
    """Run one point (in a worker process or on a Dask worker); never raises. Progress events
    (:mod:`csfc_core.drivers.progress`) named ``key`` go to ``sink`` when given."""
    from csfc_core.drivers.progress import Events

    events = Events(sink, key or job.name)
    outcome = _run_point(job, until, plots, bound, events)
    events.done(outcome.row["status"], outcome.timing["compute_s"])
    return outcome


def _run_point(job: Job, until: str, plots: bool, bound: bool, events) -> Outcome:
    from csfc_core.drivers.pipeline import run_job
    from csfc_core.contracts.registry import default_registry

    clock = time.perf_counter()
    try:
        registry = default_registry()
        result = run_job(job, registry, until=until, verify=True, plots=plots, progress=events.step)
        row = {"status": row_status(result.report), **row_metrics(result.report)}
        if until == "grid":
            row.pop("path_length_mm", None)
        if bound and row.get("path_length_mm"):
            from csfc_core.stages.bound import lower_bound

            b = lower_bound(result.setup.strip, result.setup.region)
            row["lower_bound_mm"] = b["lower_bound_mm"]
            row["ratio_to_bound"] = row["path_length_mm"] / b["lower_bound_mm"]
    except Exception as exc:
        row, trace = failed_row(exc, job.source)
        files = {"error.txt": trace.encode()} if trace else {}
        return Outcome(row, files, {"compute_s": time.perf_counter() - clock})
    timing = {k: float(v) for k, v in result.timing.items()}
    timing["compute_s"] = time.perf_counter() - clock
    files = {name: data for name, data in result.outputs.files.items() if name != "timing.json"}
    return Outcome(row, files, timing)


def _dask_client(dask: Any):
    if not isinstance(dask, str):
        return dask, False  # a distributed.Client already
    try:
        from distributed import Client
    except ImportError:
        raise NotAvailableError("--dask needs the optional 'dask' extra: pip install 'csfc[dask]'") from None
    try:
        return Client(dask, timeout="20s"), True
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler: {exc}", field="--dask") from None


def _run_points(sweep: Sweep, dask: Any, processes: int, progress=None) -> list[Outcome]:
    from csfc_core.drivers.progress import CellProgress

    progress = progress or CellProgress(None, 0)
    jobs = sweep.points
    s = sweep.settings
    keys = [f"{k:03d}" for k in range(len(jobs))]
    args = ([s["until"]] * len(jobs), [s["plots"]] * len(jobs), [s["bound"]] * len(jobs), keys)
    with progress:
        if dask is not None:
            client, owned = _dask_client(dask)
            try:
                futures = client.map(run_point, jobs, *args, pure=False)
                outcomes = client.gather(futures)
                for key, outcome in zip(keys, outcomes):
                    progress(("done", key, outcome.row["status"], outcome.timing.get("compute_s", 0.0)))
                return outcomes
            finally:
                if owned:
                    client.close()
        if processes <= 1 or len(jobs) <= 1:
            return [run_point(j, *a, sink=progress) for j, *a in zip(jobs, *args)]
        import multiprocessing

        with multiprocessing.Manager() as manager, ProcessPoolExecutor(max_workers=min(processes, len(jobs))) as pool:
            sink = manager.Queue()
            futures = [pool.submit(run_point, j, *a, sink=sink) for j, *a in zip(jobs, *args)]
            progress.drain(sink, lambda: all(f.done() for f in futures))
            return [f.result() for f in futures]


def run_sweep(
    sweep: Sweep,
    out,
    *,
    dask: Any = None,
    processes: int | None = None,
    console: Any = None,
) -> list[dict[str, Any]]:
    """Run every point, write the table, plots and the points' files into ``out``; return the rows.

    ``dask`` is a scheduler address (``tcp://host:8786``) or a ``distributed.Client``.
    """
    started = time.perf_counter()
    from csfc_core.drivers.progress import CellProgress

    outcomes = _run_points(sweep, dask, worker_count(processes or sweep.settings["processes"]),
                           CellProgress(console, len(sweep.points), "points"))
    rows, timing, outputs = [], {}, OutputSet()
    for index, (values, outcome) in enumerate(zip(sweep.values(), outcomes)):
        folder = f"{index:03d}"
        row: dict[str, Any] = {"index": index, "folder": folder}
        row.update({p.name: v for p, v in zip(sweep.parameters, values)})
        row.update(outcome.row)
        rows.append(row)
        timing[folder] = outcome.timing
        for name, data in outcome.files.items():
            outputs.add(f"{folder}/{name}", data)
    columns = [("index", "index")] + [(p.name, p.name) for p in sweep.parameters] + RESULT_COLUMNS + [("folder", "folder")]
    name = Path(sweep.source).stem
    what = sweep_asked(sweep)
    summary = {
        "asked": what,
        "verdict": verdicts(rows),
        "sweep": name,
        "job": sweep.job.name,
        "parameters": {p.name: {"key": p.path, "values": list(p.values)} for p in sweep.parameters},
        "rows": rows,
    }
    outputs.add("sweep.json", json_bytes(summary))
    outputs.add("sweep.md", markdown(name, rows, None, "csfc sweep", asked=what, columns=columns, what="points"))
    outputs.add("sweep.csv", csv_text(rows, columns, asked=what))
    outputs.add("sweep.png", _plot(sweep, rows))
    from csfc_core.output.report_html import table_page

    intro = f"Sweep {name} of job {sweep.job.name}: {len(rows)} points. Each point's files are in its folder."
    caption = "CC path length and estimated machining time of every point against the swept parameter"
    outputs.add("report.html", table_page(f"csfc sweep: {name}", columns, rows, intro=intro, images=[(caption, outputs.files["sweep.png"])],
                                          asked=what, notes=NOTES, diagnostics=DIAGNOSTIC_COLUMNS))
    outputs.add("timing.json", json_bytes({"points": timing, "wall_s": time.perf_counter() - started}))
    outputs.commit(out)
    if console is not None:
        _print(console, name, sweep, rows, timing, what)
    return rows


def sweep_asked(sweep: Sweep) -> dict[str, str]:
    """What a sweep asks: the base job's parameters, and the swept values in place of theirs."""
    from csfc_core.output.summary import asked

    what = asked(sweep.job)
    what["swept"] = "; ".join(f"{p.path} = {', '.join(map(str, p.values))}" for p in sweep.parameters) + (
        f" ({len(sweep.points)} points, until {sweep.settings['until']})")
    return what


def _numeric(values: tuple[Any, ...]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _plot(sweep: Sweep, rows: list[dict[str, Any]]) -> bytes:
    from csfc_core.output.plots import compare_bars_png, sweep_lines_png

    x_name = sweep.settings["x"]
    x = next((p for p in sweep.parameters if x_name in (p.name, p.path)), None) if x_name else None
    x = x or next((p for p in sweep.parameters if _numeric(p.values)), None)
    ok = [ran(r) for r in rows]
    if x is None:  # nothing numeric to plot against: one bar per point
        labels = [", ".join(f"{p.name}={r[p.name]}" for p in sweep.parameters) for r in rows]
        return compare_bars_png(labels, [r.get("path_length_mm") if k else None for r, k in zip(rows, ok)],
                                [r.get("machining_time_s") for r in rows], title=f"csfc sweep: {sweep.job.name}")
    others = [p for p in sweep.parameters if p is not x]
    series: dict[str, tuple[list, list, list]] = {}
    for r, good in zip(rows, ok):
        label = ", ".join(f"{p.name}={r[p.name]}" for p in others)
        xs, lengths, times = series.setdefault(label, ([], [], []))
        xs.append(r[x.name])
        lengths.append(r.get("path_length_mm") if good else None)
        times.append(r.get("machining_time_s") if good else None)
    return sweep_lines_png(x.name, series, title=f"csfc sweep: {sweep.job.name}")


def _print(console: Any, name: str, sweep: Sweep, rows, timing, what) -> None:
    from csfc_core.drivers.compare import print_table

    # "name value" wraps between the two where the column is narrow; "name=value" would fold.
    labels = [f"{r['folder']}\n" + "\n".join(f"{p.name} {r[p.name]}" for p in sweep.parameters) for r in rows]
    print_table(console, name, rows, None, timing, title="csfc sweep", asked=what, labels=labels, label="point")


__all__ = ["ALIASES", "Parameter", "Sweep", "load_sweep", "point_job", "run_point", "run_sweep"]
