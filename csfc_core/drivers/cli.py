"""The ``csfc`` command line (typer). Thin: parse, call the pipeline, print.

Exit codes: 0 success (a verified run passed its verdict); 2 invalid input (one
``error:`` line on stderr, no traceback unless ``--debug``); 3 out of tolerance
(the verdict failed: every file is written, one ``error: out of tolerance: ...``
line names the reasons); 130 interrupted; 1 internal error.
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
import warnings
from enum import Enum
from pathlib import Path
from typing import Iterator, Optional

import typer
from rich.console import Console

from csfc_core import __version__
from csfc_core.contracts.errors import CsfcError, InputError, OutOfToleranceError
from csfc_core.contracts.interfaces import Postprocessor, Progress
from csfc_core.output.files import check_writable

# typer ships (or depends on) click; take its exception classes from typer
# itself so either layout works.
_click_exceptions = sys.modules[typer.BadParameter.__module__]
UsageError = _click_exceptions.UsageError
ExitExceptions = tuple({typer.Exit, getattr(_click_exceptions, "Exit", typer.Exit)})
AbortExceptions = tuple({typer.Abort, getattr(_click_exceptions, "Abort", typer.Abort)})

app = typer.Typer(
    name="csfc",
    help="Five-axis finishing tool paths: scallop-adapted curvilinear grids and space-filling curves.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

stdout = Console(highlight=False, soft_wrap=True)
stderr = Console(stderr=True, highlight=False, soft_wrap=True)
#: Set by :func:`main` for ``--debug``: tracebacks, and the job's size estimate on stderr.
DEBUG = False


def _notice(message: str) -> None:
    """A notice (the size estimate) on stderr: under --debug, or above the progress bar on a terminal."""
    if DEBUG or stderr.is_terminal:
        stderr.print(message, markup=False)


# --------------------------------------------------------------------- helpers
def _registry():
    """The plugin registry; skipped plugins become one ``warning:`` line each."""
    from csfc_core.contracts.registry import PluginLoadWarning, default_registry

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PluginLoadWarning)
        registry = default_registry()
    for w in caught:
        if issubclass(w.category, PluginLoadWarning):
            stderr.print(f"warning: {w.message}", markup=False)
    return registry


@contextlib.contextmanager
def _job_file(job: str) -> Iterator[Path]:
    """A job file path; a built-in example's name is materialised in a temp folder."""
    path = Path(job)
    if path.exists() or path.suffix == ".toml" or "/" in job or "\\" in job:
        yield path
        return
    registry = _registry()
    if job not in registry.names("example"):
        raise InputError("job file not found (and no built-in example has that name)", source=job)
    example = registry.load("example", job)
    with tempfile.TemporaryDirectory(prefix="csfc-example-") as tmp:
        folder = Path(tmp)
        (folder / f"{example.name}.toml").write_text(example.text)
        for name, data in example.files.items():
            (folder / name).write_bytes(data)
        yield folder / f"{example.name}.toml"


def _load(job_path: Path):
    from csfc_core.contracts.job import load_job

    return load_job(job_path, _registry())


@contextlib.contextmanager
def progress_bar() -> Iterator[Progress]:
    """A rich progress bar on a terminal; silent when stderr is piped."""
    if not stderr.is_terminal:
        yield lambda done, total, message="": None
        return
    from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with RichProgress(
        TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), TimeRemainingColumn(), console=stderr,
        transient=True,
    ) as bar:
        task = bar.add_task("working", total=1.0)

        def update(done: float, total: float, message: str = "") -> None:
            bar.update(task, completed=done, total=max(total, 1e-12), description=message or "working")

        yield update


def _stage_enum() -> type[Enum]:
    """The ``--until`` choices: the stage table's names, in order."""
    from csfc_core.drivers.pipeline import stage_names

    return Enum("Stage", {name: name for name in stage_names()}, type=str)


Stage = _stage_enum()


# -------------------------------------------------------------------- commands
def _version_callback(value: bool) -> None:
    if value:
        stdout.print(f"csfc {__version__}", markup=False)
        raise typer.Exit()


@app.callback()
def root(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=_version_callback, help="Print the version."),
) -> None:
    """csfc: scallop-driven five-axis finishing paths. Add --debug to any command for tracebacks."""


