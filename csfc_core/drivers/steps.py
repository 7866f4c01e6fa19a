"""The work of each stage: read the job, ask the plugin or stage module, record the result.

Every ``*_stage(state)`` function is one row of the stage table
(:data:`csfc_core.drivers.pipeline.STAGES`). The ``build_*``/``make_*``
helpers do the same work without a :class:`RunState`, for ``csfc compare``,
``csfc verify``, benchmarks and tests.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from csfc_core import __version__
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.interfaces import (
    CutterModel,
    GridRequest,
    Kinematics,
    LoadContext,
    OrientRequest,
    PathRequest,
    PostRequest,
    Progress,
    Verifier,
    VerifyRequest,
    no_progress,
)
from csfc_core.contracts.job import Job
from csfc_core.contracts.model import Grid, MoveKind, Toolpath
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import Registry
from csfc_core.drivers.run_state import RunState, Setup
from csfc_core.output.files import npz_bytes, stl_bytes


# ------------------------------------------------------------------ builders
def build_surface(job: Job, registry: Registry) -> Surface:
    loader = registry.load("surface", job.plugin_name("surface"))()
    context = LoadContext(source=job.source, base_dir=job.base_dir)
    return loader.load(job.plugin_options("surface"), context)


def build_region(job: Job, surface: Surface) -> Region:
    """The region of the job: inline loops, a DXF file, the CAD face's trims, or the domain."""
    region = _region_loops(job, surface)
    region.open_holes = bool(job["region"]["open_holes"])
    return region


def _region_loops(job: Job, surface: Surface) -> Region:
    section = job["region"]
    if section["dxf"] is not None:
        from csfc_core.stages.region_dxf import load_dxf_region

        return load_dxf_region(section["dxf"], domain=surface.domain, source=job.source)
    if section["outer"] is not None or section["holes"]:
        (u0, u1), (v0, v1) = surface.domain
        outer = section["outer"] or [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]
        return Region(outer, section["holes"], domain=surface.domain, source=job.source, field="region")
    if surface.trim_region is not None:
        return surface.trim_region
    return Region.whole_domain(surface.domain)


def build_cutter(job: Job, registry: Registry) -> CutterModel:
    cls = registry.load("cutter", job.plugin_name("cutter"))
    return cls.from_options(dict(job.plugin_options("cutter")))


def build_strip(job: Job, surface: Surface, cutter: CutterModel):
    """The job's strip model (:class:`~csfc_core.stages.strip.ScallopStrip`)."""
    from csfc_core.stages.strip import ScallopStrip

    o = job["orientation"]
    return ScallopStrip(
        surface, cutter, job.scallop, lead_deg=o["lead"], tilt_deg=o["tilt"], fixed_lead=o["fixed_lead"],
        swept=job["tolerance"]["strip"] == "swept", gouge_tolerance=job.gouge_tolerance, source=job.source,
    )


def prepare(job: Job, registry: Registry) -> Setup:
    """Build and check surface, region, cutter and strip model (no files written)."""
    grid_options(job, registry)  # a grid that contradicts the path is refused before any work
    state = RunState(job, registry)
    for stage in (surface_stage, region_stage, strip_stage):
        stage(state)
    return state.setup


def grid_options(job: Job, registry: Registry) -> dict[str, Any]:
    """The grid generator's options for ``job``: the job's, with the region's corners, and with
    ``direction`` from the path strategy (:meth:`PathStrategy.grid_direction`) where the
    generator has that option and the job leaves it unset, so that the grid is constrained in
    the families the path feeds along. A grid direction that contradicts the path's is an error:
    a one-direction grid under a space-filling path, or tracks across the constrained family."""
    options = dict(job.plugin_options("grid"))
    if job["region"]["corners"] is not None:
        options.setdefault("corners", job["region"]["corners"])
    if "direction" not in options:
        return options  # a generator without the option: it decides alone
    strategy = registry.load("path", job.plugin_name("path"))()
    wanted = strategy.grid_direction({k: v for k, v in job.plugin_options("path").items() if v is not None})
    given = (job.raw.get("grid") or {}).get("direction")
    if given is None:
        options["direction"] = wanted
    elif given != wanted and not (given == "both" and wanted in ("u", "v")):
        need = "crosses both grid families" if wanted == "both" else f'runs its tracks along {wanted} (direction = "{wanted}")'
        raise InputError(
            f'is "{given}", but the {job.plugin_name("path")} path {need}: leave it unset and the grid '
            f"follows the path",
            source=job.source,
            field="grid.direction",
        )
    return options


