"""The nbuffer verifier on cases with known answers (scallops to 2 %)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _verify_surfaces import Cylinder, Plane, passes, region_box, toolpath
from csfc_core.contracts.interfaces import VerifyRequest
from csfc_core.contracts.model import Cutter, MoveKind
from csfc_verify.verifier import NBufferVerifier

PLANE = Plane(30.0, 30.0)
REGION = region_box(5.0, 25.0, 5.0, 25.0)  # passes run from x = -5 to 35: no end effects


def verify(surface, region, cutter, path, h=0.1, **options):
    return NBufferVerifier().verify(VerifyRequest(surface, region, cutter, path, h, options))


def tilted_flat_path(r, lead_deg, w, ys=None):
    """Flat end tilted by the lead forward in the feed direction; the CC point
    (lowest rim point) on z = 0, so the tip is r sin(lead) above the plane."""
    lam = np.radians(lead_deg)
    ys = np.arange(-3.0, 34.0, w) if ys is None else ys
    return passes(ys, -5.0, 35.0, z=r * np.sin(lam), axis=lambda d: (d * np.sin(lam), 0.0, np.cos(lam)))


@pytest.mark.parametrize("lead_deg, w", [(2.0, 4.0), (10.0, 4.0), (5.0, 5.0)])
def test_tilted_flat_end_on_a_plane(lead_deg, w):
    r = 3.0
    expected = r * np.sin(np.radians(lead_deg)) * (1 - np.sqrt(1 - (w / (2 * r)) ** 2))
    rep = verify(PLANE, REGION, Cutter("flat", r), tilted_flat_path(r, lead_deg, w))
    assert rep["max_scallop_mm"] == pytest.approx(expected, rel=0.02)
    assert rep["max_scallop_grid_mm"] <= rep["max_scallop_mm"] + 1e-12
    assert rep["p99_scallop_mm"] <= rep["max_scallop_mm"] + 1e-12
    assert rep["max_gouge_mm"] < 1e-9 and rep["gouge_samples"] == 0
    assert rep["uncut_fraction"] == 0.0 and rep["rapids_through_part"] == 0
    # Across a pass the scallop is r sin(lead) (1 - sqrt(1 - y^2 / r^2)) at the
    # distance y from it: within h = 0.1 for y <= y_h. Sample rows 0.25 mm apart
    # quantise the out-of-tolerance band of each period w to one row.
    s = 1 - 0.1 / (r * np.sin(np.radians(lead_deg)))
    y_h = r * np.sqrt(1 - s * s) if s > 0 else np.inf
    assert rep["within_tolerance_fraction"] == pytest.approx(min(1.0, y_h / (w / 2)), abs=rep["spacing_mm"] / w + 1e-9)


def test_continuous_motion_refinement_matters():
    """Sub-poses far apart: the refined minimum stays exact, the discrete one does not."""
    r, lead, w = 3.0, 10.0, 4.0
    expected = r * np.sin(np.radians(lead)) * (1 - np.sqrt(1 - (w / (2 * r)) ** 2))
    path = tilted_flat_path(r, lead, w)
    refined = verify(PLANE, REGION, Cutter("flat", r), path, pose_step=0.5)
    discrete = verify(PLANE, REGION, Cutter("flat", r), path, pose_step=0.5, refine_motion=False)
    assert refined["max_scallop_mm"] == pytest.approx(expected, rel=0.01)
    # Up to pose_step * sin(lead) too high without the refinement.
    assert discrete["max_scallop_mm"] > expected * 1.2


@pytest.mark.parametrize("w", [1.2, 2.0])
def test_ball_end_on_a_plane(w):
    r = 3.0
    expected = r - np.sqrt(r * r - (w / 2) ** 2)
    rep = verify(PLANE, REGION, Cutter("ball", r, r), passes(np.arange(-3.0, 34.0, w), -5.0, 35.0))
    assert rep["max_scallop_mm"] == pytest.approx(expected, rel=0.02)
    assert rep["max_gouge_mm"] < 1e-9 and rep["uncut_fraction"] == 0.0


def test_bull_nose_on_a_plane():
    """Upright bull nose: flat for |y| <= r - rc, then the corner arc, so the
    cusp between passes w apart is rc - sqrt(rc^2 - (w/2 - (r - rc))^2)."""
    r, rc, w = 5.0, 2.0, 7.0
    expected = rc - np.sqrt(rc * rc - (w / 2 - (r - rc)) ** 2)
    rep = verify(PLANE, REGION, Cutter("bull", r, rc), passes(np.arange(-5.0, 36.0, w), -5.0, 35.0))
    assert rep["max_scallop_mm"] == pytest.approx(expected, rel=0.02)
    assert rep["max_gouge_mm"] < 1e-9


@pytest.mark.parametrize("convex", [True, False])
def test_ball_end_along_a_cylinder(convex):
    """Passes along the axis of a cylinder of radius R, w apart in arc length."""
    R, r, w = 10.0, 3.0, 1.6
    surface = Cylinder(R, convex=convex, length=30.0, arc=14.0)
    phi = w / (2 * R)
    if convex:
        # The cusp is the crossing of the two ball sections nearer the axis.
        X = (R + r) * np.cos(phi) - np.sqrt(r * r - ((R + r) * np.sin(phi)) ** 2)
        expected = X - R
    else:
        X = (R - r) * np.cos(phi) + np.sqrt(r * r - ((R - r) * np.sin(phi)) ** 2)
        expected = R - X
    tracks = np.arange(-6.4, 6.5, w)
    tips, axes, kinds = [], [], []
    for k, v in enumerate(tracks):
        xs = (-5.0, 35.0) if k % 2 == 0 else (35.0, -5.0)
        for j, x in enumerate(xs):
            tips.append(surface.point(x, v))  # ball end on its CC point, axis along the normal
            axes.append(surface.normal(x, v))
            kinds.append(MoveKind.RAPID if k == j == 0 else MoveKind.FEED)
    path = toolpath(np.array(tips), np.array(axes), np.array(kinds))
    rep = verify(surface, region_box(5.0, 25.0, -3.0, 3.0), Cutter("ball", r, r), path)
    assert rep["max_scallop_mm"] == pytest.approx(expected, rel=0.02)
    assert rep["max_gouge_mm"] < 1e-9
    flat = r - np.sqrt(r * r - (w / 2) ** 2)
    assert (expected > flat) if convex else (expected < flat)


def test_gouging_path_is_caught_with_its_depth():
    """Flat end upright on the plane, one CL point 0.2 mm below it."""
    r, w = 3.0, 4.0
    ys = np.arange(-3.0, 34.0, w)
    path = passes(ys, -5.0, 35.0, points_per_pass=41)
    dip = int(np.flatnonzero((np.abs(path.tips[:, 0] - 15.0) < 1e-9) & (np.abs(path.tips[:, 1] - ys[5]) < 1e-9))[0])
    path.tips[dip, 2] = -0.2
    rep = verify(PLANE, REGION, Cutter("flat", r), path)
    assert rep["max_gouge_mm"] == pytest.approx(0.2, rel=0.02)
    assert rep["max_gouge_cl_index"] == dip
    u, v = rep["max_gouge_at_uv"]
    assert np.hypot(u - 15.0, v - ys[5]) <= r + 0.5
    assert rep["gouge_samples"] > 0 and 0.0 < rep["gouge_fraction"] < 0.2
    # The whole path 0.2 mm low: everything is gouged by 0.2 mm.
    low = passes(ys, -5.0, 35.0, z=-0.2)
    rep = verify(PLANE, REGION, Cutter("flat", r), low)
    assert rep["max_gouge_mm"] == pytest.approx(0.2, rel=1e-6)
    assert rep["gouge_fraction"] == pytest.approx(1.0)


def test_missing_track_leaves_an_uncut_band():
    """Upright flat end, passes 4 mm apart: without one pass a 2 mm band is uncut."""
    r, w = 3.0, 4.0
    ys = np.arange(-3.0, 34.0, w)  # ..., 9, 13, 17, ...: drop the pass at y = 13
    full = verify(PLANE, REGION, Cutter("flat", r), passes(ys, -5.0, 35.0))
    assert full["uncut_fraction"] == 0.0
    gap = passes(ys[ys != 13.0], -5.0, 35.0)
    rep = verify(PLANE, REGION, Cutter("flat", r), gap)
    band = 20.0 * (2 * w - 2 * r)
    assert rep["uncut_fraction"] == pytest.approx(band / 400.0, rel=0.05)
    assert rep["within_tolerance_fraction"] == pytest.approx(1.0 - band / 400.0, rel=0.01)


def test_rapid_through_the_part_is_reported_and_does_not_cut():
    r, w = 3.0, 4.0
    ys = np.arange(-3.0, 34.0, w)
    gap = passes(ys[ys != 13.0], -5.0, 35.0)
    base = verify(PLANE, REGION, Cutter("flat", r), gap)
    # After the last pass: retract, then a rapid along the uncut band that dives
    # from 2 mm above the plane to 2 mm below it, then retract far outside the region.
    end = gap.tips[-1]
    extra_tips = [end + [0, 0, 10.0], [-5.0, 13.0, 2.0], [35.0, 13.0, -2.0], [35.0, 13.0, 10.0]]
    extra_kinds = [MoveKind.RETRACT, MoveKind.RAPID, MoveKind.RAPID, MoveKind.RETRACT]
    tips = np.vstack([gap.tips, extra_tips])
    path = toolpath(tips, np.vstack([gap.axes, np.tile([0.0, 0, 1], (4, 1))]), np.r_[gap.kinds, extra_kinds])
    rep = verify(PLANE, REGION, Cutter("flat", r), path)
    assert rep["rapids_through_part"] == 1
    assert rep["rapids_through_part_cl_index"] == [len(gap) + 2]
    assert rep["uncut_fraction"] == pytest.approx(base["uncut_fraction"])
    assert rep["max_gouge_mm"] < 1e-9


def test_linked_passes_with_clearance_rapids_are_clean():
    r, w = 3.0, 2.0
    path = passes(np.arange(-3.0, 34.0, w), -5.0, 35.0, linked=False)
    assert np.any(path.kinds == MoveKind.RAPID)
    rep = verify(PLANE, REGION, Cutter("ball", r, r), path)
    assert rep["rapids_through_part"] == 0
    assert rep["max_scallop_mm"] == pytest.approx(r - np.sqrt(r * r - 1.0), rel=0.02)


@settings(max_examples=8, deadline=None)
@given(w=st.floats(0.8, 2.5), angle=st.floats(0.0, 180.0))
def test_ball_scallop_does_not_depend_on_the_pass_direction(w, angle):
    """Passes at any angle to the sample grid give the closed-form cusp."""
    r = 3.0
    t = np.radians(angle)
    along, across = np.array([np.cos(t), np.sin(t), 0.0]), np.array([-np.sin(t), np.cos(t), 0.0])
    centre = np.array([15.0, 15.0, 0.0])
    tips, kinds = [], []
    for k, offset in enumerate(np.arange(-16.0, 16.0 + 1e-9, w)):
        ends = (-22.0, 22.0) if k % 2 == 0 else (22.0, -22.0)
        for j, e in enumerate(ends):
            tips.append(centre + offset * across + e * along)
            kinds.append(MoveKind.RAPID if k == j == 0 else MoveKind.FEED)
    path = toolpath(np.array(tips), np.tile([0.0, 0.0, 1.0], (len(tips), 1)), np.array(kinds))
    rep = verify(PLANE, REGION, Cutter("ball", r, r), path, spacing=0.3)
    assert rep["max_scallop_mm"] == pytest.approx(r - np.sqrt(r * r - (w / 2) ** 2), rel=0.02)
    assert rep["uncut_fraction"] == 0.0


def test_the_thread_count_does_not_change_the_result(monkeypatch):
    """Sample chunks run on threads and are gathered in order: one thread or three, the same report."""
    r, lead, w = 3.0, 5.0, 4.0
    reports = []
    for threads in ("1", "3"):
        monkeypatch.setenv("CSFC_THREADS", threads)
        report = verify(PLANE, REGION, Cutter("flat", r), tilted_flat_path(r, lead, w), chunk=512)
        reports.append({k: v for k, v in report.items() if k not in ("time_s", "pairs_per_second")})
    assert reports[0] == reports[1]


def test_ball_scallop_statistics_match_the_cusp_field():
    """p99 and mean over a field of known distribution: a ball on a plane, passes w apart.

    Across the passes the scallop at distance d from the nearest pass is
    s(d) = r - sqrt(r^2 - d^2); over whole periods d is uniform on [0, w/2], so
    the area-weighted mean is (1/a) integral_0^a s(d) dd (a = w/2, closed form below)
    and the 99th percentile is s(0.99 a). Sample rows ``spacing`` apart place the
    percentile within one row of it.
    """
    r, w, spacing = 3.0, 2.4, 0.05
    a = w / 2
    region = region_box(5.0, 10.0, 5.0, 5.0 + 8 * w)  # 8 whole periods across the passes
    path = passes(5.0 + w * np.arange(-2, 11), -5.0, 35.0)
    rep = verify(PLANE, region, Cutter("ball", r, r), path, spacing=spacing)
    s = lambda d: r - np.sqrt(r * r - d * d)  # noqa: E731
    mean = r - (0.5 * a * np.sqrt(r * r - a * a) + 0.5 * r * r * np.arcsin(a / r)) / a
    assert rep["uncut_fraction"] == 0.0
    assert rep["mean_scallop_mm"] == pytest.approx(mean, rel=2e-3)
    assert s(0.99 * a - spacing) <= rep["p99_scallop_mm"] <= s(0.99 * a + spacing)
    assert rep["max_scallop_mm"] == pytest.approx(s(a), rel=0.02)
    # Share within h: d <= sqrt(2 r h - h^2), within one sample row.
    h = 0.1
    assert rep["within_tolerance_fraction"] == pytest.approx(np.sqrt(2 * r * h - h * h) / a, abs=spacing / a)


@settings(max_examples=200, deadline=None)
@given(
    rows=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 5)), min_size=1, max_size=40),
    q=st.sampled_from([0.01, 0.25, 0.5, 0.9, 0.99, 1.0]),
)
def test_weighted_quantile_is_the_quantile_of_the_repeated_values(rows, q):
    """Integer area weights are repetitions: the weighted quantile is numpy's inverted-CDF quantile of the repeats."""
    from csfc_verify.verifier import _weighted_quantile

    values, weights = (np.array(c, dtype=float) for c in zip(*rows))
    expected = np.quantile(np.repeat(values, weights.astype(int)), q, method="inverted_cdf")
    assert _weighted_quantile(values, weights, q) == expected
