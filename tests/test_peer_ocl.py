"""benchmarks/peer_ocl.py: the OpenCAMLib peer's stepover, mesh, tracks and CL path (issue 13).

All but the last test need no opencamlib: the stepover is checked against the cusp of two ball
tracks on a tilted plane found by intersecting lines with their swept tubes, the mesh against the
surface it tessellates, and the CL path by csfc's own verifier on a plane where the scallop is
known in closed form.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st

from csfc_core.contracts.job import load_job
from csfc_core.contracts.model import MoveKind
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.steps import build_region, build_surface, prepare, verify_toolpath
from csfc_core.stages.verdict import judge

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "peer_ocl.py"
_spec = importlib.util.spec_from_file_location("peer_ocl", SCRIPT)
peer = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("peer_ocl", peer)  # dataclasses look their module up there
_spec.loader.exec_module(peer)

SADDLE = ROOT / "benchmarks" / "jobs" / "saddle_ball.toml"


def plane_job(tmp_path: Path, slope: float, h: float = 0.05, r: float = 2.0) -> Path:
    """A 20 x 20 mm plane rising ``slope`` per mm along y, ball cutter."""
    path = tmp_path / "plane.toml"
    path.write_text(f"""\
[surface]
kind = "expression"
x = "20*u"
y = "20*v"
z = "{slope}*20*v"

[cutter]
kind = "ball"
radius = {r}

[tolerance]
scallop = {h}
""")
    return path


def loaded(path: Path):
    registry = default_registry()
    job = load_job(path, registry)
    surface = build_surface(job, registry)
    return job, surface, build_region(job, surface), registry


# ------------------------------------------------------------------ stepover
def cusp_height(r: float, p: float, q: float, d: float) -> float:
    """Largest height, along the plane's normal, of the material two vertical balls leave on the
    plane z = p x + q y when their centres run along x at y = 0 and y = d (in plan)."""
    s = np.sqrt(1.0 + p * p + q * q)
    n = np.array([-p, -q, 1.0]) / s
    t = np.array([1.0, 0.0, p]) / np.sqrt(1.0 + p * p)  # the centre lines' direction
    best = 0.0
    contact = r * q / s  # in plan, a track's contact lies this far uphill of its centre
    for y in np.linspace(contact, contact + d, 2001):
        P = np.array([0.0, y, q * y])
        heights = []
        for k in (0.0, d):
            C = np.array([0.0, k, q * k + r * s])  # a centre: r along the normal above the plane
            # |(P + a n - C) minus its part along t| = r: a quadratic in the height a.
            w = P - C
            wp, nq = w - (w @ t) * t, n - (n @ t) * t
            A, B, Cc = nq @ nq, 2.0 * (wp @ nq), wp @ wp - r * r
            disc = B * B - 4.0 * A * Cc
            heights.append((-B - np.sqrt(disc)) / (2.0 * A) if disc >= 0 else np.inf)
        best = max(best, max(min(heights), 0.0))
    return best


@settings(max_examples=12, deadline=None)
@given(q=st.floats(0.0, 1.2), r=st.floats(1.0, 6.0), h=st.floats(0.005, 0.2))
def test_the_stepover_leaves_the_scallop_on_a_plane_tilted_across_the_feed(q, r, h):
    w = peer.stepover(h, r, np.arctan(q))
    assert cusp_height(r, 0.0, q, w) == pytest.approx(h, rel=2e-4)


@settings(max_examples=12, deadline=None)
@given(p=st.floats(-1.2, 1.2), q=st.floats(0.0, 1.2), r=st.floats(1.0, 6.0), h=st.floats(0.005, 0.2))
def test_a_slope_along_the_feed_only_lowers_the_scallop(p, q, r, h):
    w = peer.stepover(h, r, np.arctan(q))
    assert cusp_height(r, p, q, w) <= h * (1 + 2e-4)


def test_the_stepover_is_the_flat_formula_on_a_flat_part():
    # 2 sqrt(h (2r - h)): the chord of a circle of radius r at depth h.
    assert peer.stepover(0.02, 4.0, 0.0) == pytest.approx(2 * np.sqrt(4.0**2 - (4.0 - 0.02) ** 2))


# ------------------------------------------------------------------ mesh
def in_triangles(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """For each 2-D point, whether some triangle (t, 3, 2) holds it (barycentric, 1e-9 slack)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1 = b - a, c - a
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    out = np.zeros(len(points), bool)
    for i, x in enumerate(points):
        w = x - a
        s = (w[:, 0] * v1[:, 1] - w[:, 1] * v1[:, 0]) / den
        t = (v0[:, 0] * w[:, 1] - v0[:, 1] * w[:, 0]) / den
        out[i] = np.any((s >= -1e-9) & (t >= -1e-9) & (s + t <= 1 + 1e-9))
    return out


