"""Peer benchmark: csfc against an OpenCAMLib constant-stepover drop-cutter zigzag (issue 13).

For each ball-end job the peer is what a user would otherwise run: the job's surface
meshed as a CAD tessellation would be, and an OpenCAMLib ``BatchDropCutter`` zigzag
(3 axes, vertical tool) at a constant stepover that meets the scallop tolerance on a
plane tilted as steeply as the part. Its CL points become a csfc :class:`Toolpath`
that csfc's own verifier (the one ``csfc run`` uses, with the job's ``[verify]``
options) judges exactly like csfc's path. csfc then runs the same job (``csfc run``
in a fresh interpreter, as ``benchmarks/pipeline.py`` does), and one JSON object
gives, per job, both verdicts, CL feed length, machining-time estimate, wall time,
peak RSS and the ratios csfc / peer.

The peer, step by step (the choices are documented where they are made):

* **Stepover** (:func:`stepover`): the flat-case closed form ``w = 2 sqrt(h (2r - h))``
  times ``cos`` of the largest surface slope across the feed over the region. On a
  plane with slope ``p`` along the feed and ``q`` across it, tracks ``d`` apart in
  plan are ``d sqrt((1 + p^2 + q^2) / (1 + p^2))`` apart on the plane, at most
  ``d / cos(atan q)``, so this stepover meets ``h`` on every plane of the part (curvature
  across the feed is not in it: a convex bend raises the scallop, a concave one lowers it);
  the feed runs along x or y, whichever allows the larger stepover.
* **Mesh** (:func:`mesh`): a (u, v) grid of the surface, interior vertices jittered by
  up to :data:`JITTER` of the spacing (as a CAD tessellation would be, and because
  OpenCAMLib is several times slower when mesh vertices line up with the sample
  lines), two triangles per cell. The spacing is refined until the chord error the
  triangles leave (measured at their edge midpoints and centroids) is within the
  job's chord tolerance: that is the gouge allowance the verifier grants csfc's
  straight moves, and the mesh's error is a gouge for a tool dropped on it. A
  trimmed region is meshed only where the tool may touch it (its plan view grown by
  the edge pad and the cutter radius).
* **Samples** (:func:`tracks`): tracks across the region's plan view (the region
  mapped to x, y) grown by an **edge pad** ``r sin(theta_b)``, ``theta_b`` the
  largest slope on the region's boundary: a vertical ball touches a slope
  ``r sin(theta)`` uphill of its centre, so without the pad a band along a falling
  edge is never cut. Points every :func:`point_spacing` mm along each track.
  Neighbouring track ends are joined by a dropped feed link where the link stays in
  the plan view; elsewhere the tool retracts.
* **Run**: ``BatchDropCutter`` with 2 threads, ``BallCutter(2 r)``; the CL points are
  the tool tips.

The peer's wall time and peak RSS are those of a child process that loads the job's
surface, meshes it, runs OpenCAMLib and writes the CL points (start-up included, as for
``csfc run``); csfc's wall time is its ``csfc run`` up to the programs (the verify stage
subtracted), its peak RSS the process's peak after the post stage. Verification is
timed apart for both. Machining time: csfc's estimate (:mod:`csfc_core.stages.machining_time`,
the job's ``[post]``) for both; csfc's path within its machine's axis limits, the
peer's as a 3-axis path (no rotary motion).

Run from the repository root (needs the benchmark extra: ``pip install -e '.[bench]'``)::

    python benchmarks/peer_ocl.py [--jobs blade,dome_ball,saddle_ball] [--quick]

``--jobs`` takes built-in example names, names of ``benchmarks/jobs/*.toml`` or job
file paths. ``--quick`` is a smoke run: the peer's points twice as far apart, both
verifications at twice the verifier's default sample spacing, no joint-space
verification for csfc (the job must have no ``[verify]`` section).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
JOBS = {"dome_ball": HERE / "jobs" / "dome_ball.toml", "saddle_ball": HERE / "jobs" / "saddle_ball.toml"}
DEFAULT_JOBS = ("blade", "dome_ball", "saddle_ball")
#: Largest jitter of an interior mesh vertex, as a fraction of the spacing in u and in v
#: (below 0.25 no triangle of the two-per-cell pattern can fold).
JITTER = 0.2
#: Threads of OpenCAMLib's BatchDropCutter (the machine's cores).
THREADS = 2
#: Share of the chord tolerance the straight moves between CL points may sag on the surface's
#: sharpest convex bend. The mesh may use the whole tolerance: its error peaks inside a triangle,
#: the sag halfway between two points, and the verifier's gouge is their sum only where both meet.
POINT_SAG_SHARE = 0.2
#: Longest distance (mm) between CL points along a track.
MAX_POINT_SPACING = 0.25
#: Height (mm) of the rapid plane above the highest CL point (csfc's default clearance).
CLEARANCE = 5.0


# ------------------------------------------------------------------ geometry
def stepover(h: float, r: float, slope_rad: float) -> float:
    """Constant stepover (mm, in plan) of a vertical ball of radius ``r`` for scallop ``h``
    on planes sloping at most ``slope_rad`` across the feed: ``2 sqrt(h (2r - h)) cos(slope)``.

    >>> round(stepover(0.02, 4.0, np.radians(31.8)), 3)
    0.679
    """
    return float(2.0 * np.sqrt(h * (2.0 * r - h)) * np.cos(slope_rad))


def region_samples(surface, region, n: int = 201):
    """(u, v) of an ``n`` x ``n`` grid over the region's box, inside the region."""
    u0, v0, u1, v1 = region.polygon.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, n), np.linspace(v0, v1, n), indexing="ij")
    inside = region.contains(U, V)
    return U[inside], V[inside]


