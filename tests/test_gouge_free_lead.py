"""The swept strip model's lead (csfc_core/stages/gouge_free_lead.py): the leads the orientation
stage would re-tilt to, made before the grid, so that widths and poses agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _surfaces import Cylinder, Example1
from csfc_core.contracts.model import Cutter
from csfc_core.stages.gouge_free_lead import DIRECTIONS, LEAD_STEP
from csfc_core.stages.gouge_probe import POSE_SHARE, GougeProbe
from csfc_core.stages.strip import ScallopStrip
from csfc_core.stages.swept_strip import tangent_frame
from csfc_core.stages.tool_solid import ToolSolid
from csfc_cutters.flat import FlatCutter

R, H, TOL = 3.0, 0.1, 0.005
#: The depth a planned pose may reach: the share of the tolerance the orientation allows a pose.
CLEAR = POSE_SHARE * TOL


@pytest.fixture(scope="module")
def ridge():
    """Example 1 with the swept model: its field, measured once."""
    st = ScallopStrip(Example1(), FlatCutter(Cutter("flat", R)), H, lead_deg=1.0, swept=True, gouge_tolerance=TOL)
    st._ensure_lead_field()
    return st


def feeds_at(st, u, v):
    g = st.geometry(u, v)
    e_u, e_v = tangent_frame(g)
    phi = 2.0 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    return g, np.cos(phi)[:, None, None] * e_u + np.sin(phi)[:, None, None] * e_v  # (D, B, 3)


def raised_nodes(st):
    field = st._lead_field
    i, j = np.nonzero(field.raised.reshape(len(field.u), len(field.v)))
    return field.u[i], field.v[j]


def solid_depth(st, tips, axes, S, n):
    """An independent measure: surface points on a fine polar grid under each pose, raised along
    their normals into the tool solid; the deepest one that starts inside (mm)."""
    solid = ToolSolid.from_cutter(st.cutter.cutter)
    out = []
    for tip, axis, s0, n0 in zip(tips, axes, S, n):
        # The surface points straight below a dense disc about the tip (Example 1 is a graph).
        e1 = np.cross(n0, [1.0, 0.0, 0.0] if abs(n0[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n0, e1)
        rho, phi = np.meshgrid(np.linspace(0.0, 1.05 * R, 43), np.linspace(0.0, 2 * np.pi, 145), indexing="ij")
        X = tip + (rho * np.cos(phi))[..., None] * e1 + (rho * np.sin(phi))[..., None] * e2
        # Example 1 is a graph over (x, y): its (u, v) are (x + 50, y + 50) / 100.
        U, V = (X[..., 0] + 50.0) / 100.0, (X[..., 1] + 50.0) / 100.0
        P, N = st.surface.point(U, V), st.surface.normal(U, V)
        s_in, s_out = solid.line_interval(P, N, tip, axis)
        out.append(float(np.max(np.where(s_out >= s_in, -s_in, -np.inf))))
    return np.array(out)


def test_the_local_lead_gouges_where_the_field_raises_it(ridge):
    u, v = raised_nodes(ridge)
    assert len(u) > 20  # the flanks of the ridge
    probe = GougeProbe(ridge.surface, ridge.cutter.cutter)
    g, feeds = feeds_at(ridge, u, v)
    local = ridge.local_lead(g, for_strip=False)
    worst = np.zeros(len(u))
    for f in feeds:
        tips, axes = ridge.cutter.tool_pose(g.d.S, g.n, f, local, np.zeros(len(u)))
        worst = np.maximum(worst, probe.depth(tips, axes))
    # Every raise is needed: at the local rule's lead the heel is in the surface in some feed.
    assert np.all(worst > CLEAR)
    assert np.median(worst) > 10 * TOL


def test_poses_at_the_planned_lead_clear_the_surface_at_the_nodes(ridge):
    u, v = raised_nodes(ridge)
    probe = GougeProbe(ridge.surface, ridge.cutter.cutter)
    g, feeds = feeds_at(ridge, u, v)
    for f in feeds:
        lead, tilt = ridge.orientation(u, v, f)
        local = ridge.local_lead(g, for_strip=False)
        assert np.all(lead >= local - 1e-12)
        tips, axes = ridge.cutter.tool_pose(g.d.S, g.n, f, lead, tilt)
        assert probe.depth(tips, axes).max() <= CLEAR + 1e-9


def test_the_measured_lead_is_the_least_that_clears(ridge):
    field = ridge._lead_field
    probe = GougeProbe(ridge.surface, ridge.cutter.cutter)
    U, V = np.meshgrid(field.u, field.v, indexing="ij")
    g = ridge.geometry(U.ravel(), V.ravel())
    local = np.nan_to_num(ridge.local_lead(g, for_strip=False))
    e_u, e_v = tangent_frame(g)
    measured = field.measured.reshape(-1, DIRECTIONS)
    checked = 0
    for b in range(DIRECTIONS):
        rows = np.flatnonzero(measured[:, b] > local + 1e-9)
        phi = 2.0 * np.pi * b / DIRECTIONS
        f = np.cos(phi) * e_u[rows] + np.sin(phi) * e_v[rows]
        for lead, clear in ((measured[rows, b], True), (measured[rows, b] - LEAD_STEP, False)):
            tips, axes = ridge.cutter.tool_pose(g.d.S[rows], g.n[rows], f, lead, np.zeros(len(rows)))
            depth = probe.depth(tips, axes)
            assert np.all(depth <= CLEAR) if clear else np.all(depth > CLEAR)
        checked += len(rows)
    assert checked > 50


def test_an_independent_measure_finds_the_planned_poses_clear(ridge):
    u, v = raised_nodes(ridge)
    pick = np.linspace(0, len(u) - 1, 12).astype(int)
    u, v = u[pick], v[pick]
    g, feeds = feeds_at(ridge, u, v)
    worst_local, worst_planned = 0.0, 0.0
    for f in feeds:
        lead, tilt = ridge.orientation(u, v, f)
        tips, axes = ridge.cutter.tool_pose(g.d.S, g.n, f, lead, tilt)
        worst_planned = max(worst_planned, solid_depth(ridge, tips, axes, g.d.S, g.n).max())
        local = ridge.local_lead(g, for_strip=False)
        tips, axes = ridge.cutter.tool_pose(g.d.S, g.n, f, local, tilt)
        worst_local = max(worst_local, solid_depth(ridge, tips, axes, g.d.S, g.n).max())
    assert worst_local > 0.1  # tenths of a millimetre of heel in the surface
    assert worst_planned <= TOL


def test_a_width_for_the_grid_is_the_same_either_way_and_narrowed_by_the_raised_lead(ridge):
    u, v = raised_nodes(ridge)
    g, feeds = feeds_at(ridge, u, v)
    ratios = []
    for f in feeds:
        w = ridge.width(u, v, f)
        np.testing.assert_allclose(w, ridge.width(u, v, -f), rtol=1e-12)  # tracks may run either way
        wl, wr = ridge._halfwidths_from(g, f, ridge.local_lead(g))
        lead, _ = ridge.orientation(u, v, f)
        lead_back, _ = ridge.orientation(u, v, -f)
        wl_p, wr_p = ridge._halfwidths_from(g, f, np.maximum(lead, lead_back))
        np.testing.assert_allclose(w, wl_p + wr_p, rtol=1e-12)  # the larger of the two senses' leads
        ratios.append(w / (wl + wr))
    assert np.median(np.concatenate(ratios)) < 0.95


def test_a_quadric_keeps_the_local_rule():
    # A concave cylinder is its own osculating quadric: the local lead asin(r k) is exact there.
    st = ScallopStrip(Cylinder(R=20.0), FlatCutter(Cutter("flat", R)), H, lead_deg=1.0, swept=True)
    st._ensure_lead_field()
    assert st._lead_field.summary()["nodes_raised"] == 0
    u, v = np.array([50.0]), np.array([0.2])
    lead, _ = st.orientation(u, v, np.array([[1.0, 0.0, 0.0]]))
    assert float(lead[0]) == pytest.approx(max(math.radians(1.0), math.asin(R / 20.0)), abs=1e-9)


def test_the_local_model_has_no_field():
    st = ScallopStrip(Example1(), FlatCutter(Cutter("flat", R)), H, lead_deg=1.0, swept=False)
    u, v = np.array([0.3]), np.array([0.6])
    st.orientation(u, v, np.array([[1.0, 0.0, 0.0]]))
    assert st._lead_field is None
