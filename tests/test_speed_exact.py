"""The speed-ups of issue 15 that must leave every output as it was (docs/performance.md).

Each test states the property the faster code relies on and checks it against the slower way:
batched strip calls give bit-identical widths, the bounded boundary search the same zones, the
swept strip's skipped searches the same answers, and the files of a run do not change.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _surfaces import Example1, Plane
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region
from csfc_core.stages.strip import ScallopStrip
from csfc_core.stages.swept_strip import _Pass, tangent_frame
from csfc_core.stages.tool_solid import ToolSolid
from csfc_cutters.ball import BallCutter
from csfc_cutters.flat import FlatCutter
from csfc_grids.control import active_pairs, evaluate_pairs, grid_pairs
from csfc_verify.zones import BoundaryDistance

SURFACE = Example1()
FLAT = ScallopStrip(SURFACE, FlatCutter(Cutter("flat", 3.0)), 0.1, lead_deg=1.0)
BALL = ScallopStrip(SURFACE, BallCutter(Cutter("ball", 3.0, 3.0)), 0.05, lead_deg=0.0)
LOCAL = ScallopStrip(SURFACE, FlatCutter(Cutter("flat", 3.0)), 0.1, lead_deg=1.0, swept=False)

unit = st.floats(0.02, 0.98)
points = st.lists(st.tuples(unit, unit, st.floats(-0.02, 0.02), st.floats(-0.02, 0.02)), min_size=1, max_size=40)


# --------------------------------------------------------------- batched strip calls
@settings(max_examples=15, deadline=None)
@given(first=points, second=points, which=st.sampled_from(["flat", "ball", "local"]))
def test_one_strip_call_for_two_sets_of_chords_is_bit_identical_to_two(first, second, which):
    """The grid now evaluates both pair families (and both chords of the narrow direction) in one
    spacing_limit call: the widths are computed point by point, so batching changes no bit."""
    strip = {"flat": FLAT, "ball": BALL, "local": LOCAL}[which]

    def chords(rows):
        a = np.array([(u, v) for u, v, _, _ in rows])
        return a, a + np.array([(du, dv) for _, _, du, dv in rows])

    (a1, b1), (a2, b2) = chords(first), chords(second)
    apart = np.r_[strip.spacing_limit(a1, b1), strip.spacing_limit(a2, b2)]
    together = strip.spacing_limit(np.r_[a1, a2], np.r_[b1, b2])
    np.testing.assert_array_equal(together, apart)
    stacked = strip.spacing_limit(np.stack([a1, a1[::-1]]), np.stack([b1, b1[::-1]]))
    np.testing.assert_array_equal(stacked[1], strip.spacing_limit(a1[::-1], b1[::-1]))


@pytest.mark.parametrize("families", ["both", "xi", "eta"])
def test_grid_pairs_are_the_pairs_of_each_family_evaluated_alone(families):
    rng = np.random.default_rng(3)
    U, V = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 7), indexing="ij")
    uv = np.stack([U, V], -1)
    uv[1:-1, 1:-1] += rng.uniform(-0.02, 0.02, uv[1:-1, 1:-1].shape)
    cells = rng.random((8, 6)) > 0.2
    xi, eta = grid_pairs(uv, cells, FLAT, families)
    act_xi, act_eta = active_pairs(cells)
    act_xi = act_xi & (families != "eta")
    act_eta = act_eta & (families != "xi")
    alone = (evaluate_pairs(uv[:-1], uv[1:], act_xi, FLAT), evaluate_pairs(uv[:, :-1], uv[:, 1:], act_eta, FLAT))
    for got, expected in zip((xi, eta), alone):
        np.testing.assert_array_equal(got.active, expected.active)
        np.testing.assert_array_equal(got.W, expected.W)
        np.testing.assert_array_equal(got.T, expected.T)


# --------------------------------------------------------------- bounded boundary search
@settings(max_examples=30, deadline=None)
@given(xy=st.lists(st.tuples(st.floats(-5, 15), st.floats(-5, 15)), min_size=1, max_size=60),
       reach=st.floats(0.05, 6.0))
def test_the_bounded_boundary_distance_is_exact_within_its_reach(xy, reach):
    """The verifier's zones compare depths with thresholds up to ``reach`` only; within it the
    bounded search gives the exact distance, beyond it the exact one or inf (never less)."""
    plane = Plane(a=10.0, b=10.0, c=0.0, d=0.0)  # 10 x 10 mm
    region = Region.whole_domain(plane.domain)
    loops = region.boundary_curves()
    pts = np.array([(x, y, 0.0) for x, y in xy])
    full = BoundaryDistance(plane, loops, step=0.05)(pts)
    bounded = BoundaryDistance(plane, loops, step=0.05, reach=reach)(pts)
    near = full <= reach
    np.testing.assert_array_equal(bounded[near], full[near])
    assert np.all((bounded[~near] == full[~near]) | np.isinf(bounded[~near]))
    for threshold in (0.0, 0.5 * reach, reach):
        np.testing.assert_array_equal(bounded < threshold, full < threshold)
        np.testing.assert_array_equal(bounded >= threshold, full >= threshold)


# --------------------------------------------------------------- swept strip
@settings(max_examples=10, deadline=None)
@given(u=unit, v=unit, theta=st.floats(0.0, 2 * np.pi), offsets=st.lists(st.floats(-3.3, 3.3), min_size=1, max_size=8))
def test_the_swept_height_skips_searches_without_changing_an_answer(u, v, theta, offsets):
    """height(y, above=h) searches between poses only where the sampled poses leave more than h:
    every comparison with h is the full search's, and so is every value above h."""
    solid = ToolSolid.from_cutter(FLAT.cutter.cutter)
    p = _Pass(FLAT, solid, np.array([u]), np.array([v]), np.array([theta]))
    y = np.array([offsets])
    h = FLAT.scallop
    full, quick = p.height(y), p.height(y, above=h)
    np.testing.assert_array_equal(quick > h, full > h)
    np.testing.assert_array_equal(quick <= h, full <= h)
    over = full > h
    np.testing.assert_array_equal(quick[over], full[over])