def slopes(surface, u, v) -> tuple[np.ndarray, np.ndarray]:
    """|dz/dx| and |dz/dy| of the surface seen as a height field, at (u, v)."""
    n = surface.normal(u, v)
    nz = np.abs(n[..., 2])
    if np.any(nz < 1e-9):
        raise ValueError("the surface has a vertical normal: it is no height field for a 3-axis drop cutter")
    return np.abs(n[..., 0]) / nz, np.abs(n[..., 1]) / nz


def max_curvature(surface, u, v) -> float:
    """Largest |principal curvature| (1/mm) at (u, v)."""
    k1, k2, _, _ = surface.principal_curvatures(u, v)
    return float(max(np.abs(k1).max(initial=0.0), np.abs(k2).max(initial=0.0)))


def point_spacing(chord: float, kappa: float, r: float) -> float:
    """Distance (mm) between CL points along a track. A straight move of length ``d`` sags
    ``k d^2 / 8`` below a CL curve of curvature ``k``; where the surface is convex with curvature
    ``kappa`` (where a sag cuts into it), the ball centre's curve bends ``kappa / (1 + kappa r)``.
    :data:`POINT_SAG_SHARE` of the chord tolerance is allowed, at most :data:`MAX_POINT_SPACING`."""
    bend = kappa / (1.0 + kappa * r)
    if bend <= 0:
        return MAX_POINT_SPACING
    return float(min(MAX_POINT_SPACING, np.sqrt(8.0 * POINT_SAG_SHARE * chord / bend)))


def plan_loop(surface, loop: np.ndarray, pieces: int = 64) -> np.ndarray:
    """A closed (u, v) loop mapped to x, y, every edge cut into ``pieces``."""
    a, b = loop[:-1], loop[1:]
    t = np.linspace(0.0, 1.0, pieces, endpoint=False)
    uv = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)
    return surface.point(uv[:, 0], uv[:, 1])[:, :2]


def plan_view(surface, region):
    """The region's plan view: a shapely polygon in x, y (holes included)."""
    import shapely

    outer, *holes = [plan_loop(surface, loop) for loop in region.boundary_curves()]
    return shapely.make_valid(shapely.Polygon(outer, holes))