def make_grid(setup: Setup, registry: Registry, progress: Progress = no_progress) -> Grid:
    job = setup.job
    generator = registry.load("grid", job.plugin_name("grid"))()
    shape = job["grid"]["shape"]
    options = grid_options(job, registry)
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


def build_kinematics(setup: Setup, registry: Registry) -> Kinematics:
    """The job's machine (``[machine] model``)."""
    job = setup.job
    options = dict(job.plugin_options("machine"))
    if "tool_length" in options and "tool_length" not in job.raw.get("machine", {}):
        options["tool_length"] = setup.cutter.cutter.length  # head chains pivot about the spindle
    model = registry.load("machine", job.plugin_name("machine"))()
    return model.build(options, LoadContext(source=job.source, base_dir=job.base_dir, section="machine"))


def _verify_options(job: Job) -> dict[str, Any]:
    """The verifier's options; straight moves may cut below a curved surface by up to the
    chord tolerance by design, so that is the default gouge tolerance."""
    options = dict(job.plugin_options("verify"))
    if "gouge_tolerance" in options and "gouge_tolerance" not in job.raw.get("verify", {}):
        options["gouge_tolerance"] = job.chord_tolerance
    return options


def verify_toolpath(
    setup: Setup, toolpath: Toolpath, registry: Registry, progress: Progress = no_progress, *, files: bool = True
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Virtual machining of a CL path with the job's verifier (``[verify] verifier``): the
    report and, unless ``files`` is false, its files: ``scallop.png`` when the verifier draws
    one, ``machined.stl`` when the job asks for it (``[output] stl``)."""
    job = setup.job
    verifier = registry.load("verifier", job.plugin_name("verify"))()
    want_stl = bool(job["output"]["stl"])
    if want_stl and type(verifier).machined_mesh is Verifier.machined_mesh:
        machined_stl(verifier, job)  # refused before the work, with the verifier's reason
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
        raise exc.located(source=job.source) from None
    out: dict[str, bytes] = {}
    picture = getattr(verifier, "scallop_png", None) if files else None
    if callable(picture):
        out["scallop.png"] = picture()
    report = {"verifier": job.plugin_name("verify"), "status": "done", **report}
    if want_stl and files:
        out["machined.stl"] = machined_stl(verifier, job)
        report["machined_stl"] = {"file": "machined.stl", "triangles": int.from_bytes(out["machined.stl"][80:84], "little")}
    return report, out


def machined_stl(verifier: Verifier, job: Job) -> bytes:
    """``machined.stl``: the verifier's machined surface as a binary STL (mm)."""
    try:
        vertices, triangles = verifier.machined_mesh()
    except InputError as exc:
        raise exc.located(source=job.source) from None
    return stl_bytes(vertices, triangles, f"csfc {__version__} machined surface of {job.name} (mm)")


# -------------------------------------------------------------------- stages
def surface_stage(state: RunState) -> None:
    state.surface = build_surface(state.job, state.registry)


def region_stage(state: RunState) -> None:
    """The region, and a check that the surface is regular and finite over it."""
    from csfc_core.stages.surface_check import check_surface

    state.region = build_region(state.job, state.surface)
    check_surface(state.surface, state.region, source=state.job.source)


def strip_stage(state: RunState) -> None:
    """The strip model, then the job's size estimate: a job over ``[limits]`` stops here."""
    from csfc_core.stages.estimate import check_limits, estimate, region_samples

    job = state.job
    state.cutter = build_cutter(job, state.registry)
    state.strip = build_strip(job, state.surface, state.cutter)
    # A cutter too big for the surface: the error that names a radius that fits, before any grid.
    u, v, _, _ = region_samples(state.region)
    state.strip.check_gouge_free(u, v)
    shape = tuple(job["grid"]["shape"]) if job["grid"]["shape"] is not None else None
    size = estimate(state.strip, state.region, chord=job.chord_tolerance, shape=shape)
    state.report["estimate"] = size.as_report()
    state.notify(size.describe())
    check_limits(size, job["limits"], scallop=job.scallop, radius=state.cutter.cutter.radius, shape=shape,
                 source=job.source)


def grid_stage(state: RunState) -> None:
    state.grid = make_grid(state.setup, state.registry, state.progress)
    record_grid(state)


def record_grid(state: RunState) -> None:
    """grid.npz, grid.png and the grid's report section (also for a grid made once for many runs)."""
    job, grid = state.job, state.grid
    state.outputs.add("grid.npz", npz_bytes(U=grid.U, V=grid.V, mask=grid.active))
    state.report["grid"] = {"generator": job.plugin_name("grid"), **grid.info.get("report", {})}
    summary = getattr(state.strip, "swept_summary", lambda: None)()
    if summary is not None:
        state.report["strip"] = summary
    if state.plots:
        from csfc_core.output import plots

        title = f"{job.name}: {job.plugin_name('grid')} grid"
        state.outputs.add("grid.png", plots.grid_png(state.surface, state.region, grid, title=title))


def path_stage(state: RunState) -> None:
    job = state.job
    path = state.path = make_path(state.setup, state.grid, state.registry, state.progress)
    state.outputs.add("toolpath.csv", toolpath_csv(path))
    state.report["path"] = {
        "strategy": job.plugin_name("path"),
        **path.metrics(),
        **{k: v for k, v in path.info.items() if isinstance(v, (int, float, str, bool))},
    }
    if not state.redraws_path:  # the kinematics stage replaces this picture: drawing it would be wasted
        draw_path(state)


def draw_path(state: RunState) -> None:
    """toolpath.png of the path as it stands: the CC path after the path stage, redrawn after the
    kinematics stage with the tool axes and the approach, retract and linking moves."""
    if state.plots:
        from csfc_core.output import plots

        job = state.job
        title = f"{job.name}: {job.plugin_name('grid')} grid + {job.plugin_name('path')} path"
        state.outputs.replace("toolpath.png", plots.path_png(state.surface, state.region, state.path, title=title))


def orient_stage(state: RunState) -> None:
    """The job's orientation policy (``[orientation] policy``) turns the CC path into the CL path."""
    job = state.job
    policy = state.orientation = state.registry.load("orientation", job.plugin_name("orientation"))()
    request = OrientRequest(
        surface=state.surface,
        region=state.region,
        strip=state.strip,
        cutter=state.cutter,
        toolpath=state.path,
        options=job.plugin_options("orientation"),
        gouge_tolerance=job.gouge_tolerance,
        progress=state.progress,
        source=job.source,
    )
    try:
        oriented = state.path = policy.orient(request)
    except InputError as exc:
        raise exc.located(source=job.source) from None
    state.report["orientation"] = {
        "orientation_points_added": int(oriented.info.get("orientation_points_added", 0)),
        "retilted_poses": int(oriented.info.get("retilted_poses", 0)),
    }
    _describe_cl_path(state)


def kinematics_stage(state: RunState) -> None:
    """The approach moves (``[post] approach``), the job's machine, points added where joint
    interpolation leaves the tolerance, and cuts for unwinding where a continuous axis would wind
    past the machine's turns."""
    from csfc_core.stages.approach import add_approaches

    job = state.job
    try:
        kin = state.kinematics = build_kinematics(state.setup, state.registry)
        state.path, approach = add_approaches(state.path, job["post"], job.chord_tolerance)
        state.path, state.joints, kin_report, windup = refine_and_unwind(state, kin)
    except InputError as exc:
        raise exc.located(source=job.source) from None
    state.report["kinematics"] = {"machine": kin.machine.name, "chain": kin.machine.chain, **kin_report,
                                  "rotary": rotary_report(state.path, state.joints, kin, job), "approach": approach,
                                  "windup": windup}
    _describe_cl_path(state)
    draw_path(state)


def refine_and_unwind(state: RunState, kin: Kinematics):
    """Kinematic refinement, first without a limit on the continuous axes' turns; where the refined
    path winds one past the machine's turns it is cut for unwinding (:mod:`csfc_core.stages.windup`),
    the new entries get the job's approach and the path is refined again. The first round that needs
    no cut gives the path and its joints (they are checked against the turns: refining that path
    once more would add points and move the held axes, and could wind it again).
    Returns the path, its joints, the refinement report and the windup report."""
    from csfc_core.stages.approach import add_approaches
    from csfc_core.stages.kinematic_error import _unlimited_turns, concave_bend, limit_kinematic_error
    from csfc_core.stages.windup import check_turns, continuous_columns, rapid_plane, unwind_at_cuts

    job = state.job

    def refine(path):
        return limit_kinematic_error(path, kin, state.orientation, job.kinematic_tolerance,
                                     cutter=state.cutter.cutter, chord=job.chord_tolerance,
                                     gouge_tolerance=job.gouge_tolerance,
                                     bend=lambda p: concave_bend(state.surface, p))

    path, added, report, joints = state.path, 0, None, None
    windup: dict[str, Any] = {"unwind_retracts": 0, "approach_points_added": 0}
    for _ in range(UNWIND_ROUNDS if continuous_columns(kin)[0] else 0):
        path, joints, report = _unlimited_turns(kin, lambda: refine(path))
        added += report["points_added"]
        path, entries, cut = unwind_at_cuts(path, joints, kin, rapid_z=rapid_plane(path, clearance(job)),
                                            lift=float(job["post"]["approach_height"]))
        if not len(entries):
            break
        report = None
        path, entry_report = add_approaches(path, job["post"], job.chord_tolerance, only=entries)
        windup["unwind_retracts"] += cut["unwind_retracts"]
        windup["approach_points_added"] += entry_report["points_added"]
    if report is None:  # no continuous axis, or the rounds ran out: within the turns, or the error naming the point
        path, joints, report = refine(path)
        report["points_added"] += added
    else:
        check_turns(joints, kin)
        report["points_added"] = added
    return path, joints, report, windup


#: Rounds of cutting for unwinding: the points a round adds (approaches, refinement) and the held
#: lines of the singular cone across the new air moves may move the continuous axes, so the next
#: round checks again (the dxf-islands tutorial's plate needs four).
UNWIND_ROUNDS = 8


def rotary_report(path: Toolpath, joints: np.ndarray, kin: Kinematics, job: Job) -> dict[str, Any]:
    """Per rotary axis: the largest speed the program asks (deg/min, within the machine's limit),
    the total travel and the range turned (deg)."""
    from csfc_core.stages.axis_limits import path_minutes, rotary_motion

    minutes = path_minutes(path.tips, joints, path.kinds, job["post"], kin.machine)
    return rotary_motion(joints, minutes, kin.machine)


def _describe_cl_path(state: RunState) -> None:
    """Lead, tilt and axis-step statistics, CL metrics and machining time of the CL path as it stands."""
    from csfc_core.stages.machining_time import machining_time

    path = state.path
    on = np.isfinite(path.lead_rad)
    steps = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", path.axes[:-1], path.axes[1:]), -1, 1)))
    feed = path.kinds[1:] == MoveKind.FEED
    state.report["orientation"].update(
        lead_deg=_stats(np.degrees(path.lead_rad[on])),
        tilt_deg=_stats(np.degrees(path.tilt_rad[on])),
        max_axis_step_deg=float(steps[feed].max(initial=0.0)),
    )
    state.report["cl_path"] = path.metrics()
    kin = state.kinematics
    joints = state.joints if kin is not None and state.joints is not None and len(state.joints) == len(path) else None
    state.report["machining_time"] = machining_time(path, state.job["post"], joints, None if kin is None else kin.machine)


def _stats(x: np.ndarray) -> dict[str, float]:
    if x.size == 0:
        return {}
    return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())}