def test_tangent_frame_is_orthonormal_where_the_swept_strip_measures():
    # The feed angles of the lattice are measured in this frame (a guard for the test above).
    g = FLAT.geometry(np.array([0.3, 0.6]), np.array([0.2, 0.7]))
    e_u, e_v = tangent_frame(g)
    np.testing.assert_allclose(np.einsum("ij,ij->i", e_u, e_v), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(e_v, axis=1), 1.0)


# --------------------------------------------------------------- whole runs
def _job(tmp_path, text):
    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry

    registry = default_registry()
    return load_job_text(text, source="small.toml", base_dir=tmp_path, registry=registry, name="small"), registry


def test_toolpath_png_is_drawn_once_and_still_by_a_run_that_stops_at_the_path(tmp_path, monkeypatch):
    from _jobs import SMALL_JOB
    from csfc_core.drivers.pipeline import run_job
    from csfc_core.output import plots

    drawn = []
    real = plots.path_png
    monkeypatch.setattr(plots, "path_png", lambda *a, **k: drawn.append(1) or real(*a, **k))
    job, registry = _job(tmp_path, SMALL_JOB)
    stopped = run_job(job, registry, until="path")
    assert "toolpath.png" in stopped.outputs.files and len(drawn) == 1
    drawn.clear()
    oriented = run_job(job, registry, until="orient")
    assert "toolpath.png" in oriented.outputs.files and len(drawn) == 1
    drawn.clear()
    full = run_job(job, registry, until="kinematics")
    assert "toolpath.png" in full.outputs.files and len(drawn) == 1  # the kinematics stage's picture


def test_the_joint_space_verification_draws_no_map_and_reports_the_same(tmp_path):
    from _jobs import SMALL_JOB
    from csfc_core.drivers import steps
    from csfc_core.drivers.pipeline import run_job

    job, registry = _job(tmp_path, SMALL_JOB)
    run = run_job(job, registry, until="post", plots=False)
    entry = next(e for e in run.report["programs"] if e["format"] != "apt-cl")
    post = registry.load("post", entry["format"])()
    motion = post.read_motion(run.outputs.files[entry["file"]], entry["file"])
    drawn, files = steps.verify_program_motion(run.setup, motion, run.kinematics, registry)
    quiet, none = steps.verify_program_motion(run.setup, motion, run.kinematics, registry, files=False)
    assert files["scallop.png"].startswith(b"\x89PNG") and none == {}
    for report in (drawn, quiet):
        report.pop("time_s")
        report["verification"].pop("time_s")
        report["verification"].pop("pairs_per_second")
    assert quiet == drawn