def edge_pad(surface, region, r: float) -> float:
    """``r sin(theta_b)``: how far beyond the plan view a vertical ball's centre must go for its
    contact to reach the region's boundary, ``theta_b`` the largest slope on the outer boundary."""
    loop = region.boundary_curves()[0]
    a, b = loop[:-1], loop[1:]
    t = np.linspace(0.0, 1.0, 64, endpoint=False)
    uv = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)
    sx, sy = slopes(surface, uv[:, 0], uv[:, 1])
    theta = np.arctan(np.hypot(sx, sy)).max()
    return float(r * np.sin(theta))


# ------------------------------------------------------------------ mesh
@dataclass
class Mesh:
    """Triangles on the surface: ``vertices`` (n, 3) mm, ``uv`` (n, 2), ``triangles`` (m, 3)."""

    vertices: np.ndarray
    uv: np.ndarray
    triangles: np.ndarray
    spacing_mm: float
    chord_error_mm: float


def grid_mesh(surface, spacing: float, jitter: float = JITTER, seed: int = 0, keep=None) -> Mesh:
    """The surface's domain as a (u, v) grid about ``spacing`` mm apart on the surface, interior
    vertices jittered by up to ``jitter`` of a step, two triangles per cell; ``keep(cells_xy)``
    (cells' corners in x, y, shape (c, 4, 2)) may select the cells kept. The chord error is
    measured at the triangles' edge midpoints and centroids."""
    (u0, u1), (v0, v1) = surface.domain
    pu, pv = np.meshgrid(np.linspace(u0, u1, 33), np.linspace(v0, v1, 33), indexing="ij")
    d = surface.derivatives(pu, pv, order=1)
    nu = max(2, int(np.ceil(np.linalg.norm(d.Su, axis=-1).max() * (u1 - u0) / spacing)))
    nv = max(2, int(np.ceil(np.linalg.norm(d.Sv, axis=-1).max() * (v1 - v0) / spacing)))
    U, V = np.meshgrid(np.linspace(u0, u1, nu + 1), np.linspace(v0, v1, nv + 1), indexing="ij")
    rng = np.random.default_rng(seed)
    du, dv = (u1 - u0) / nu, (v1 - v0) / nv
    U[1:-1, 1:-1] += rng.uniform(-jitter, jitter, (nu - 1, nv - 1)) * du
    V[1:-1, 1:-1] += rng.uniform(-jitter, jitter, (nu - 1, nv - 1)) * dv
    uv = np.column_stack([U.ravel(), V.ravel()])
    index = np.arange(uv.shape[0]).reshape(nu + 1, nv + 1)
    a, b, c, e = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    cells = np.stack([a, b, c, e], axis=-1).reshape(-1, 4)
    vertices = surface.point(uv[:, 0], uv[:, 1])
    if keep is not None:
        cells = cells[keep(vertices[cells][..., :2])]
    triangles = np.concatenate([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]])
    used, triangles = np.unique(triangles, return_inverse=True)
    triangles = triangles.reshape(-1, 3)
    mesh = Mesh(vertices[used], uv[used], triangles, float(spacing), 0.0)
    mesh.chord_error_mm = chord_error(surface, mesh)
    return mesh


def chord_error(surface, mesh: Mesh) -> float:
    """Largest distance (mm) from the surface to its triangles' planes, along the surface normal,
    at every triangle's edge midpoints and centroid."""
    worst = 0.0
    for start in range(0, len(mesh.triangles), 200_000):
        t = mesh.triangles[start:start + 200_000]
        weights = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [1 / 3, 1 / 3, 1 / 3]])
        uv = np.einsum("kj,tjd->tkd", weights, mesh.uv[t])
        flat = np.einsum("kj,tjd->tkd", weights, mesh.vertices[t])
        on = surface.point(uv[..., 0], uv[..., 1])
        n = surface.normal(uv[..., 0], uv[..., 1])
        worst = max(worst, float(np.abs(np.einsum("tkd,tkd->tk", on - flat, n)).max(initial=0.0)))
    return worst