@app.command()
def run(
    job: str = typer.Argument(..., help="Job file (TOML), or the name of a built-in example."),
    out: Path = typer.Option(..., "--out", help="Folder for the results (created if needed)."),
    until: Optional[Stage] = typer.Option(None, "--until", help="Stop after this stage."),
    no_verify: bool = typer.Option(False, "--no-verify", help="Skip virtual machining of the result."),
) -> None:
    """Run a job through the stages: surface, region, strip, grid, path, orient, kinematics, post, verify."""
    from csfc_core.drivers.pipeline import run_job

    check_writable(out)
    with _job_file(job) as path:
        loaded = _load(path)
        with progress_bar() as progress:
            result = run_job(
                loaded, _registry(), until=until.value if until else None, verify=not no_verify, progress=progress,
                notify=_notice,
            )
    written = result.outputs.commit(out)
    _summarise(result, written)
    _enforce(result.report.get("verdict", {}))


def _enforce_rows(rows: list[dict], what: str) -> None:
    """Exit 3 when any cell of a table has no passing result (its verdict failed or it did not run)."""
    from csfc_core.drivers.compare import failed

    bad = [r for r in rows if failed(r)]
    if bad:
        names = ", ".join(str(r.get("folder", "?")) for r in bad[:6]) + (", ..." if len(bad) > 6 else "")
        raise OutOfToleranceError(f"out of tolerance: {len(bad)} of {len(rows)} {what} failed ({names}); see the verdict column")


def _enforce(verdict: dict) -> None:
    """Exit 3 (after every file is written) when the verdict failed."""
    if verdict.get("status") == "fail":
        raise OutOfToleranceError("out of tolerance: " + "; ".join(verdict["reasons"]))


@app.command()
def grid(
    job: str = typer.Argument(..., help="Job file (TOML), or the name of a built-in example."),
    out: Path = typer.Option(..., "--out", help="Folder for grid.npz, grid.png and report.json."),
) -> None:
    """Make only the grid of a job (same as ``run --until grid``)."""
    run(job=job, out=out, until=Stage["grid"], no_verify=True)


def _summarise(result, written: list[Path]) -> None:
    """What was asked, the verdict, the figures with units; then the stages' details, one line each."""
    from csfc_core.output.summary import figures
    from csfc_core.stages.verdict import summary

    report = result.report
    for label, text in report["asked"].items():
        stdout.print(f"{label}: {text}", markup=False)
    stdout.print(f"verdict: {summary(report['verdict'])}", markup=False)  # scripts grep "verdict: pass"
    for label, text, _ in figures(report):
        stdout.print(f"  {label}: {text}", markup=False)
    if "grid" in report:
        g = report["grid"]
        worst = g.get("worst_ratio")
        extra = f", worst W/T {worst:.3f}" if isinstance(worst, float) else ""
        stdout.print(f"grid: {g['generator']}, {g.get('nodes', '?')} nodes{extra}", markup=False)
    if "path" in report:
        p = report["path"]
        stdout.print(f"path: {p['strategy']}, {p['turns']} turns, {p['retracts']} retracts", markup=False)
    if "kinematics" in report:
        k, o = report["kinematics"], report["orientation"]
        stdout.print(
            f"orientation: lead {o['lead_deg'].get('min', 0):.1f}..{o['lead_deg'].get('max', 0):.1f} deg, "
            f"{o['orientation_points_added']} points for smooth turns, {o['retilted_poses']} poses re-tilted; "
            f"machine {k['machine']}: {k['points_added']} points for kinematic error",
            markup=False,
        )
    stdout.print(f"wrote {len(written)} files to {written[0].parent if written else '-'} "
                 "(report.html: the same, with pictures)", markup=False)


@app.command()
def compare(
    job: str = typer.Argument("unimodal", help="Job file, or a built-in example name (default: unimodal)."),
    out: Path = typer.Option(..., "--out", help="Folder for compare.json/.md/.csv and one folder per cell."),
    grids: Optional[str] = typer.Option(None, "--grids", help="Comma-separated grid generators."),
    strategies: Optional[str] = typer.Option(None, "--strategies", help="Comma-separated path strategies."),
    processes: Optional[int] = typer.Option(
        None, "--jobs", "-j", "--processes", min=1, help="Parallel processes (default: one per core); the files do not depend on it."
    ),
) -> None:
    """Run a matrix of grid generators x path strategies, every cell verified; tabulate (Table 1)."""
    from csfc_core.drivers import compare as compare_mod

    check_writable(out)
    def names(text: Optional[str]) -> Optional[list[str]]:
        return [n.strip() for n in text.split(",") if n.strip()] or None if text else None

    with _job_file(job) as path:
        loaded = _load(path)
        rows = compare_mod.run_compare(
            loaded,
            _registry(),
            out,
            grids=names(grids),
            strategies=names(strategies),
            processes=processes,
            console=stdout,
        )
    stdout.print(f"wrote compare.json/.md/.csv, report.html and {len(rows)} cell folders to {out}", markup=False)
    _enforce_rows(rows, "cells")


