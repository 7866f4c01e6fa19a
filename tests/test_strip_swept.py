"""The swept tool's strip (csfc_core/stages/swept_strip.py) against closed forms and the verifier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _surfaces import Cylinder, Example1, Plane
from csfc_core.contracts.model import Cutter, MoveKind, Toolpath
from csfc_core.contracts.region import Region
from csfc_core.stages.strip import ScallopStrip
from csfc_core.stages.swept_strip import SweptCorrection, facing_ratio, swept_halfwidths
from csfc_cutters.ball import BallCutter
from csfc_cutters.bull import BullCutter
from csfc_cutters.flat import FlatCutter

R = 3.0


def strip(surface, cutter, h=0.1, lead=1.0, **kw):
    return ScallopStrip(surface, cutter, h, lead_deg=lead, **kw)


# ------------------------------------------------------------ closed forms
@pytest.mark.parametrize("lead", [2.0, 5.0, 10.0])
def test_flat_end_on_a_plane_is_the_ellipse_closed_form(lead):
    # 2 r sqrt(1 - s^2), s = 1 - h / (r sin lam): the tool's section across the feed.
    h = 0.1
    s = 1.0 - h / (R * math.sin(math.radians(lead)))
    expected = R * math.sqrt(1.0 - s * s)
    st = strip(Plane(), FlatCutter(Cutter("flat", R)), h, lead)
    for theta in (0.0, 0.7, 2.0, math.pi):
        wl, wr = swept_halfwidths(st, np.array([0.5]), np.array([0.5]), np.array([theta]))
        assert float(wl[0]) == pytest.approx(expected, abs=0.01)
        assert float(wr[0]) == pytest.approx(expected, abs=0.01)


@pytest.mark.parametrize("h", [0.01, 0.05, 0.2])
def test_ball_end_on_a_plane_is_sqrt_2rh(h):
    st = strip(Plane(), BallCutter(Cutter("ball", R, R)), h, 0.0)
    wl, wr = swept_halfwidths(st, np.array([0.3]), np.array([0.6]), np.array([1.0]))
    expected = math.sqrt(2.0 * R * h - h * h)
    assert float(wl[0]) == pytest.approx(expected, abs=0.005)
    assert float(wr[0]) == pytest.approx(expected, abs=0.005)


@pytest.mark.parametrize("concave", [True, False])
def test_ball_around_a_cylinder_is_sqrt_2rh(concave):
    # Feed round the circumference: the normal turns along the pass (1/20 rad per mm), the
    # section across the feed is a straight line along the axis; a ball's strip is still
    # sqrt(2 r h - h^2) each side.
    h = 0.05
    surface = Cylinder(R=20.0, concave=concave)
    st = strip(surface, BallCutter(Cutter("ball", R, R)), h, 0.0)
    wl, wr = swept_halfwidths(st, np.array([50.0]), np.array([0.0]), np.array([math.pi / 2]))
    expected = math.sqrt(2.0 * R * h - h * h)
    assert float(wl[0]) == pytest.approx(expected, abs=0.005)
    assert float(wr[0]) == pytest.approx(expected, abs=0.005)


@pytest.mark.parametrize("concave", [True, False])
@pytest.mark.parametrize("cutter", ["flat", "bull"])
def test_along_a_cylinder_the_sweep_is_the_local_model(concave, cutter):
    # Translation invariant along the axis: every pose sees the same section, which is what the
    # local (Lee) model assumes; the two must agree.
    tool = FlatCutter(Cutter("flat", R)) if cutter == "flat" else BullCutter(Cutter("bull", R, 1.0))
    st = strip(Cylinder(R=25.0, concave=concave), tool, 0.05, 3.0)
    u, v = np.array([50.0]), np.array([0.2])
    wl, wr = swept_halfwidths(st, u, v, np.array([0.0]))
    g = st.geometry(u, v)
    ml, mr = st.halfwidths(u, v, g.d.Su)
    assert float(wl[0]) == pytest.approx(float(ml[0]), rel=0.02)
    assert float(wr[0]) == pytest.approx(float(mr[0]), rel=0.02)


# --------------------------------------------------------- the ridge of Example 1
def _two_tracks(st, u0, v0, gap_mm, reverse):
    """Two straight passes along u through (u0, v0 -+ gap/2) and the cusp the verifier finds between them."""
    from csfc_verify.verifier import NBufferVerifier
    from csfc_core.contracts.interfaces import VerifyRequest

    surface = st.surface
    dv = gap_mm / 100.0  # y = 100 v - 50 and z does not depend on v at fixed q... to first order
    t = np.linspace(-0.1, 0.1, 401)
    parts = []
    for k, off in enumerate((-dv / 2, dv / 2)):
        uv = np.stack([u0 + t, np.full_like(t, v0 + off)], 1)
        parts.append(uv[::-1] if (k == 1 and reverse) else uv)
    uv = np.concatenate(parts)
    pts, nrm = surface.point(uv[:, 0], uv[:, 1]), surface.normal(uv[:, 0], uv[:, 1])
    feed = np.gradient(pts, axis=0)
    feed[len(t) - 1], feed[len(t)] = feed[len(t) - 2], feed[len(t) + 1]
    feed /= np.linalg.norm(feed, axis=1)[:, None]
    tips, axes, lead, tilt = st.pose(uv[:, 0], uv[:, 1], feed)
    kinds = np.full(len(uv), MoveKind.FEED, np.int8)
    kinds[len(t)] = MoveKind.RAPID  # no cutting move between the passes
    path = Toolpath(uv=uv, points=pts, normals=nrm, feed=feed, kinds=kinds, axes=axes, tips=tips, lead_rad=lead, tilt_rad=tilt)
    box = np.array([[u0 - 0.03, v0 - dv / 4], [u0 + 0.03, v0 - dv / 4], [u0 + 0.03, v0 + dv / 4], [u0 - 0.03, v0 + dv / 4]])
    request = VerifyRequest(
        surface=surface, region=Region(box), cutter=st.cutter.cutter, toolpath=path, scallop=st.scallop,
        options={"spacing": 0.1, "check_holes": False}, progress=lambda *a: None,
    )
    return float(np.nanmax(NBufferVerifier().run(request).remaining))


def test_on_the_ridge_the_sweep_predicts_the_verified_cusp():
    # Crossing the ridge of Example 1 along u at its crest, the local model gives 1.52 mm each
    # side; the swept tool cuts much less on one side. Two passes in opposite senses (as a zigzag
    # or a CSFC runs them) turn their narrow sides to each other: at the facing width they leave
    # the tolerance, 15 % further apart they do not.
    st = strip(Example1(), FlatCutter(Cutter("flat", R)), 0.1, 1.0)
    u0, v0 = 0.5, 0.5
    wl, wr = swept_halfwidths(st, np.array([u0, u0]), np.array([v0, v0]), np.array([0.0, math.pi]))
    facing = min(wl[0], wr[1]) + min(wr[0], wl[1])
    local = float(st.width_uv(np.array([u0]), np.array([v0]), 1.0, 0.0)[0])
    assert facing < 0.8 * local  # the local model is far too wide here
    assert _two_tracks(st, u0, v0, facing, reverse=True) <= 0.1 * 1.03
    assert _two_tracks(st, u0, v0, 1.15 * facing, reverse=True) > 0.1
    ratio = facing_ratio(st, np.array([u0]), np.array([v0]), np.array([0.0]))
    assert float(ratio[0]) == pytest.approx(facing / local, rel=1e-9)


# ------------------------------------------------------------- the correction
def test_a_plane_needs_no_sweep():
    st = strip(Plane(), FlatCutter(Cutter("flat", R)), 0.1, 1.0, swept=True)
    correction = SweptCorrection(st)
    assert correction.screened.all() and correction.sweeps == 0
    a, b = np.array([[0.2, 0.3], [0.5, 0.5]]), np.array([[0.22, 0.3], [0.5, 0.53]])
    local = strip(Plane(), FlatCutter(Cutter("flat", R)), 0.1, 1.0)
    np.testing.assert_allclose(st.spacing_limit(a, b), local.spacing_limit(a, b), rtol=0, atol=0)


def test_the_correction_narrows_the_ridge_and_nowhere_widens():
    swept = strip(Example1(), FlatCutter(Cutter("flat", R)), 0.1, 1.0, swept=True)
    local = strip(Example1(), FlatCutter(Cutter("flat", R)), 0.1, 1.0)
    rng = np.random.default_rng(7)
    a = rng.uniform(0.05, 0.95, (400, 2))
    b = a + rng.normal(0.0, 0.02, (400, 2))
    Ts, Tl = swept.spacing_limit(a, b), local.spacing_limit(a, b)
    assert np.all(Ts <= Tl + 1e-12)
    # On the crest, pairs across u (feed along v... and along u) are narrowed.
    crest = np.array([[0.49, 0.48], [0.5, 0.5]]), np.array([[0.51, 0.52], [0.5, 0.52]])
    assert np.all(swept.spacing_limit(*crest) < 0.9 * local.spacing_limit(*crest))
    # Far from the ridge the surface is flat and nothing changes.
    far = np.array([[0.9, 0.1]]), np.array([[0.9, 0.12]])
    assert float(swept.spacing_limit(*far)[0]) == pytest.approx(float(local.spacing_limit(*far)[0]), rel=1e-6)
    summary = swept.swept_summary()
    assert summary["model"] == "swept" and summary["sweeps"] > 0
    assert 0.0 < summary["smallest_factor"] < 0.8 and 0.0 < summary["nodes_narrowed_share"] < 1.0
    assert local.swept_summary() is None