def mesh(surface, tolerance: float, kappa: float, keep=None, rounds: int = 4) -> Mesh:
    """:func:`grid_mesh` refined until its chord error is within ``tolerance`` (mm).

    The first spacing is that of unjittered cells whose diagonal ``L`` sags ``kappa L^2 / 8 =
    tolerance``; each round shrinks it by the square root of the measured error's excess."""
    spacing = np.sqrt(8.0 * tolerance / max(kappa, 1e-9)) / np.sqrt(2.0)
    spacing = float(min(spacing, 2.0))
    for _ in range(rounds):
        made = grid_mesh(surface, spacing, keep=keep)
        if made.chord_error_mm <= tolerance:
            return made
        spacing *= 0.95 * np.sqrt(tolerance / made.chord_error_mm)
    return made


# ------------------------------------------------------------------ samples
def tracks(area, step: float, spacing: float, feed: str = "x") -> list[np.ndarray]:
    """Zigzag strokes over the shapely polygon ``area`` (x, y): lines along ``feed`` from one edge
    of its box to the other at most ``step`` apart, each cut to the polygon, points at most
    ``spacing`` apart, alternate lines reversed; neighbouring ends joined by a link inside the
    polygon. Returns the strokes (each an (n, 2) array of x, y the tool feeds along)."""
    import shapely

    x0, y0, x1, y1 = area.bounds
    lo, hi = (y0, y1) if feed == "x" else (x0, x1)
    a0, a1 = (x0 - 1.0, x1 + 1.0) if feed == "x" else (y0 - 1.0, y1 + 1.0)
    n = max(1, int(np.ceil((hi - lo) / step - 1e-9)))
    runs = []
    for k, c in enumerate(np.linspace(lo, hi, n + 1)):
        line = shapely.LineString([(a0, c), (a1, c)] if feed == "x" else [(c, a0), (c, a1)])
        pieces = shapely.get_parts(shapely.intersection(line, area))
        pieces = [p for p in pieces if isinstance(p, shapely.LineString) and p.length > 0]
        pieces.sort(key=lambda p: min(p.coords[0][0 if feed == "x" else 1], p.coords[-1][0 if feed == "x" else 1]))
        if k % 2:
            pieces.reverse()
        for p in pieces:
            ends = np.asarray(p.coords)[[0, -1]]
            axis = 0 if feed == "x" else 1
            if (ends[1, axis] < ends[0, axis]) != bool(k % 2):
                ends = ends[::-1]
            runs.append(_points(ends[0], ends[1], spacing))
    strokes: list[np.ndarray] = []
    grown = area.buffer(1e-6)
    for run in runs:
        if strokes:
            link = shapely.LineString([strokes[-1][-1], run[0]])
            if link.length <= 3.0 * step and grown.covers(link):
                strokes[-1] = np.vstack([strokes[-1], _points(strokes[-1][-1], run[0], spacing)[1:-1], run])
                continue
        strokes.append(run)
    return strokes


def _points(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    count = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing - 1e-9)))
    t = np.linspace(0.0, 1.0, count + 1)[:, None]
    return a + t * (b - a)


