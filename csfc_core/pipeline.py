"""The stages of a job, in order: surface, region, strip model, grid, path, ...

Each function takes what the previous stages produced and returns a value;
:func:`run_job` strings them together and collects the files to write. The
stages only know the plugin interfaces: which surface, cutter, generator and
strategy run is decided by the job and the registry.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InputError
from .geometry import Surface
from .interfaces import (
    CutterModel,
    GridRequest,
    Kinematics,
    LoadContext,
    PathRequest,
    PostRequest,
    Progress,
    VerifyRequest,
    no_progress,
)
from .job import Job
from .model import Grid, MoveKind, Toolpath
from .output import OutputSet, npz_bytes
from .region import Region
from .registry import Registry

#: Stages a run can stop after (``csfc run --until``), in order.
STAGES = ("grid", "path", "orient", "post")


# ------------------------------------------------------------------ builders
def build_surface(job: Job, registry: Registry) -> Surface:
    loader = registry.load("surface", job.plugin_name("surface"))()
    context = LoadContext(source=job.source, base_dir=job.base_dir)
    return loader.load(job.plugin_options("surface"), context)


def build_region(job: Job, surface: Surface) -> Region:
    """The region of the job: inline loops, a DXF file, the CAD face's trims, or the domain."""
    section = job["region"]
    if section["dxf"] is not None:
        from .region_dxf import load_dxf_region

        return load_dxf_region(section["dxf"], domain=surface.domain, source=job.source)
    if section["outer"] is not None or section["holes"]:
        (u0, u1), (v0, v1) = surface.domain
        outer = section["outer"] or [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
        return Region(outer, section["holes"], domain=surface.domain, source=job.source, field="region")
    if surface.trim_region is not None:
        return surface.trim_region
    return Region.whole_domain(surface.domain)


def check_surface(job: Job, surface: Surface, region: Region) -> None:
    """Reject surfaces with vanishing normals or non-finite values in the region."""
    from .surface_check import check_surface as check

    check(surface, region, source=job.source)


def build_cutter(job: Job, registry: Registry) -> CutterModel:
    cls = registry.load("cutter", job.plugin_name("cutter"))
    options = dict(job.plugin_options("cutter"))
    return cls.from_options(options)


def build_strip(job: Job, surface: Surface, cutter: CutterModel) -> Any:
    from .strip import StripModel

    o = job["orientation"]
    return StripModel(
        surface,
        cutter,
        job.scallop,
        lead_deg=o["lead"],
        tilt_deg=o["tilt"],
        fixed_lead=o["fixed_lead"],
        source=job.source,
    )


@dataclass
class Setup:
    """Everything the grid and path stages need, built once per job."""

    job: Job
    surface: Surface
    region: Region
    cutter: CutterModel
    strip: Any


def prepare(job: Job, registry: Registry) -> Setup:
    """Build and check surface, region, cutter and strip model (no files written)."""
    surface = build_surface(job, registry)
    region = build_region(job, surface)
    check_surface(job, surface, region)
    cutter = build_cutter(job, registry)
    strip = build_strip(job, surface, cutter)
    return Setup(job, surface, region, cutter, strip)


def make_grid(setup: Setup, registry: Registry, progress: Progress = no_progress) -> Grid:
    job = setup.job
    generator = registry.load("grid", job.plugin_name("grid"))()
    shape = job["grid"]["shape"]
    options = dict(job.plugin_options("grid"))
    if job["region"]["corners"] is not None:
        options.setdefault("corners", job["region"]["corners"])
    request = GridRequest(
        surface=setup.surface,
        region=setup.region,
        strip=setup.strip,
        options=options,
        shape=tuple(shape) if shape is not None else None,
        progress=progress,
        source=job.source,
    )
    return generator.generate(request)


def make_path(setup: Setup, grid: Grid, registry: Registry, progress: Progress = no_progress) -> Toolpath:
    job = setup.job
    strategy = registry.load("path", job.plugin_name("path"))()
    request = PathRequest(
        surface=setup.surface,
        region=setup.region,
        grid=grid,
        strip=setup.strip,
        options=job.plugin_options("path"),
        chord_tolerance=job.chord_tolerance,
        progress=progress,
        source=job.source,
    )
    return strategy.plan(request)


# ------------------------------------------------------- orientation and post
def build_kinematics(setup: Setup, registry: Registry) -> Kinematics:
    """The job's machine (``[machine]``, default model ``xyzac-trt``)."""
    job = setup.job
    options = dict(job.plugin_options("machine"))
    if "tool_length" in options and "tool_length" not in job.raw.get("machine", {}):
        options["tool_length"] = setup.cutter.cutter.length  # head chains pivot about the spindle
    model = registry.load("machine", job.plugin_name("machine"))()
    return model.build(options, LoadContext(source=job.source, base_dir=job.base_dir, section="machine"))


def _located(job: Job, exc: InputError) -> InputError:
    return exc.located(source=job.source)


def orient_and_refine(setup: Setup, path: Toolpath, registry: Registry, report: dict[str, Any]):
    """Orient the CC path (lead, tilt, smoothing, gouge check), then bound the kinematic error."""
    from .kinematic import limit_kinematic_error
    from .orient import Orienter, OrientOptions, orient_path

    job = setup.job
    o = job["orientation"]
    options = OrientOptions(
        max_axis_step_deg=o["max_axis_step"],
        gouge_check=o["gouge_check"],
        gouge_tolerance_mm=job.gouge_tolerance,
        max_lead_deg=o["max_lead"],
    )
    try:
        orienter = Orienter(setup.surface, setup.strip, setup.cutter, options, job.source, setup.region)
        oriented = orient_path(
            path, setup.surface, setup.region, setup.strip, setup.cutter, options, source=job.source, orienter=orienter
        )
        kin = build_kinematics(setup, registry)
        refined, joints, kin_report = limit_kinematic_error(oriented, kin, orienter, job.kinematic_tolerance)
    except InputError as exc:
        raise _located(job, exc) from None
    on = np.isfinite(refined.lead_rad)
    steps = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", refined.axes[:-1], refined.axes[1:]), -1, 1)))
    feed = refined.kinds[1:] == MoveKind.FEED
    report["orientation"] = {
        "lead_deg": _stats(np.degrees(refined.lead_rad[on])),
        "tilt_deg": _stats(np.degrees(refined.tilt_rad[on])),
        "max_axis_step_deg": float(steps[feed].max(initial=0.0)),
        "orientation_points_added": int(oriented.info.get("orientation_points_added", 0)),
        "retilted_poses": int(oriented.info.get("retilted_poses", 0)),
    }
    report["kinematics"] = {"machine": kin.machine.name, "chain": kin.machine.chain, **kin_report}
    report["cl_path"] = refined.metrics()
    return refined, joints, kin


def _stats(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {}
    return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())}


