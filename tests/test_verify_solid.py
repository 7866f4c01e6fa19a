"""Line-tool intersection of the verifier against brute-force sampling of the line."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter
from csfc_core.stages.tool_solid import ToolSolid, quadratic_interval

CUTTERS = {
    "flat": Cutter("flat", 3.0, length=12.0),
    "ball": Cutter("ball", 3.0, corner_radius=3.0, length=12.0),
    "bull": Cutter("bull", 5.0, corner_radius=1.5, length=12.0),
    "short-ball": Cutter("ball", 3.0, corner_radius=3.0, length=4.0),
}

STEP = 2e-3
S = np.arange(-25.0, 25.0 + STEP / 2, STEP)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def brute_force(tool: ToolSolid, p, n, tip, axis):
    """First and last sampled s inside the tool (inf/-inf if none)."""
    out = []
    for c in range(0, len(p), 16):  # 16 lines at a time keeps the memory small
        sl = slice(c, c + 16)
        X = p[sl, None, :] + S[None, :, None] * n[sl, None, :]
        inside = tool.contains(X, tip[sl, None, :], axis[sl, None, :])
        hit = inside.any(axis=1)
        first = np.where(hit, S[np.argmax(inside, axis=1)], np.inf)
        last = np.where(hit, S[len(S) - 1 - np.argmax(inside[:, ::-1], axis=1)], -np.inf)
        out.append((hit, first, last))
    return tuple(np.concatenate(parts) for parts in zip(*out))


vectors = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1)
offsets = st.tuples(*[st.floats(-6.0, 6.0)] * 3)


@pytest.mark.parametrize("name", sorted(CUTTERS))
@settings(max_examples=60, deadline=None)
@given(tip=offsets, axis=vectors, p=offsets, n=vectors)
def test_interval_matches_brute_force(name, tip, axis, p, n):
    tool = ToolSolid.from_cutter(CUTTERS[name])
    tip, axis, p, n = (np.array([x], float) for x in (tip, _unit(axis), p, _unit(n)))
    # A line lying in the bottom plane is inside or outside by rounding only.
    assume(abs(float((p - tip)[0] @ axis[0])) > 1e-6 or abs(float(n[0] @ axis[0])) > 1e-6)
    s_in, s_out = tool.line_interval(p, n, tip, axis)
    hit, first, last = brute_force(tool, p, n, tip, axis)
    # Slack beyond the sampling step: where a line grazes the torus the entry
    # is found to ~1e-5 mm (Newton converges linearly at a double root).
    slack = STEP + 1e-4
    if hit[0]:
        assert s_in[0] <= first[0] + 1e-9 and first[0] - s_in[0] <= slack
        assert s_out[0] >= last[0] - 1e-9 and s_out[0] - last[0] <= slack
    else:
        # A miss, or a chord shorter than the sampling step (a grazing line).
        assert not np.isfinite(s_in[0]) or s_out[0] - s_in[0] <= STEP


@pytest.mark.parametrize("name", sorted(CUTTERS))
def test_batch_of_random_lines(name):
    """Many lines at once, including lines parallel and anti-parallel to the axis."""
    rng = np.random.default_rng(7)
    m = 240
    tip = rng.normal(size=(m, 3))
    axis = _unit(rng.normal(size=(m, 3)))
    p = tip + rng.normal(size=(m, 3)) * 4.0
    n = _unit(rng.normal(size=(m, 3)))
    n[:40], n[40:60] = axis[:40], -axis[40:60]
    tool = ToolSolid.from_cutter(CUTTERS[name])
    s_in, s_out = tool.line_interval(p, n, tip, axis)
    hit, first, last = brute_force(tool, p, n, tip, axis)
    assert hit.sum() > 40
    np.testing.assert_array_less(np.abs(s_in[hit] - first[hit]), STEP + 1e-9)
    np.testing.assert_array_less(np.abs(s_out[hit] - last[hit]), STEP + 1e-9)
    grazing = np.isfinite(s_in) & ~hit
    assert np.all(s_out[grazing] - s_in[grazing] <= STEP)


def test_vertical_lines_closed_forms():
    """Upright tools on the origin, lines along the axis at radius rho."""
    rho = np.array([0.0, 1.0, 2.5, 2.999, 3.5])
    p = np.column_stack([rho, np.zeros(5), np.full(5, -5.0)])
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    tip, axis = np.zeros((5, 3)), np.tile([0.0, 0.0, 1.0], (5, 1))
    flat = ToolSolid.from_cutter(Cutter("flat", 3.0))
    s_in, s_out = flat.line_interval(p, n, tip, axis)
    np.testing.assert_allclose(s_in[:4], 5.0)
    np.testing.assert_allclose(s_out[:4], 55.0)
    assert np.isinf(s_in[4])
    ball = ToolSolid.from_cutter(Cutter("ball", 3.0, 3.0))
    s_in, _ = ball.line_interval(p, n, tip, axis)
    np.testing.assert_allclose(s_in[:4] - 5.0, 3.0 - np.sqrt(9.0 - rho[:4] ** 2), atol=1e-12)
    bull = ToolSolid.from_cutter(Cutter("bull", 3.0, 1.0))
    s_in, _ = bull.line_interval(p, n, tip, axis)
    corner = np.where(rho[:4] <= 2.0, 0.0, 1.0 - np.sqrt(np.maximum(1.0 - (rho[:4] - 2.0) ** 2, 0.0)))
    np.testing.assert_allclose(s_in[:4] - 5.0, corner, atol=1e-9)


def test_horizontal_line_through_the_shank():
    tool = ToolSolid.from_cutter(Cutter("ball", 3.0, 3.0, length=50.0))
    s_in, s_out = tool.line_interval(np.array([[-10.0, 0.0, 20.0]]), np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))
    assert (float(s_in[0]), float(s_out[0])) == pytest.approx((7.0, 13.0))


def test_quadratic_interval_edge_cases():
    A = np.array([1.0, 0.0, 0.0, 1.0, 1e-20])
    B = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    C = np.array([1.0, -1.0, 1.0, 0.0, -2.0])
    lo, hi = quadratic_interval(A, B, C)
    assert np.isinf(lo[0]) and lo[0] > 0  # empty
    assert lo[1] == -np.inf and hi[1] == np.inf  # parallel, inside
    assert lo[2] == np.inf  # parallel, outside
    assert lo[3] == 0.0 and hi[3] == 0.0  # tangent at s = 0
    assert lo[4] == -np.inf  # nearly parallel counts as parallel


@pytest.mark.parametrize(
    "cutter, field",
    [
        (Cutter("flat", -1.0), "cutter.radius"),
        (Cutter("bull", 3.0, corner_radius=4.0), "cutter.corner_radius"),
        (Cutter("ball", 3.0, 3.0, length=2.0), "cutter.length"),
    ],
)
def test_bad_cutters_are_input_errors(cutter, field):
    with pytest.raises(InputError) as err:
        ToolSolid.from_cutter(cutter)
    assert err.value.field == field


def test_kind_decides_the_corner():
    assert ToolSolid.from_cutter(Cutter("ball", 3.0)).shape == "ball"  # corner_radius left at 0
    assert ToolSolid.from_cutter(Cutter("flat", 3.0, corner_radius=1.0)).shape == "flat"
    assert ToolSolid.from_cutter(Cutter("bull", 3.0, corner_radius=1.0)).shape == "bull"