@app.command()
def sweep(
    file: Path = typer.Argument(..., help="Sweep file (TOML): a base job and lists of values."),
    out: Path = typer.Option(..., "--out", help="Folder for sweep.json/.md/.csv, sweep.png and one folder per point."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Run on the Dask scheduler at this address (extra 'dask')."),
    processes: Optional[int] = typer.Option(
        None, "--jobs", "-j", "--processes", min=1, help="Local worker processes (default: one per core); the files do not depend on it."
    ),
) -> None:
    """Run a job over the cartesian product of parameter lists (tolerances, cutters, strategies...)."""
    from csfc_core.drivers.sweep import load_sweep, run_sweep

    spec = load_sweep(file, _registry())
    check_writable(out)
    rows = run_sweep(spec, out, dask=dask, processes=processes, console=stdout)
    stdout.print(f"wrote sweep.json/.md/.csv, sweep.png, report.html and {len(rows)} point folders to {out}", markup=False)
    _enforce_rows(rows, "points")


@app.command()
def verify(
    job: str = typer.Argument(..., help="Job file (TOML) the path was made for, or a built-in example name."),
    program: Path = typer.Argument(..., help="CL path (APT CLDATA, e.g. toolpath.cl) or a machine program "
                                   "(LinuxCNC .ngc, Fanuc .nc) to verify."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write verify.json and scallop.png (and machined.stl, with [output] stl = true) into this folder."),
) -> None:
    """Machine a CL path, or a program's joint motion on the job's machine, virtually: scallops,
    gouges, uncut area (and for a program the deviation of its joint moves from the CL moves)."""
    from csfc_core.output.files import OutputSet
    from csfc_core.drivers.steps import prepare, verify_toolpath
    from csfc_core.stages.verdict import judge, judge_program, summary

    if out is not None:
        check_writable(out)
    try:
        data = program.read_bytes()
    except OSError as exc:
        what = "CL file" if _program_reader(program, _registry()) is None else "program"
        raise InputError(f"cannot read {what}: {exc.strerror}", source=str(program)) from None
    with _job_file(job) as path:
        loaded = _load(path)
        registry = _registry()
        setup = prepare(loaded, registry)
        post = _program_reader(program, registry)
        with progress_bar() as progress:
            if post is None:
                toolpath = registry.load("post", "apt-cl")().read(data, source=str(program))
                report, files = verify_toolpath(setup, toolpath, registry, progress)
                verdict = judge(report, scallop=loaded.scallop, gouge_limit=loaded.chord_tolerance)
            else:
                report, files = _verify_program(setup, registry, post, data, str(program), progress)
                verdict = judge_program(report, scallop=loaded.scallop, gouge_limit=loaded.chord_tolerance)
    _print_verification(program, report, loaded.scallop)
    stdout.print(f"verdict: {summary(verdict)}", markup=False)
    if out is not None:
        outputs = OutputSet()
        outputs.add_json("verify.json", {**_without_timing(report), "verdict": verdict})
        for name, data in files.items():
            outputs.add(name, data)
        outputs.commit(out)
    _enforce(verdict)


def _program_reader(program: Path, registry):
    """The postprocessor whose programs end like ``program`` and can be read back as joint moves
    (None: APT CLDATA)."""
    suffix = program.suffix.lower()
    if suffix in (".cl", ".apt", ".cls"):
        return None
    for name in registry.names("post"):
        post = registry.load("post", name)()
        if name != "apt-cl" and post.extension == suffix and type(post).read_motion is not Postprocessor.read_motion:
            return post
    return None


def _verify_program(setup, registry, post, data: bytes, source: str, progress):
    """Joint-space verification of a machine program on the job's machine, and the verifier's files."""
    from csfc_core.drivers.steps import build_kinematics, verify_program_motion

    kin = build_kinematics(setup, registry)
    motion = post.read_motion(data, source)
    return verify_program_motion(setup, motion, kin, registry, progress)


def _without_timing(report: dict) -> dict:
    """The report without the keys that measure the machine (verify.json is reproducible)."""
    drop = ("time_s", "pairs_per_second")
    return {k: (_without_timing(v) if isinstance(v, dict) else v) for k, v in report.items() if k not in drop}


def _print_verification(program: Path, report: dict, h: float) -> None:
    machined = report.get("verification", report)
    extra = ""
    if "max_deviation_mm" in report:
        extra = (f", joint-space deviation {report['max_deviation_mm']:.4f} mm "
                 f"(limit {report['deviation_limit_mm']:.4f}, {report['moves']} moves)")
    stdout.print(
        f"verified {program} ({machined['verifier']}): max scallop {machined['max_scallop_mm']:.4f} mm "
        f"(p99 {machined['p99_scallop_mm']:.4f}, tolerance {h:g}), max gouge {machined['max_gouge_mm']:.4f} mm, "
        f"uncut {100 * machined['uncut_fraction']:.2f} %{extra}",
        markup=False,
    )


@app.command()
def plugins(as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table.")) -> None:
    """List the installed plugins by kind."""
    registry = _registry()
    if as_json:
        import json

        sys.stdout.write(json.dumps(registry.as_json(), indent=2) + "\n")
        return
    from rich.table import Table

    for kind in registry.as_json():
        table = Table(title=f"{kind} plugins", title_justify="left", show_edge=False)
        table.add_column("name")
        table.add_column("description")
        table.add_column("package (module)")
        for r in registry.registrations(kind):
            table.add_row(r.name, r.description, f"{r.package} ({r.module})")
        if not registry.registrations(kind):
            table.add_row("-", "none installed", "")
        stdout.print(table)


@app.command()
def example(
    name: Optional[str] = typer.Argument(None, help="Example to print (omit to list them)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the job (and its files) into this folder."),
) -> None:
    """List the built-in example jobs, or print one as TOML."""
    registry = _registry()
    if name is None:
        for r in registry.registrations("example"):
            stdout.print(f"{r.name:12s} {r.description}", markup=False)
        return
    if name not in registry.names("example"):
        available = ", ".join(registry.names("example")) or "none"
        raise InputError(f"no example named {name!r} (available: {available})", field="example")
    ex = registry.load("example", name)
    if out is None:
        sys.stdout.write(ex.text)
        return
    from csfc_core.output.files import OutputSet

    files = OutputSet()
    files.add(f"{ex.name}.toml", ex.text)
    for fname, data in ex.files.items():
        files.add(fname, data)
    for p in files.commit(out):
        stdout.print(f"wrote {p}", markup=False)


# ------------------------------------------------------------------------ main
def _interrupted() -> int:
    """Ctrl-C: nothing is committed before a run ends, so nothing was written (exit 130)."""
    # A plain write: the interrupt may have left rich's console mid-render.
    sys.stderr.write("error: interrupted; no file was written\n")
    sys.stderr.flush()
    return 130


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``csfc`` command; returns the exit code."""
    global DEBUG
    args = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG = "--debug" in args
    args = [a for a in args if a != "--debug"]
    try:
        result = app(args=args, prog_name="csfc", standalone_mode=False)
        if result == 130:  # typer returns Ctrl-C as exit code 130 when not standalone
            return _interrupted()
        return int(result) if isinstance(result, int) else 0
    except ExitExceptions as exc:
        return _interrupted() if exc.exit_code == 130 else exc.exit_code
    except UsageError as exc:
        if debug:
            raise
        stderr.print(f"error: {exc.format_message()}", markup=False)
        return 2
    except (*AbortExceptions, KeyboardInterrupt):
        return _interrupted()
    except CsfcError as exc:
        if debug and exc.exit_code == 2:
            raise
        sys.stdout.flush()  # what was printed comes before the error line, also when both are piped
        stderr.print(f"error: {exc}", markup=False)
        return exc.exit_code
    except Exception as exc:  # a bug in csfc: say so, briefly
        if debug:
            raise
        stderr.print(f"error: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)", markup=False)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