def clearance(job: Job) -> float:
    """The job's one clearance (mm): ``[path] safe_height`` (the path plugin's option and default), or
    5 mm for a path plugin that declares none."""
    value = job["path"].get("safe_height")
    return float(value) if value is not None else DEFAULT_CLEARANCE


#: Clearance (mm) of a job whose path plugin has no ``safe_height`` option.
DEFAULT_CLEARANCE = 5.0


def post_request(job: Job, path: Toolpath, cutter, kinematics: Kinematics | None) -> PostRequest:
    """The postprocessors' request: ``[post]`` with the smoothing tolerance defaulted to the chord
    tolerance, and the job's clearance."""
    post = dict(job["post"])
    if post.get("smoothing_tolerance") is None:
        post["smoothing_tolerance"] = job.chord_tolerance
    return PostRequest(toolpath=path, cutter=cutter, kinematics=kinematics, post=post, job_name=job.name,
                       safe_height=clearance(job))


def post_stage(state: RunState) -> None:
    """``toolpath.cl`` (APT CLDATA, always) and one program per ``[post] formats`` entry."""
    job = state.job
    request = post_request(job, state.path, state.cutter.cutter, state.kinematics)
    formats = ["apt-cl"] + [f for f in job["post"]["formats"] if f != "apt-cl"]
    programs = []
    for name in formats:
        post = state.registry.load("post", name)()
        try:
            data = post.write(request)
        except InputError as exc:
            raise exc.located(source=job.source) from None
        filename = "toolpath.cl" if name == "apt-cl" else f"{job.name}{post.extension}"
        state.outputs.add(filename, data)
        programs.append({"format": name, "file": filename})
    state.report["programs"] = programs