def test_the_mesh_tiles_the_domain_and_its_vertices_lie_on_the_surface():
    job, surface, region, _ = loaded(SADDLE)
    mesh = peer.grid_mesh(surface, 2.0)
    uv = mesh.uv[mesh.triangles]
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert np.all(signed > 0), "a triangle folded"
    assert signed.sum() == pytest.approx(1.0, rel=1e-12)  # the unit (u, v) square, no gap, no overlap
    x, y, z = mesh.vertices.T
    assert np.allclose(z, (x**2 - y**2) / 120.0, atol=1e-12)  # the saddle's own formula
    # The domain's edges are not jittered: their vertices give the steps.
    steps = [np.diff(np.unique(mesh.uv[mesh.uv[:, 1 - k] == 0.0, k])).mean() for k in (0, 1)]
    interior = (mesh.uv > 1e-12).all(1) & (mesh.uv < 1 - 1e-12).all(1)
    du = mesh.uv[interior] / steps  # in steps
    off = np.abs(du - np.round(du))
    assert off.max() > 0.1 and off.max() <= peer.JITTER + 1e-9  # jittered, within the bound


def test_the_mesh_is_within_its_chord_tolerance_off_its_vertices():
    job, surface, region, _ = loaded(ROOT / "benchmarks" / "jobs" / "dome_ball.toml")
    u, v = peer.region_samples(surface, region, 41)
    tolerance = 0.05
    mesh = peer.mesh(surface, tolerance, peer.max_curvature(surface, u, v))
    assert mesh.chord_error_mm <= tolerance
    rng = np.random.default_rng(1)
    pick = rng.choice(len(mesh.triangles), 4000, replace=False)
    w = rng.dirichlet(np.ones(3), len(pick))
    corners = mesh.triangles[pick]
    uv = np.einsum("tk,tkd->td", w, mesh.uv[corners])
    flat = np.einsum("tk,tkd->td", w, mesh.vertices[corners])
    x, y = uv[:, 0] * 120 - 60, uv[:, 1] * 90 - 45
    z = 12 * (1 - (x / 75) ** 2 - (y / 60) ** 2) + 0.4 * np.sin(0.5 * x) * np.sin(0.5 * y)
    # The vertical gap at random points of random triangles, against the dome's own formula
    # (a slope of at most 32 degrees turns the normal distance into at most 1.2 x the vertical one).
    assert np.abs(z - flat[:, 2]).max() <= 1.2 * tolerance * 1.05
    assert np.abs(z - flat[:, 2]).max() > 0.2 * tolerance  # not a needlessly fine mesh


def test_a_trimmed_mesh_covers_its_region():
    job, surface, region, _ = loaded(SADDLE)
    disk = shapely.Point(0.0, 0.0).buffer(20.0)
    mesh = peer.grid_mesh(surface, 2.0, keep=lambda cells: shapely.intersects(
        shapely.polygons(np.concatenate([cells, cells[:, :1]], axis=1)), disk))
    rng = np.random.default_rng(2)
    angle, radius = rng.uniform(0, 2 * np.pi, 600), 20.0 * np.sqrt(rng.uniform(0, 1, 600))
    points = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    assert in_triangles(points, mesh.vertices[mesh.triangles][..., :2]).all()
    assert len(mesh.triangles) < 0.5 * len(peer.grid_mesh(surface, 2.0).triangles)  # trimmed indeed
    far = np.array([[28.0, 28.0], [-28.0, 27.0]])
    assert not in_triangles(far, mesh.vertices[mesh.triangles][..., :2]).any()


# ------------------------------------------------------------------ tracks and CL path
def test_tracks_cross_the_area_at_most_a_stepover_apart():
    area = shapely.Polygon([(0, 0), (30, 0), (30, 10), (15, 20), (0, 10)]).difference(shapely.Point(15, 8).buffer(3))
    strokes = peer.tracks(area, 0.9, 0.2, "x")
    points = np.concatenate(strokes)
    assert shapely.covers(area.buffer(1e-6), shapely.points(points)).all()
    # Track lines: where the tool feeds along x (links run across); the roof's apex is a point.
    lines = np.unique(np.concatenate([s[1:][np.diff(s[:, 1]) == 0, 1] for s in strokes]))
    assert np.diff(lines).max() <= 0.9 + 1e-9 and lines[0] == 0.0 and lines[-1] >= 20.0 - 0.9
    steps = np.concatenate([np.linalg.norm(np.diff(s, axis=0), axis=1) for s in strokes])
    assert steps.max() <= 0.2 + 1e-9
    assert len(strokes) > 1  # the hole and the roof break the zigzag into strokes


