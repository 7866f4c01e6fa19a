"""Sub-poses of the continuous motion and the interpolation the verifier refines on."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.model import MoveKind
from csfc_verify.line_kernel import move_coefficients, move_products
from csfc_verify.motion import interpolate, slerp, sub_poses
from csfc_core.stages.tool_solid import _dot

CUT = {MoveKind.FEED, MoveKind.PLUNGE, MoveKind.RETRACT}


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_path(seed: int, n: int = 30):
    rng = np.random.default_rng(seed)
    tips = np.cumsum(rng.normal(size=(n, 3)) * 2.0, axis=0)
    axes = _unit(np.array([0.0, 0.0, 1.0]) + 0.4 * rng.normal(size=(n, 3)))
    kinds = rng.choice([MoveKind.FEED, MoveKind.FEED, MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.RETRACT], size=n)
    return tips, axes, kinds


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), step=st.floats(0.05, 2.0))
def test_sub_poses_are_close_and_follow_the_moves(seed, step):
    tips, axes, kinds = random_path(seed)
    lever = 6.0
    poses = sub_poses(tips, axes, kinds, CUT, step=step, lever=lever)
    np.testing.assert_allclose(np.linalg.norm(poses.axes, axis=1), 1.0)
    # Every sub-pose belongs to a selected move, and every CL end point of one is a sub-pose.
    assert set(kinds[poses.segment].tolist()) <= {int(k) for k in CUT}
    for k in np.flatnonzero(np.isin(kinds[1:], list(CUT))) + 1:
        assert np.min(np.linalg.norm(poses.tips - tips[k], axis=1)) < 1e-9
    # Joined neighbours are within one step of motion of the cutting part.
    joined = poses.connected()
    move = np.linalg.norm(np.diff(poses.tips, axis=0), axis=1)
    turn = np.arccos(np.clip(np.sum(poses.axes[1:] * poses.axes[:-1], axis=1), -1, 1))
    assert np.all((move + lever * turn)[joined] <= step * (1 + 1e-9) + 1e-12)
    # Runs break exactly where a non-cutting move intervenes.
    assert np.all(np.diff(poses.run) >= 0)
    same_segment_or_next = np.diff(poses.segment)[joined] <= 1
    assert np.all(same_segment_or_next)


def test_rapids_exclude_their_start_pose():
    tips = np.array([[0.0, 0, 0], [0.0, 0, 10], [10.0, 0, 10], [10.0, 0, 0]])
    axes = np.tile([0.0, 0, 1], (4, 1))
    kinds = np.array([MoveKind.RAPID, MoveKind.RETRACT, MoveKind.RAPID, MoveKind.PLUNGE])
    rapid = sub_poses(tips, axes, kinds, {MoveKind.RAPID}, step=1.0, lever=3.0, include_start=False)
    assert len(rapid) == 10 and np.allclose(rapid.tips[-1], [10, 0, 10]) and rapid.tips[0, 0] == 1.0
    cut = sub_poses(tips, axes, kinds, CUT, step=1.0, lever=3.0)
    assert cut.run.tolist() == [0] * 11 + [1] * 11


def test_slerp_keeps_unit_length_and_ends():
    a0 = _unit([[1.0, 0, 0], [0, 0, 1], [0.3, 0.4, 0.8]])
    a1 = _unit([[0.0, 1, 0], [0, 1e-9, 1], [-0.3, 0.1, 0.9]])
    for tau in (0.0, 0.3, 1.0):
        v = slerp(a0, a1, np.full(3, tau))
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    np.testing.assert_allclose(slerp(a0, a1, np.zeros(3)), a0, atol=1e-12)
    np.testing.assert_allclose(slerp(a0, a1, np.ones(3)), a1, atol=1e-12)
    # Equal angles for equal steps on a great circle.
    v = slerp(a0[:1].repeat(5, 0), a1[:1].repeat(5, 0), np.linspace(0, 1, 5))
    np.testing.assert_allclose(np.sum(v[1:] * v[:-1], axis=1), np.cos(np.pi / 8))


def test_move_polynomials_match_direct_products():
    """The refinement's dot products along a move equal those of the interpolated pose."""
    tips, axes, kinds = random_path(3, n=12)
    kinds[:] = MoveKind.FEED
    poses = sub_poses(tips, axes, kinds, CUT, step=5.0, lever=3.0)
    rng = np.random.default_rng(1)
    seg = rng.integers(0, len(poses) - 1, size=50)
    p = poses.tips[seg] + rng.normal(size=(50, 3))
    n = _unit(rng.normal(size=(50, 3)))
    tau = rng.uniform(0, 1, size=50)
    tip, axis = interpolate(poses, seg, tau)
    d = p - tip
    want = np.column_stack([_dot(d, axis), _dot(n, axis), _dot(d, n), _dot(d, d)])
    T, A = poses.tips, poses.axes
    got = np.array([
        move_products(move_coefficients(p[q], n[q], T[seg[q]], A[seg[q]], T[seg[q] + 1], A[seg[q] + 1]), tau[q])
        for q in range(50)
    ])
    np.testing.assert_allclose(got, want, atol=1e-10)