# ------------------------------------------------------------------ CL path
def toolpath_from_strokes(strokes: list[np.ndarray], safe_z: float):
    """A csfc CL :class:`Toolpath` (vertical tool axis) of CL strokes (tool tips, mm): for each
    stroke a rapid to ``safe_z`` above its start, a plunge, feeds along it and a retract; no
    cutter-contact points (NaN uv, like a CL file read back)."""
    from csfc_core.contracts.model import MoveKind, Toolpath

    tips, kinds = [], []
    for s in strokes:
        s = np.asarray(s, float)
        tips += [[s[0, 0], s[0, 1], safe_z], *s, [s[-1, 0], s[-1, 1], safe_z]]
        kinds += [MoveKind.RAPID, MoveKind.PLUNGE, *([MoveKind.FEED] * (len(s) - 1)), MoveKind.RETRACT]
    tips = np.asarray(tips, float)
    step = np.diff(tips, axis=0, append=tips[-1:] + (tips[-1:] - tips[-2:-1]))
    length = np.linalg.norm(step, axis=1, keepdims=True)
    feed = np.divide(step, length, out=np.zeros_like(step), where=length > 0)
    axes = np.tile([0.0, 0.0, 1.0], (len(tips), 1))
    uv = np.full((len(tips), 2), np.nan)
    return Toolpath(uv, tips, axes, feed, np.asarray(kinds, np.int8), axes=axes, tips=tips, info={"source": "opencamlib"})


# ------------------------------------------------------------------ the job
def job_path(name: str, folder: Path) -> Path:
    """A job file for ``name``: a file path, a ``benchmarks/jobs`` name or a built-in example
    (written into ``folder`` with its files)."""
    if name in JOBS:
        return JOBS[name]
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return path
    from csfc_core.contracts.registry import default_registry

    registry = default_registry()
    if name not in registry.names("example"):
        raise SystemExit(f"error: {name}: job: not a job file, a benchmarks/jobs name or a built-in example")
    example = registry.load("example", name)
    (folder / f"{example.name}.toml").write_text(example.text)
    for file, data in example.files.items():
        (folder / file).write_bytes(data)
    return folder / f"{example.name}.toml"


def plan(job, surface, region, quick: bool = False) -> dict:
    """The peer's choices for ``job``: stepover, feed direction, point spacing, edge pad, mesh
    tolerance (all in mm)."""
    cutter = job.raw["cutter"]
    if cutter.get("kind") != "ball":
        raise SystemExit(f"error: {job.source}: cutter.kind: the peer benchmark needs a ball cutter, got "
                         f"{cutter.get('kind')!r}")
    r, h, chord = float(cutter["radius"]), job.scallop, job.chord_tolerance
    u, v = region_samples(surface, region)
    sx, sy = slopes(surface, u, v)
    kappa = max_curvature(surface, u, v)
    view = plan_view(surface, region)
    pad = edge_pad(surface, region, r)
    area = view.buffer(pad)
    # Feeding along x the slope across the feed is dz/dy. The path is about (plan area) / stepover
    # long either way, so the direction with the larger stepover gives the shorter one.
    options = {"x": stepover(h, r, np.arctan(sy.max())), "y": stepover(h, r, np.arctan(sx.max()))}
    feed = max(options, key=lambda k: (options[k], k == "x"))
    scale = 2.0 if quick else 1.0
    return {
        "radius_mm": r, "scallop_mm": h, "chord_tolerance_mm": chord, "feed_along": feed,
        "max_slope_across_feed_deg": float(np.degrees(np.arctan((sy if feed == "x" else sx).max()))),
        "stepover_mm": options[feed], "edge_pad_mm": pad, "max_curvature_per_mm": kappa,
        "point_spacing_mm": scale * point_spacing(chord, kappa, r), "mesh_tolerance_mm": chord,
        "area": area, "trimmed": not region.is_rectangle or region.polygon.bounds != _domain_box(surface),
    }


def _domain_box(surface) -> tuple[float, float, float, float]:
    (u0, u1), (v0, v1) = surface.domain
    return (u0, v0, u1, v1)


