"""The stages of a job, in order, as one table: :data:`STAGES`.

The table drives everything that knows the order of the stages: :func:`run_job`,
``csfc run --until`` and its choices, the ``until`` key of sweep files, the
progress messages and the pipeline page of the docs (generated from it). Each
row names the stage, the plugin kind that does its work (if one does), the
function that runs it (:mod:`csfc_core.drivers.steps`), what it adds to
report.json and the files it writes.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Callable

from csfc_core.contracts.interfaces import Progress, no_progress
from csfc_core.contracts.job import Job
from csfc_core.contracts.model import Grid
from csfc_core.contracts.registry import Registry
from csfc_core.drivers import steps
from csfc_core.drivers.run_state import RunState, Setup
from csfc_core.stages.verdict import unverified

@dataclass(frozen=True)
class Stage:
    """One row of the stage table."""

    name: str
    #: The plugin kind whose plugin does the work (``csfc plugins`` lists them), or None.
    kind: str | None
    #: The job-file key that selects that plugin, e.g. ``grid.generator``.
    selector: str | None
    run: Callable[[RunState], None]
    summary: str
    #: Sections this stage adds to report.json.
    report: tuple[str, ...] = ()
    #: Files this stage writes (``{job}`` is the job's name, ``{ext}`` the program's suffix).
    writes: tuple[str, ...] = ()
    #: When given and false for a run, the stage is skipped (its report says so).
    wanted: Callable[[RunState], bool] | None = None


STAGES: tuple[Stage, ...] = (
    Stage("surface", "surface", "surface.kind", steps.surface_stage,
          "Load the part surface S(u, v) (expression, B-spline, STEP/IGES face, composite)."),
    Stage("region", None, "region", steps.region_stage,
          "The trimmed region in (u, v): inline loops, a DXF drawing, the CAD face's trims or the whole "
          "domain; the surface is checked to be regular and finite over it."),
    Stage("strip", "cutter", "cutter.kind", steps.strip_stage,
          "The machining-strip model of the cutter, the surface and the scallop tolerance: strip widths, "
          "gouge-free lead, best feed direction; then the job's size estimate (grid nodes, CL poses, "
          "memory), and a job over `[limits]` is refused.", report=("estimate",)),
    Stage("grid", "grid", "grid.generator", steps.grid_stage,
          "The curvilinear grid of cutter-contact points (iso-parametric, Winslow or the scallop-adapted "
          "harmonic grid).", report=("grid",), writes=("grid.npz", "grid.png")),
    Stage("path", "path", "path.strategy", steps.path_stage,
          "Order the grid into one CC tool path (zigzag, spiral, Hilbert, adaptive SFC, CSFC).",
          report=("path",), writes=("toolpath.csv", "toolpath.png")),
    Stage("orient", "orientation", "orientation.policy", steps.orient_stage,
          "The orientation policy turns the CC path into the CL path: tool tip and axis per point "
          "(built in: lead from the strip model, gradual axis turns, global gouge check).",
          report=("orientation", "cl_path", "machining_time")),
    Stage("kinematics", "machine", "machine.model", steps.kinematics_stage,
          "The approach to every cut (ramp, arc or plunge); inverse kinematics of the machine, the primary "
          "rotary axis held near the singular direction and continuous axes unwound; points added where "
          "joint interpolation would leave the kinematic tolerance.", report=("kinematics", "orientation", "cl_path", "machining_time")),
    Stage("post", "post", "post.formats", steps.post_stage,
          "Write the programs: APT CLDATA always, and one program per postprocessor named in the job.",
          report=("programs",), writes=("toolpath.cl", "{job}{ext}")),
    Stage("verify", "verifier", "verify.verifier", steps.verify_stage,
          "Machine the CL path virtually: scallop heights, gouges and uncut area, by distance from the "
          "boundary; the verdict (pass or fail, and why); with `[output] stl`, the machined surface as `machined.stl`.",
          report=("verification", "verdict"), writes=("scallop.png",), wanted=steps.verify_wanted),
)

#: Files every run writes, whatever its last stage.
RUN_FILES = ("report.json", "timing.json", "report.html")

#: Report keys that measure the machine, not the job: kept out of report.json
#: (which must be byte-identical for the same job) and written to timing.json,
#: beside each stage's wall time ``{stage}_s``, its CPU time ``{stage}_cpu_s`` (all
#: threads) and the process's peak resident set size after it,
#: ``{stage}_peak_rss_mb`` (``peak_rss_mb``: after the last).
TIMING_KEYS = ("time_s", "elapsed_s", "pairs_per_second")


def peak_rss_mb() -> float | None:
    """Peak resident set size of this process so far (MiB), or None where the
    platform does not report it (no :mod:`resource` module, e.g. Windows).

    The peak is the process's, not a stage's own: read after each stage it is
    the largest footprint up to and including that stage.
    """
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # Linux reports KiB, macOS bytes.
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def stage_names() -> tuple[str, ...]:
    """The stage names in order (the choices of ``--until``)."""
    return tuple(stage.name for stage in STAGES)


def stage(name: str) -> Stage:
    """The stage called ``name``."""
    for s in STAGES:
        if s.name == name:
            return s
    raise ValueError(f"unknown stage {name!r} (stages: {', '.join(stage_names())})")


def run_job(
    job: Job,
    registry: Registry,
    *,
    until: str | None = None,
    verify: bool = True,
    plots: bool | None = None,
    progress: Progress = no_progress,
    reuse: tuple[Setup, Grid, float] | None = None,
    notify: Callable[[str], None] | None = None,
) -> RunState:
    """Run the stages in table order up to ``until`` (default: all of them).

    ``reuse = (setup, grid, seconds)`` takes the stages up to the grid as done
    (``csfc compare`` makes each grid once for all strategies). Nothing is
    written here: the caller commits ``result.outputs``.
    """
    last = stage_names().index(stage(until).name) if until is not None else len(STAGES) - 1
    state = RunState(job, registry, progress, job["output"]["plots"] if plots is None else plots, verify)
    state.redraws_path = last >= stage_names().index("kinematics")
    if notify is not None:
        state.notify = notify
    first = 0
    if reuse is None:
        steps.grid_options(job, registry)  # a grid that contradicts the path: refused before any work
    if reuse is not None:
        setup, state.grid, state.timing["grid_s"] = reuse
        state.adopt(setup)
        steps.record_grid(state)
        first = stage_names().index("grid") + 1
    for index in range(first, last + 1):
        _run_stage(state, STAGES[index], index)
    if "verification" not in state.report:
        state.report["verification"] = {"status": "skipped"}
        state.report["verdict"] = unverified(
            "verification skipped (--no-verify or [verify] enabled = false)" if last == len(STAGES) - 1
            else f"the run stopped after the {STAGES[last].name} stage",
            state.report.get("kinematics"),
        )
    state.report["job"] = job.name
    from csfc_core.output.summary import asked

    state.report["asked"] = asked(job, state.surface, state.region)
    _finish(state)
    return state


def _run_stage(state: RunState, row: Stage, index: int) -> None:
    """One stage, timed, with its progress shown as ``stage (k/n): message``."""
    if row.wanted is not None and not row.wanted(state):
        return
    outer = state.progress
    label = f"{row.name} ({index + 1}/{len(STAGES)})"

    def inner(done: float, total: float, message: str = "") -> None:
        outer(done, total, f"{label}: {message}" if message else label)

    outer(0.0, 1.0, label)
    state.progress = inner
    clock, cpu = time.perf_counter(), time.process_time()
    try:
        row.run(state)
    finally:
        state.progress = outer
    state.timing[f"{row.name}_s"] = time.perf_counter() - clock
    # CPU time of the process (every thread): on a machine shared with other work it moves less than the wall time.
    state.timing[f"{row.name}_cpu_s"] = time.process_time() - cpu
    peak = peak_rss_mb()
    if peak is not None:
        state.timing[f"{row.name}_peak_rss_mb"] = peak
        state.timing["peak_rss_mb"] = peak


def _finish(state: RunState) -> None:
    """report.json, timing.json and report.html: the files of every run."""
    from csfc_core.output import report_html

    _move_timing(state.report, state.timing)
    state.outputs.add_json("report.json", state.report)
    state.outputs.add_json("timing.json", state.timing)
    page = report_html.run_report(state.job.name, state.report, state.outputs.files)
    state.outputs.add("report.html", page)


def _move_timing(report: dict, timing: dict, prefix: str = "") -> None:
    for key in list(report):
        value = report[key]
        if key in TIMING_KEYS:
            timing[f"{prefix}{key}"] = report.pop(key)
        elif isinstance(value, dict):
            _move_timing(value, timing, f"{prefix}{key}.")
