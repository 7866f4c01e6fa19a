"""The verifier's compiled kernels against their numpy references.

``csfc_verify.line_kernel`` computes each line-tool interval as ``ToolSolid.interval`` does
(NaN and infinities included), and ``csfc_verify.pair_search`` finds exactly the pairs that the
rule of ``PoseIndex`` defines, checked here by brute force over every (sample, pose, level).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.model import Cutter
from csfc_core.stages.tool_solid import ToolSolid
from csfc_verify import pair_search
from csfc_verify.line_kernel import SHAPES, interval
from csfc_verify.pair_search import AxisGrid

SOLIDS = {
    "flat": ToolSolid(3.0, 0.0, 50.0),
    "ball": ToolSolid(3.0, 3.0, 50.0),
    "short ball": ToolSolid(3.0, 3.0, 4.0),  # the sphere is cut by the top of the solid
    "bull": ToolSolid(5.0, 1.0, 30.0),
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _lines(rng: np.random.Generator, n: int, solid: ToolSolid) -> tuple[np.ndarray, ...]:
    """Dot products of random lines near a tool at the origin, axis +z, with the degenerate ones
    mixed in: lines along the axis, lines square to it, lines through the tip."""
    p = rng.uniform(-1.5, 1.5, size=(n, 3)) * [solid.radius, solid.radius, solid.radius + 1.0]
    d = _unit(rng.normal(size=(n, 3)))
    d[: n // 8] = [0.0, 0.0, 1.0]  # parallel to the axis
    d[n // 8 : n // 4, 2] = 0.0  # square to it
    d[n // 8 : n // 4] = _unit(d[n // 8 : n // 4])
    p[n // 4 : n // 4 + 4] = 0.0  # through the tip
    a = np.array([0.0, 0.0, 1.0])
    return p @ a, d @ a, np.einsum("ij,ij->i", p, d), np.einsum("ij,ij->i", p, p)


def _same(got: np.ndarray, want: np.ndarray) -> None:
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_array_equal(np.sign(got[~finite & ~np.isnan(want)]), np.sign(want[~finite & ~np.isnan(want)]))
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SOLIDS))
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_line_interval_is_the_tool_solids(name, seed):
    solid = SOLIDS[name]
    z0, za, dn, dd = _lines(np.random.default_rng(seed), 256, solid)
    want_in, want_out = solid.interval(z0, za, dn, dd)
    shape = SHAPES[solid.shape]
    got = np.array([interval(shape, solid.radius, solid.corner_radius, solid.length, *x) for x in zip(z0, za, dn, dd)])
    _same(got[:, 0], want_in)
    _same(got[:, 1], want_out)
    assert np.isfinite(want_in).sum() > 32  # the lines do meet the tool


def _brute_force_pairs(P, tips, axes, delta, levels, reach, lateral):
    """Every (sample, pose) whose own level's axis point is within reach and whose distance from
    the axis is within ``lateral``, by the definition."""
    d = P[:, None, :] - tips[None, :, :]
    z0 = np.einsum("ikc,kc->ik", d, axes)
    dd = np.einsum("ikc,ikc->ik", d, d)
    own = np.clip(np.floor(z0 / delta + 0.5), 0, levels - 1)
    point = tips[None, :, :] + (own * delta)[..., None] * axes[None, :, :]
    near = np.sum((P[:, None, :] - point) ** 2, axis=-1) <= reach * reach
    keep = near & (dd - z0 * z0 <= lateral * lateral)
    return {(int(i), int(k)) for i, k in zip(*np.nonzero(keep))}


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), levels=st.integers(1, 5), coarse=st.booleans())
def test_pairs_are_those_of_the_rule(seed, levels, coarse):
    rng = np.random.default_rng(seed)
    tips = rng.uniform(-10, 10, size=(60, 3)) * [1, 1, 0.3]
    axes = _unit(rng.normal(size=(60, 3)) * [0.4, 0.4, 1] + [0, 0, 1.5])
    P = rng.uniform(-12, 12, size=(300, 3)) * [1, 1, 0.4]
    N = _unit(rng.normal(size=(300, 3)))
    lateral, delta = 3.5, 3.5
    reach = float(np.hypot(lateral, delta / 2))
    saved = pair_search.MAX_CELLS
    pair_search.MAX_CELLS = 50 if coarse else saved  # coarse: cells larger than the default
    try:
        grid = AxisGrid(tips, axes, delta=delta, levels=levels, reach=reach)
    finally:
        pair_search.MAX_CELLS = saved
    fine = reach / pair_search.CELLS_PER_REACH
    assert grid.cell > fine if coarse else (grid.cell == fine and grid.within == pair_search.CELLS_PER_REACH)
    i, k, z0, za, dn, dd = grid.pairs(P, N, lateral=lateral)
    assert {(int(a), int(b)) for a, b in zip(i, k)} == _brute_force_pairs(P, tips, axes, delta, levels, reach, lateral)
    # sorted by sample, then pose, each pair once
    order = i * len(tips) + k
    assert np.all(np.diff(order) > 0)
    d = P[i] - tips[k]
    np.testing.assert_allclose(z0, np.einsum("ij,ij->i", d, axes[k]), atol=1e-12)
    np.testing.assert_allclose(za, np.einsum("ij,ij->i", N[i], axes[k]), atol=1e-12)
    np.testing.assert_allclose(dn, np.einsum("ij,ij->i", d, N[i]), atol=1e-12)
    np.testing.assert_allclose(dd, np.einsum("ij,ij->i", d, d), atol=1e-12)


def test_no_samples_or_no_poses_give_no_pairs():
    grid = AxisGrid(np.zeros((1, 3)), np.array([[0.0, 0, 1]]), delta=3.0, levels=2, reach=3.4)
    assert all(len(x) == 0 for x in grid.pairs(np.empty((0, 3)), np.empty((0, 3)), lateral=3.0))
    empty = AxisGrid(np.empty((0, 3)), np.empty((0, 3)), delta=3.0, levels=2, reach=3.4)
    assert all(len(x) == 0 for x in empty.pairs(np.zeros((2, 3)), np.ones((2, 3)), lateral=3.0))
    far = grid.pairs(np.array([[100.0, 0, 0]]), np.array([[0.0, 0, 1]]), lateral=3.0)
    assert len(far[0]) == 0


def test_a_stray_coverage_module_does_not_break_the_kernels(tmp_path):
    """A ``coverage.py`` beside a script (as ``benchmarks/coverage.py`` is) hides the coverage
    package, and numba, which extends coverage when it can import it, failed on import."""
    (tmp_path / "coverage.py").write_text("STRAY = True\n")
    script = tmp_path / "run.py"
    script.write_text(
        "import numpy as np\n"
        "from csfc_verify.pair_search import AxisGrid\n"
        "g = AxisGrid(np.zeros((1, 3)), np.array([[0.0, 0, 1]]), delta=3.0, levels=2, reach=3.4)\n"
        "print(len(g.pairs(np.array([[1.0, 0, 0]]), np.array([[0.0, 0, 1]]), lateral=3.0)[0]))\n"
        "import coverage\n"
        "print(coverage.STRAY)\n"  # the script's own module is left in place
    )
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(root / p) for p in (".", "plugins", "postprocessors")))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "True"]