def run_peer(job_file: Path, out: Path, quick: bool) -> None:
    """The peer alone (the child process): mesh, OpenCAMLib drop cutter, CL strokes into ``out``."""
    import shapely

    ocl = opencamlib()
    from csfc_core.contracts.job import load_job
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers.steps import build_region, build_surface

    registry = default_registry()
    job = load_job(job_file, registry)
    surface = build_surface(job, registry)
    region = build_region(job, surface)
    chosen = plan(job, surface, region, quick)
    area = chosen.pop("area")
    reach = area.buffer(chosen["radius_mm"])
    keep = None
    if chosen["trimmed"]:
        def keep(cells):
            return shapely.intersects(shapely.polygons(np.concatenate([cells, cells[:, :1]], axis=1)), reach)
    start = time.perf_counter()
    made = mesh(surface, chosen["mesh_tolerance_mm"], chosen["max_curvature_per_mm"], keep=keep)
    stl = ocl.STLSurf()
    for a, b, c in made.vertices[made.triangles].tolist():
        stl.addTriangle(ocl.Triangle(ocl.Point(*a), ocl.Point(*b), ocl.Point(*c)))
    mesh_s = time.perf_counter() - start
    strokes = tracks(area, chosen["stepover_mm"], chosen["point_spacing_mm"], chosen["feed_along"])
    xy = np.concatenate(strokes)
    floor = float(made.vertices[:, 2].min()) - 2.0 * chosen["radius_mm"] - 1.0
    drop = ocl.BatchDropCutter()
    drop.setSTL(stl)
    drop.setCutter(ocl.BallCutter(2.0 * chosen["radius_mm"], 50.0))
    drop.setThreads(THREADS)
    for x, y in xy.tolist():
        drop.appendPoint(ocl.CLPoint(x, y, floor))
    start = time.perf_counter()
    drop.run()
    drop_s = time.perf_counter() - start
    cl = np.array([[p.x, p.y, p.z] for p in drop.getCLPoints()])
    if cl.shape != (len(xy), 3) or not np.allclose(cl[:, :2], xy, atol=1e-9):
        raise SystemExit("error: opencamlib: BatchDropCutter: returned points that are not the ones asked for")
    # A point where the cutter met no triangle stays on the floor: the stroke breaks there.
    touched = cl[:, 2] > floor + 1e-6
    bounds = np.cumsum([len(s) for s in strokes])[:-1]
    cl_strokes = []
    for s, t in zip(np.split(cl, bounds), np.split(touched, bounds)):
        for piece in np.split(s, np.flatnonzero(np.diff(t.astype(int)) != 0) + 1):
            if piece[:, 2].min() > floor + 1e-6 and len(piece) >= 2:
                cl_strokes.append(piece)
    chosen.update(mesh_spacing_mm=made.spacing_mm, mesh_chord_error_mm=made.chord_error_mm,
                  triangles=int(len(made.triangles)), cl_points=int(len(cl)), strokes=len(cl_strokes),
                  mesh_s=mesh_s, drop_cutter_s=drop_s, opencamlib=str(ocl.version()))
    np.savez(out, lengths=np.array([len(s) for s in cl_strokes]), cl=np.concatenate(cl_strokes),
             plan=json.dumps(chosen))


def opencamlib():
    """The ``opencamlib`` module, or one ``error:`` line and exit 2."""
    try:
        import opencamlib as ocl
    except ImportError:
        print("error: opencamlib: not installed: the peer benchmark needs the bench extra "
              "(pip install -e '.[bench]')", file=sys.stderr)
        raise SystemExit(2) from None
    return ocl


# ------------------------------------------------------------------ both sides
def quick_job(job_file: Path, folder: Path) -> Path:
    """--quick: a copy of the job verified at twice the verifier's default sample spacing and
    without the joint-space verification (the job must have no ``[verify]`` section)."""
    import tomllib

    text = job_file.read_text(encoding="utf-8")
    raw = tomllib.loads(text)
    if "verify" in raw:
        raise SystemExit(f"error: {job_file}: verify: --quick sets the verify section itself")
    from csfc_core.contracts.model import Cutter
    from csfc_core.stages.tool_solid import ToolSolid
    from csfc_verify.verifier import default_spacing

    cut = raw["cutter"]
    cutter = Cutter(cut["kind"], radius=float(cut["radius"]), corner_radius=float(cut.get("corner_radius", 0.0)))
    default = default_spacing(ToolSolid.from_cutter(cutter), float(raw["tolerance"]["scallop"]))
    out = folder / f"quick-{job_file.name}"
    out.write_text(text + f"\n[verify]\nspacing = {2.0 * default:.6g}\njoint_space = false\n", encoding="utf-8")
    for sibling in job_file.parent.iterdir():  # files the job may name (a DXF region)
        if sibling.is_file() and sibling.suffix != ".toml" and not (folder / sibling.name).exists():
            (folder / sibling.name).write_bytes(sibling.read_bytes())
    return out


