"""The compiled lattice lookup gives what the plain numpy interpolation gave, to the last bit.

The reference below is the numpy code the swept strip and the gouge-free lead used before the
lookup was compiled; the strip widths the grid adapts to must not move when it is swapped out.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.stages.lattice_lookup import interpolate


def reference(table, u_nodes, v_nodes, period, u, v, theta, fill):
    nu, nv, nd = table.shape
    i = np.clip(np.searchsorted(u_nodes, u, side="right") - 1, 0, nu - 2)
    j = np.clip(np.searchsorted(v_nodes, v, side="right") - 1, 0, nv - 2)
    with np.errstate(invalid="ignore"):
        x = np.mod(theta, period) / (period / nd)
        b0 = np.where(np.isfinite(x), np.floor(x), 0).astype(int) % nd
    b1 = (b0 + 1) % nd
    wb = x - np.floor(x)
    wu = np.clip((u - u_nodes[i]) / (u_nodes[i + 1] - u_nodes[i]), 0.0, 1.0)
    wv = np.clip((v - v_nodes[j]) / (v_nodes[j + 1] - v_nodes[j]), 0.0, 1.0)
    out = np.zeros(u.shape)
    with np.errstate(invalid="ignore"):
        for di, fu in ((0, 1.0 - wu), (1, wu)):
            for dj, fv in ((0, 1.0 - wv), (1, wv)):
                out += fu * fv * ((1.0 - wb) * table[i + di, j + dj, b0] + wb * table[i + di, j + dj, b1])
    return np.where(np.isfinite(out), out, fill)


def lattice(draw_shape, seed):
    rng = np.random.default_rng(seed)
    nu, nv, nd = draw_shape
    u_nodes = np.sort(rng.uniform(-2.0, 3.0, nu)) + np.arange(nu) * 1e-3  # strictly increasing
    v_nodes = np.linspace(0.5, 4.0, nv)
    return rng.uniform(-1.0, 2.0, (nu, nv, nd)), u_nodes, v_nodes, rng


@settings(max_examples=60, deadline=None)
@given(shape=st.tuples(st.integers(2, 7), st.integers(2, 7), st.integers(1, 13)),
       period=st.sampled_from([np.pi, 2.0 * np.pi]), seed=st.integers(0, 2**32 - 1))
def test_the_same_values_as_numpy_in_and_off_the_lattice(shape, period, seed):
    table, u_nodes, v_nodes, rng = lattice(shape, seed)
    n = 200
    u = rng.uniform(u_nodes[0] - 1.0, u_nodes[-1] + 1.0, n)   # some off the lattice: clamped
    v = rng.uniform(v_nodes[0] - 1.0, v_nodes[-1] + 1.0, n)
    theta = rng.uniform(-20.0, 20.0, n)
    u[:5] = u_nodes[rng.integers(0, len(u_nodes), 5)]           # exactly on nodes
    theta[5:10] = period * np.arange(-2, 3)                     # exactly on the wrap
    got = interpolate(table, u_nodes, v_nodes, period, u, v, theta, 7.0)
    np.testing.assert_array_equal(got, reference(table, u_nodes, v_nodes, period, u, v, theta, 7.0))


@pytest.mark.parametrize("bad", ["u", "v", "theta", "table"])
def test_fill_where_a_value_is_not_finite(bad):
    table, u_nodes, v_nodes, _ = lattice((3, 4, 6), 1)
    u, v, theta = np.full(3, 0.7), np.full(3, 1.2), np.full(3, 0.3)
    if bad == "table":
        table[...] = np.nan
    else:
        {"u": u, "v": v, "theta": theta}[bad][1] = np.nan
    got = interpolate(table, u_nodes, v_nodes, np.pi, u, v, theta, -5.0)
    want = reference(table, u_nodes, v_nodes, np.pi, u, v, theta, -5.0)
    np.testing.assert_array_equal(got, want)
    assert got[1] == -5.0


def test_broadcasts_like_numpy_and_keeps_no_state():
    table, u_nodes, v_nodes, _ = lattice((4, 4, 8), 2)
    theta = np.linspace(0.0, 6.0, 9)
    got = interpolate(table, u_nodes, v_nodes, 2.0 * np.pi, np.array([1.0]), np.array([2.0]), theta, 0.0)
    assert got.shape == (9,)
    one_by_one = [interpolate(table, u_nodes, v_nodes, 2.0 * np.pi, [1.0], [2.0], [t], 0.0)[0] for t in theta]
    np.testing.assert_array_equal(got, one_by_one)