def test_the_cl_path_keeps_the_strokes_and_moves_vertically_between_them():
    strokes = [np.array([[0.0, 0, 1], [3, 0, 1], [3, 4, 2]]), np.array([[10.0, 0, 0], [10, 1, 0]])]
    path = peer.toolpath_from_strokes(strokes, safe_z=7.0)
    assert path.metrics()["cutting_length_mm"] == pytest.approx(3 + np.hypot(4, 1) + 1)
    assert list(path.kinds) == [MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED, MoveKind.FEED, MoveKind.RETRACT,
                                MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED, MoveKind.RETRACT]
    assert np.array_equal(path.axes, np.tile([0.0, 0, 1], (9, 1)))
    air = np.isin(path.kinds, [MoveKind.RAPID, MoveKind.RETRACT])
    assert np.all(path.tips[air, 2] == 7.0) and np.isnan(path.uv).all()
    assert np.array_equal(path.tips[~air], np.concatenate(strokes))


@pytest.mark.parametrize("scale, status", [(1.0, "pass"), (1.35, "fail")])
def test_csfc_s_verifier_judges_a_ball_zigzag_on_a_tilted_plane(tmp_path, scale, status):
    # Tips of a vertical ball on z = q y: the centre r along the normal, the tip r below it.
    q, h, r = 0.4, 0.05, 2.0
    job_file = plane_job(tmp_path, q, h, r)
    job, surface, region, registry = loaded(job_file)
    area = peer.plan_view(surface, region).buffer(peer.edge_pad(surface, region, r))
    w = scale * peer.stepover(h, r, np.arctan(q))
    tips = [np.column_stack([s, q * s[:, 1] + r * (np.sqrt(1 + q * q) - 1)]) for s in peer.tracks(area, w, 0.25)]
    path = peer.toolpath_from_strokes(tips, safe_z=20 * q + 5)
    report, _ = verify_toolpath(prepare(job, registry), path, registry, files=False)
    verdict = judge(report, scallop=h, gouge_limit=job.chord_tolerance)
    assert verdict["status"] == status, verdict["reasons"]
    judged = report["judged"]
    if status == "pass":
        assert 0.8 * h <= judged["max_scallop_mm"] <= 1.1 * h and judged["uncut_samples"] == 0
    else:
        assert judged["max_scallop_mm"] > 1.1 * h


def test_without_the_edge_pad_the_falling_edge_is_left_uncut(tmp_path):
    q, h, r = 0.8, 0.05, 4.0  # the contact 2.5 mm uphill of the centre
    job, surface, region, registry = loaded(plane_job(tmp_path, q, h, r))
    area = peer.plan_view(surface, region)
    tips = [np.column_stack([s, q * s[:, 1] + r * (np.sqrt(1 + q * q) - 1)])
            for s in peer.tracks(area, peer.stepover(h, r, np.arctan(q)), 0.25, "y")]
    report, _ = verify_toolpath(prepare(job, registry), peer.toolpath_from_strokes(tips, 13.0), registry, files=False)
    assert report["judged"]["uncut_samples"] > 0


# ------------------------------------------------------------------ the script
def test_without_opencamlib_the_script_says_so_in_one_line(tmp_path):
    (tmp_path / "opencamlib.py").write_text("raise ImportError('No module named opencamlib')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(SCRIPT), "--jobs", str(SADDLE)], capture_output=True, text=True,
                          env=env, cwd=ROOT)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("error: opencamlib:") and len(done.stderr.strip().splitlines()) == 1


def test_end_to_end_on_a_small_job(tmp_path):
    pytest.importorskip("opencamlib")
    job = tmp_path / "bump.toml"
    job.write_text("""\
[surface]
kind = "expression"
x = "16*u"
y = "16*v"
z = "1.5*exp(-((u - 0.5)**2 + (v - 0.5)**2)/0.1)"

[cutter]
kind = "ball"
radius = 2.0

[tolerance]
scallop = 0.05

[grid]
generator = "iso-parametric"

[path]
strategy = "zigzag"
""")
    done = subprocess.run([sys.executable, str(SCRIPT), "--jobs", str(job), "--quick"], capture_output=True,
                          text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)["jobs"]["bump"]
    ours, theirs, ratio = got["csfc"], got["opencamlib"], got["csfc_over_opencamlib"]
    assert ours["verdict"] == "pass" and theirs["verdict"] == "pass", theirs["reasons"]
    assert theirs["max_scallop_mm"] <= 0.055 and theirs["uncut_fraction"] == 0.0
    assert theirs["plan"]["mesh_chord_error_mm"] <= theirs["plan"]["chord_tolerance_mm"]
    # In plan the zigzag over the padded square is n + 1 tracks and n links; the CL path climbs
    # the bump, so it is a little longer than that.
    side = 16 + 2 * theirs["plan"]["edge_pad_mm"]
    n = np.ceil(side / theirs["plan"]["stepover_mm"])
    in_plan = (n + 1) * side + side
    assert in_plan <= theirs["cl_feed_length_mm"] <= 1.1 * in_plan
    assert ratio["cl_feed_length"] == pytest.approx(ours["cl_feed_length_mm"] / theirs["cl_feed_length_mm"], rel=1e-3)
    assert theirs["wall_s"] > 0 and theirs["peak_rss_mb"] > 0 and ours["machining_time_s"] > 0