def peer(job_file: Path, quick: bool) -> dict:
    """The peer's run in a child process (wall time, peak RSS), then csfc's verifier on its CL path,
    judged as ``csfc run`` judges its own (:func:`csfc_core.stages.verdict.judge`)."""
    from csfc_core.contracts.job import load_job
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers.steps import prepare, verify_toolpath
    from csfc_core.stages.machining_time import machining_time
    from csfc_core.stages.verdict import judge

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cl.npz"
        command = [sys.executable, str(Path(__file__).resolve()), "--peer-child", str(job_file), "--out", str(out)]
        command += ["--quick"] if quick else []
        start = time.perf_counter()
        with tempfile.TemporaryFile() as err:
            child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err)
            _, status, usage = os.wait4(child.pid, 0)
            wall = time.perf_counter() - start
            err.seek(0)
            stderr = err.read().decode(errors="replace").strip()
        if os.waitstatus_to_exitcode(status) != 0:
            print(stderr.splitlines()[-1] if stderr else f"error: {job_file}: the peer run failed", file=sys.stderr)
            raise SystemExit(2)
        with np.load(out) as data:
            points, lengths, chosen = data["cl"], data["lengths"], json.loads(str(data["plan"]))
    path = toolpath_from_strokes(np.split(points, np.cumsum(lengths)[:-1]), float(points[:, 2].max()) + CLEARANCE)
    registry = default_registry()
    job = load_job(job_file, registry)
    setup = prepare(job, registry)
    start = time.perf_counter()
    report, _ = verify_toolpath(setup, path, registry, files=False)
    verify_s = time.perf_counter() - start
    verdict = judge(report, scallop=job.scallop, gouge_limit=job.chord_tolerance)
    return {
        "plan": chosen,
        "wall_s": round(wall, 3),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 3),
        "peak_rss_mb": round(usage.ru_maxrss / 1024.0, 1),
        "verify_s": round(verify_s, 3),
        **figures(verdict, report, path.metrics(), machining_time(path, job["post"])),
    }


def figures(verdict: dict, verification: dict, cl_path: dict, timing: dict) -> dict:
    """The figures both sides report: verdict, judged max scallop and uncut share, CL lengths, time."""
    judged = verification.get("judged", {})
    return {
        "verdict": verdict.get("status"),
        "reasons": verdict.get("reasons", []),
        "max_scallop_mm": judged.get("max_scallop_mm"),
        "uncut_fraction": judged.get("uncut_fraction"),
        "max_gouge_mm": verification.get("max_gouge_mm"),
        "cl_feed_length_mm": cl_path.get("cutting_length_mm"),
        "cl_other_length_mm": (cl_path.get("rapid_length_mm", 0.0) + cl_path.get("other_length_mm", 0.0)),
        "machining_time_s": timing.get("total_s"),
    }