def write_programs(setup: Setup, result: "RunResult", registry: Registry) -> None:
    """``toolpath.cl`` (APT CLDATA, always) and one program per ``[post] formats`` entry."""
    job = setup.job
    request = PostRequest(
        toolpath=result.path,
        cutter=setup.cutter.cutter,
        kinematics=result.kinematics,
        post=job["post"],
        job_name=job.name,
    )
    formats = ["apt-cl"] + [f for f in job["post"]["formats"] if f != "apt-cl"]
    programs = []
    for name in formats:
        post = registry.load("post", name)()
        try:
            data = post.write(request)
        except InputError as exc:
            raise _located(job, exc) from None
        filename = "toolpath.cl" if name == "apt-cl" else f"{job.name}{post.extension}"
        result.outputs.add(filename, data)
        programs.append({"format": name, "file": filename})
    result.report["programs"] = programs


def _verify_options(job: Job) -> dict[str, Any]:
    """The verifier's options; straight moves may cut below a curved surface by up to the
    chord tolerance by design, so that is the default gouge tolerance."""
    options = dict(job.plugin_options("verify"))
    if "gouge_tolerance" in options and "gouge_tolerance" not in job.raw.get("verify", {}):
        options["gouge_tolerance"] = job.chord_tolerance
    return options


def verify_toolpath(
    setup: Setup, toolpath: Toolpath, registry: Registry, progress: Progress = no_progress
) -> tuple[dict[str, Any], bytes | None]:
    """Virtual machining of a CL path with the job's verifier (``[verify] verifier``):
    the report and, when the verifier draws one, the scallop map PNG."""
    job = setup.job
    verifier = registry.load("verifier", job.plugin_name("verify"))()
    request = VerifyRequest(
        surface=setup.surface,
        region=setup.region,
        cutter=setup.cutter.cutter,
        toolpath=toolpath,
        scallop=job.scallop,
        options=_verify_options(job),
        progress=progress,
    )
    try:
        report = verifier.verify(request)
    except InputError as exc:
        raise _located(job, exc) from None
    picture = getattr(verifier, "scallop_png", None)
    png = picture() if callable(picture) else None
    return {"verifier": job.plugin_name("verify"), "status": "done", **report}, png


def verify_result(setup: Setup, result: "RunResult", registry: Registry, progress: Progress) -> None:
    """Verify the run's CL path; the report goes into report.json, the map into scallop.png."""
    report, png = verify_toolpath(setup, result.path, registry, progress)
    if png is not None:
        result.outputs.add("scallop.png", png)
    result.report["verification"] = report


#: Report keys that measure the machine, not the job: kept out of report.json
#: (which must be byte-identical for the same job) and written to timing.json.
TIMING_KEYS = ("time_s", "elapsed_s", "pairs_per_second")


