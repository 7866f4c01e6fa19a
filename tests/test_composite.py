"""Composite surfaces: structured patch grids merged exactly into one B-spline surface."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext
from csfc_core.contracts.job import load_job_text
from csfc_core.drivers.steps import build_region, build_surface
from csfc_core.contracts.registry import default_registry
from csfc_surfaces.bspline import BSplineSurface
from csfc_surfaces.composite import CompositeSurfaceLoader, merge_patches


def split_surface(seed: int, rational: bool) -> tuple[BSplineSurface, list[dict]]:
    """A bicubic surface with C0 knots (multiplicity 3) at u = 0.5 and v = 1, and its 2 x 2 patches."""
    rng = np.random.default_rng(seed)
    tu = np.r_[[0.0] * 4, [0.5] * 3, [1.0] * 4]
    tv = np.r_[[0.0] * 4, [1.0] * 3, [2.0] * 4]
    P = rng.normal(scale=10, size=(7, 7, 3))
    W = rng.uniform(0.5, 2.0, (7, 7)) if rational else None
    whole = BSplineSurface([3, 3], tu, tv, P, W)
    patches = []
    for rows_v, knots_v in ((slice(0, 4), [0.0] * 4 + [1.0] * 4), (slice(3, 7), [1.0] * 4 + [2.0] * 4)):
        for rows_u, knots_u in ((slice(0, 4), [0.0] * 4 + [0.5] * 4), (slice(3, 7), [0.5] * 4 + [1.0] * 4)):
            patch = {"degree": [3, 3], "knots_u": knots_u, "knots_v": knots_v,
                     "control_points": P[rows_u, rows_v].tolist()}
            if rational:
                patch["weights"] = W[rows_u, rows_v].tolist()
            patches.append(patch)
    return whole, patches


@pytest.mark.parametrize("rational", [False, True])
def test_patches_of_a_split_surface_merge_back_into_it(rational):
    whole, patches = split_surface(4, rational)
    merged = merge_patches(patches, (2, 2))
    np.testing.assert_array_equal(merged.knots[0], whole.knots[0])
    np.testing.assert_array_equal(merged.knots[1], whole.knots[1])
    np.testing.assert_allclose(merged.control_points, whole.control_points, rtol=0, atol=1e-14)
    u, v = np.random.default_rng(0).uniform(0, 1, (2, 200))
    a, b = merged.derivatives(u, 2 * v), whole.derivatives(u, 2 * v)
    for x, y in zip((a.S, a.Su, a.Sv, a.Suu, a.Suv, a.Svv), (b.S, b.Su, b.Sv, b.Suu, b.Suv, b.Svv)):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-10)
    assert merged.composite_info["u_breaks"] == [0.5] and merged.composite_info["v_breaks"] == [1.0]


def bicubic_patch(rng, u_range, v_range, P=None, W=None) -> dict:
    P = rng.normal(scale=5, size=(4, 5, 3)) if P is None else P
    patch = {"degree": [3, 2], "knots_u": [u_range[0]] * 4 + [u_range[1]] * 4,
             "knots_v": [v_range[0]] * 3 + list(np.interp([1 / 3, 2 / 3], [0, 1], v_range)) + [v_range[1]] * 3,
             "control_points": P.tolist()}
    if W is not None:
        patch["weights"] = W.tolist()
    return patch


def patch_row(seed: int):
    """Three independent NURBS patches with their own parameter ranges, sharing edges."""
    rng = np.random.default_rng(seed)
    nets = []
    for k, u_range in enumerate(((0.0, 1.0), (3.0, 5.0), (-1.0, -0.5))):
        P, W = rng.normal(scale=5, size=(4, 5, 3)), rng.uniform(0.5, 2.0, (4, 5))
        P[:, :, 0] += 10 * k
        if nets:  # share the edge with the previous patch; weights only proportional
            P[0] = nets[-1]["P"][-1]
            W[0] = 3.0 * nets[-1]["W"][-1]
        nets.append({"P": P, "W": W, "u": u_range})
    patches = [bicubic_patch(rng, n["u"], (2.0, 4.0), n["P"], n["W"]) for n in nets]
    return patches


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6), s=st.floats(0.0, 1.0), t=st.floats(0.0, 1.0))
def test_global_parameter_evaluates_patch_by_patch(seed, s, t):
    patches = patch_row(seed)
    merged = merge_patches(patches, (3, 1))
    assert merged.domain == ((0.0, 3.5), (0.0, 2.0))
    start = 0.0
    for patch in patches:
        single = BSplineSurface(**patch)
        (a0, a1), (b0, b1) = single.domain
        u, v = a0 + s * (a1 - a0), b0 + t * (b1 - b0)
        g, d = merged.derivatives(start + (u - a0), v - b0), single.derivatives(u, v)
        for x, y in zip((g.S, g.Su, g.Sv, g.Suu, g.Suv, g.Svv), (d.S, d.Su, d.Sv, d.Suu, d.Suv, d.Svv)):
            scale = 1.0 + np.abs(y).max()
            if s > 1.0 - 1e-12 and x is not g.S:
                continue  # at (a rounding error from) the join the merged spline takes the next patch's derivatives
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * scale)
        start += a1 - a0


def test_a_c1_join_has_no_crease_and_equal_derivatives():
    rng = np.random.default_rng(2)
    left = rng.normal(scale=5, size=(4, 5, 3))
    right = rng.normal(scale=5, size=(4, 5, 3))
    right[0] = left[-1]
    right[1] = 2 * left[-1] - left[-2]  # collinear, equal spacing, equal parameter lengths: C1
    patches = [bicubic_patch(rng, (0, 1), (0, 1), left), bicubic_patch(rng, (0, 1), (0, 1), right)]
    merged = merge_patches(patches, (2, 1))
    assert merged.composite_info["max_crease_deg"] < 1e-6
    v = np.linspace(0, 1, 11)
    from_left = BSplineSurface(**patches[0]).derivatives(1.0, v)
    at_join = merged.derivatives(1.0, v)  # right-hand derivatives of the merged spline
    np.testing.assert_allclose(at_join.Su, from_left.Su, atol=1e-10)
    np.testing.assert_allclose(at_join.S, from_left.S, atol=1e-12)
    kinked = [patches[0], bicubic_patch(rng, (0, 1), (0, 1), np.concatenate([right[:1], right[1:] + [0, 0, 3]]))]
    assert merge_patches(kinked, (2, 1)).composite_info["max_crease_deg"] > 1.0


# ------------------------------------------------------------------ loader
def load(options, base_dir):
    return CompositeSurfaceLoader().load(options, LoadContext(source="job.toml", base_dir=base_dir))


def test_job_with_patches_inline_and_in_files(tmp_path):
    patches = patch_row(3)
    (tmp_path / "middle.json").write_text(json.dumps(patches[1]))
    lines = ['[surface]', 'kind = "composite"', 'layout = [3, 1]']
    for k, patch in enumerate(patches):
        lines.append("[[surface.patches]]")
        lines += ['file = "middle.json"'] if k == 1 else [f"{key} = {json.dumps(val)}" for key, val in patch.items()]
    text = "\n".join(lines) + textwrap.dedent("""
        [cutter]
        kind = "ball"
        radius = 3.0
        [tolerance]
        scallop = 0.05
        """)
    registry = default_registry()
    job = load_job_text(text, source="job.toml", base_dir=tmp_path, registry=registry)
    surface = build_surface(job, registry)
    assert surface.domain == ((0.0, 3.5), (0.0, 2.0))
    assert build_region(job, surface).area == pytest.approx(7.0)
    np.testing.assert_allclose(surface.point(1.0, 0.5), BSplineSurface(**patches[1]).point(3.0, 2.5), atol=1e-12)


def test_bad_composites_name_the_patch(tmp_path):
    rng = np.random.default_rng(5)
    a = bicubic_patch(rng, (0, 1), (0, 1))
    b = bicubic_patch(rng, (0, 1), (0, 1))
    b["control_points"][0] = a["control_points"][-1]
    gap = json.loads(json.dumps(b))
    gap["control_points"][0][2][1] += 0.01
    other_knots = dict(b, knots_v=[0, 0, 0, 0.3, 0.6, 1, 1, 1])
    other_degree = dict(b, degree=[2, 2], knots_u=[0, 0, 0, 0.5, 1, 1, 1])
    unclamped = dict(b, knots_u=[-1, -0.5, 0, 0.5, 1, 1.5, 2, 2.5])
    weighted = dict(b, weights=np.where(np.arange(5) == 2, 2.0, 1.0)[None].repeat(4, 0).tolist())
    cases = [
        ({"patches": [a, gap]}, "surface.patches[1].control_points: its first u edge is 0.01 mm away from the last "
         "u edge of surface.patches[0] (gap_tolerance = 1e-06 mm): the patches must share that edge"),
        ({"patches": [a, other_knots]}, "surface.patches[1].knots_v: must equal the v knots of surface.patches[0] "
         "(up to a shift): patches that meet along u share their v knots; insert knots in the CAD system to make "
         "them match"),
        ({"patches": [a, other_degree]}, "surface.patches[1].degree: is [2, 2], surface.patches[0] has [3, 2]: all "
         "patches need the same degrees"),
        ({"patches": [a, unclamped]}, "surface.patches[1].knots_u: must be clamped (first and last knot repeated "
         "degree + 1 = 4 times) for the patch to join its neighbours"),
        ({"patches": [a, weighted]}, "surface.patches[1].weights: the weights of the edge shared with "
         "surface.patches[0] are not proportional to its: the patches do not meet along the same curve"),
        ({"patches": [a, b], "layout": [2, 2]}, "surface.layout: layout = [2, 2] needs 4 patches, got 2"),
        ({"patches": [a, dict(b, knots_u=[0, 0, 1, 1])]}, "surface.patches[1].knots_u: must have n_u + degree + 1 = "
         "4 + 3 + 1 = 8 knots (4 control points, degree 3), got 4"),
        ({"patches": [a, {"file": "none.json"}]}, "surface.patches[1].file: file not found: none.json"),
        ({"patches": [a, dict(b, colour=1)]}, "surface.patches[1].colour: unknown key"),
        ({"patches": [a, b], "max_crease": 0.5},
         "surface.patches: the patches meet at a crease of {crease} deg, more than max_crease = 0.5 deg"),
    ]
    crease = merge_patches([a, b], (2, 1)).composite_info["max_crease_deg"]
    assert crease > 0.5
    for options, message in cases:
        with pytest.raises(InputError) as err:
            load(options, tmp_path)
        assert str(err.value) == "job.toml: " + message.format(crease=f"{crease:.3g}")
    assert load({"patches": [a, b], "flip_normal": True}, tmp_path).composite_info["patches"] == 2