def csfc(job_file: Path) -> dict:
    """``csfc run`` of the job in a fresh interpreter (:func:`pipeline.run_once`) and its report."""
    sys.path.insert(0, str(HERE))
    from pipeline import run_once

    run = run_once(str(job_file), verify=True, keep=("report", "timing"))
    report, timing = run.pop("report"), run.pop("timing")
    verify_s = timing.get("verify_s", 0.0)  # the CL path's and the program's verification
    return {
        "wall_s": round(run["wall_s"] - verify_s, 3),
        "wall_with_verify_s": run["wall_s"],
        "cpu_s": run["cpu_s"],
        "peak_rss_mb": round(timing.get("post_peak_rss_mb", run["process_peak_rss_mb"]), 1),
        "peak_rss_with_verify_mb": run["process_peak_rss_mb"],
        "verify_s": round(timing.get("verification.time_s", verify_s), 3),  # the CL path's, like the peer's
        "verify_stage_s": round(verify_s, 3),
        "exit_code": run["exit_code"],
        "strategy": " + ".join(strategy(job_file)),
        **figures(report.get("verdict", {}), report.get("verification", {}), report.get("cl_path", {}),
                  report.get("machining_time", {})),
        # A run that stopped with an error (exit code 2) has no verdict: its error line is the reason.
        # (Named by the job file's name alone: the folder is this machine's.)
        **({"verdict": "error", "reasons": [line.replace(str(job_file.parent) + os.sep, "")
                                            for line in run["stderr_tail"][-1:]]} if "stderr_tail" in run else {}),
    }


def strategy(job_file: Path) -> tuple[str, str]:
    """The job's grid generator and path strategy (csfc's defaults where it names none)."""
    import tomllib

    from csfc_core.contracts.job import section_default

    raw = tomllib.loads(job_file.read_text(encoding="utf-8"))
    return (raw.get("grid", {}).get("generator") or section_default("grid", "generator"),
            raw.get("path", {}).get("strategy") or section_default("path", "strategy"))


def ratios(ours: dict, theirs: dict) -> dict:
    """csfc / peer for every figure both have (none when csfc stopped with an error)."""
    out = {}
    if ours.get("verdict") == "error":
        return out
    for key in ("cl_feed_length_mm", "machining_time_s", "wall_s", "peak_rss_mb", "verify_s"):
        a, b = ours.get(key), theirs.get(key)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b > 0:
            out[key.rsplit("_", 1)[0]] = round(a / b, 3)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", help="comma-separated: examples, " + ", ".join(JOBS) + " or job files "
                        f"(default {','.join(DEFAULT_JOBS)})")
    parser.add_argument("--quick", action="store_true", help="a coarser variant for a smoke run")
    parser.add_argument("--peer-child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    from csfc_core.contracts.errors import InputError

    if args.peer_child is not None:
        try:
            run_peer(args.peer_child, args.out, args.quick)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    ocl = opencamlib()  # before any work: missing, it is one error line
    names = args.jobs.split(",") if args.jobs else list(DEFAULT_JOBS)
    sys.path.insert(0, str(HERE.parent))
    from csfc_core.drivers.measured import machine

    results = {}
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            job_file = job_path(name, Path(tmp))
            if not job_file.exists():
                print(f"error: {job_file}: job: file not found", file=sys.stderr)
                return 2
            if args.quick:
                job_file = quick_job(job_file, Path(tmp))
            theirs = peer(job_file, args.quick)
            print(json.dumps({name: {"opencamlib": theirs}}), file=sys.stderr, flush=True)  # kept if csfc fails
            ours = csfc(job_file)
        results[Path(name).stem] = {"csfc": ours, "opencamlib": theirs, "csfc_over_opencamlib": ratios(ours, theirs)}
        print(f"{name}: csfc {ours['verdict']} {ours['cl_feed_length_mm']} mm (exit code {ours['exit_code']}), "
              f"OpenCAMLib {theirs['verdict']} {theirs['cl_feed_length_mm']} mm", file=sys.stderr, flush=True)
    on = machine()
    print(json.dumps({"machine": on, "opencamlib": str(ocl.version()), "threads": THREADS, "quick": args.quick,
                      "command": "python benchmarks/peer_ocl.py" + (f" --jobs {args.jobs}" if args.jobs else "")
                      + (" --quick" if args.quick else ""), "jobs": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