def _move_timing(report: dict[str, Any], timing: dict[str, Any], prefix: str = "") -> None:
    for key in list(report):
        value = report[key]
        if key in TIMING_KEYS:
            timing[f"{prefix}{key}"] = report.pop(key)
        elif isinstance(value, dict):
            _move_timing(value, timing, f"{prefix}{key}.")


# --------------------------------------------------------------------- files
def toolpath_csv(path: Toolpath) -> str:
    """The CC path as CSV, one row per point, fixed precision (reproducible)."""
    header = "index,kind,u,v,x,y,z,nx,ny,nz,fx,fy,fz"
    cols = np.column_stack([path.uv, path.points, path.normals, path.feed])
    lines = [header]
    for k, (kind, row) in enumerate(zip(path.kinds, cols)):
        values = ",".join("" if not np.isfinite(x) else f"{x:.6f}" for x in row)
        lines.append(f"{k},{int(kind)},{values}")
    return "\n".join(lines) + "\n"


def grid_npz(grid: Grid) -> bytes:
    arrays = {"U": grid.U, "V": grid.V, "mask": grid.active}
    return npz_bytes(**arrays)


@dataclass
class RunResult:
    """What a run produced: the stage values, the report and the files."""

    setup: Setup
    grid: Grid | None = None
    path: Toolpath | None = None
    joints: Any = None
    kinematics: Any = None
    report: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    outputs: OutputSet = field(default_factory=OutputSet)


def run_job(
    job: Job,
    registry: Registry,
    *,
    until: str | None = None,
    verify: bool = True,
    plots: bool | None = None,
    progress: Progress = no_progress,
    reuse: tuple[Setup, Grid, float] | None = None,
) -> RunResult:
    """Run the stages up to ``until`` (default: every stage available).

    ``reuse = (setup, grid, seconds)`` skips building the setup and the grid
    (``csfc compare`` makes each grid once for all strategies). Nothing is
    written here: the caller commits ``result.outputs``.
    """
    if until is not None and until not in STAGES:
        raise ValueError(f"unknown stage {until!r}")
    last = STAGES.index(until) if until is not None else len(STAGES) - 1
    want_plots = job["output"]["plots"] if plots is None else plots
    if reuse is None:
        clock = time.perf_counter()
        setup = prepare(job, registry)
        result = RunResult(setup)
        result.timing["prepare_s"] = time.perf_counter() - clock
        clock = time.perf_counter()
        grid = result.grid = make_grid(setup, registry, progress)
        result.timing["grid_s"] = time.perf_counter() - clock
    else:
        setup, grid, grid_seconds = reuse
        result = RunResult(setup, grid=grid)
        result.timing["grid_s"] = grid_seconds
    result.outputs.add("grid.npz", grid_npz(grid))
    result.report["grid"] = {"generator": job.plugin_name("grid"), **grid.info.get("report", {})}
    if want_plots:
        from . import plots as plotting

        result.outputs.add("grid.png", plotting.grid_png(setup.surface, setup.region, grid, title=f"{job.name}: {job.plugin_name('grid')} grid"))

    if last >= STAGES.index("path"):
        clock = time.perf_counter()
        path = result.path = make_path(setup, grid, registry, progress)
        result.timing["path_s"] = time.perf_counter() - clock
        result.outputs.add("toolpath.csv", toolpath_csv(path))
        result.report["path"] = {
            "strategy": job.plugin_name("path"),
            **path.metrics(),
            **{k: v for k, v in path.info.items() if isinstance(v, (int, float, str, bool))},
        }
        if want_plots:
            from . import plots as plotting

            result.outputs.add("toolpath.png", plotting.path_png(setup.surface, setup.region, path, title=f"{job.name}: {job.plugin_name('grid')} + {job.plugin_name('path')}"))

    if last >= STAGES.index("orient"):
        clock = time.perf_counter()
        result.path, result.joints, kin = orient_and_refine(setup, result.path, registry, result.report)
        result.kinematics = kin
        result.timing["orient_s"] = time.perf_counter() - clock
        from .timing_model import machining_time

        result.report["machining_time"] = machining_time(result.path, job["post"])

    if last >= STAGES.index("post"):
        clock = time.perf_counter()
        write_programs(setup, result, registry)
        result.timing["post_s"] = time.perf_counter() - clock

    result.report["job"] = job.name
    if last >= STAGES.index("post") and verify and job["verify"]["enabled"]:
        clock = time.perf_counter()
        verify_result(setup, result, registry, progress)
        result.timing["verify_s"] = time.perf_counter() - clock
    else:
        result.report["verification"] = {"status": "skipped"}
    _move_timing(result.report, result.timing)
    result.outputs.add_json("report.json", result.report)
    result.outputs.add_json("timing.json", result.timing)

    # report.html (csfc_core/report_html.py): the report's tables and the PNGs above, self-contained.
    from . import report_html

    result.outputs.add("report.html", report_html.run_report(result))
    return result