def verify_stage(state: RunState) -> None:
    """Machine the CL path virtually (the report goes into report.json, the map into scallop.png),
    then the first machine program's motion as its controller makes it (``[verify] joint_space``)."""
    from csfc_core.stages.verdict import judge

    report, files = verify_toolpath(state.setup, state.path, state.registry, state.progress)
    for name, data in files.items():
        state.outputs.add(name, data)
    state.report["verification"] = report
    joint = None
    if state.job["verify"]["joint_space"] and state.kinematics is not None:
        joint = state.report["joint_space"] = verify_first_program(state)
    state.report["verdict"] = judge(report, scallop=state.job.scallop, gouge_limit=state.job.chord_tolerance,
                                    kinematics=state.report.get("kinematics"), joint_space=joint)


def verify_first_program(state: RunState) -> dict[str, Any]:
    """Joint-space verification of the first written program its postprocessor can read back."""
    from csfc_core.contracts.errors import NotAvailableError

    for entry in state.report.get("programs", []):
        data = state.outputs.files.get(entry["file"])
        if entry["format"] == "apt-cl" or data is None:
            continue
        post = state.registry.load("post", entry["format"])()
        try:
            motion = post.read_motion(data, entry["file"])
        except NotAvailableError:
            continue
        # The run writes the CL path's scallop map only: the motion's is not drawn.
        return verify_program_motion(state.setup, motion, state.kinematics, state.registry, state.progress,
                                     files=False)[0]
    return {"status": "skipped", "reason": "no machine program that csfc can read back as joint moves"}


def verify_program_motion(setup: Setup, motion, kin: Kinematics, registry: Registry,
                          progress: Progress = no_progress, *, files: bool = True) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Deviation and virtual machining of a program's moves on the job's machine
    (:mod:`csfc_core.stages.joint_space`): the report and, unless ``files`` is false, the
    verifier's files of the motion (:func:`verify_toolpath`)."""
    from csfc_core.stages.joint_space import verify_motion

    joints = motion.joints(tuple(getattr(kin, "letters", ("A", "C"))))
    pictures: list[dict[str, bytes]] = []

    def machine(toolpath: Toolpath) -> dict[str, Any]:
        report, out = verify_toolpath(setup, toolpath, registry, progress, files=files)
        pictures.append(out)
        return report

    report = verify_motion(machine, kin, joints, motion.rapid, motion.lines, tolerance=setup.job.kinematic_tolerance,
                           lever=2.0 * setup.cutter.cutter.radius, program=motion.source)
    return report, pictures[-1]


def verify_wanted(state: RunState) -> bool:
    """Verification runs unless ``--no-verify`` or ``[verify] enabled = false``."""
    return state.verify and bool(state.job["verify"]["enabled"])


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
