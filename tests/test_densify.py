"""Chord densification (plugins/csfc_paths/densify.py) and its use in every strategy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _paths_surfaces import Example1, FakeStrip, Wave, request
from csfc_core.contracts.model import Grid, MoveKind
from csfc_core.contracts.registry import default_registry
from csfc_paths.densify import chord_deviation, densify_uv


def max_chord_error(surface, uv, samples=65):
    """Largest distance between each straight chord and the surface curve it replaces."""
    t = np.linspace(0.0, 1.0, samples)[1:-1]
    a, b = uv[:-1], uv[1:]
    q = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    X = surface.point(q[..., 0], q[..., 1])
    P = surface.point(uv[:, 0], uv[:, 1])
    return chord_deviation(P[:-1, None, :], P[1:, None, :], X).max()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12), st.floats(0.002, 0.5))
def test_densified_chords_stay_within_tolerance(seed, k, tol):
    rng = np.random.default_rng(seed)
    s = Wave()
    uv = rng.random((k, 2))
    out, original = densify_uv(s, uv, tol)
    assert max_chord_error(s, out) <= tol * (1 + 1e-9)
    assert np.array_equal(out[original], uv)  # input points kept, in order
    assert original[0] and original[-1]
    # Inserted points lie on the parametric segments between the input points.
    seg = np.cumsum(original) - 1
    inner = ~original
    a, b = uv[seg[inner]], uv[seg[inner] + 1]
    cross = (out[inner] - a)[:, 0] * (b - a)[:, 1] - (out[inner] - a)[:, 1] * (b - a)[:, 0]
    assert np.allclose(cross, 0.0, atol=1e-12)


def test_plane_needs_no_points():
    class Plane(Wave):
        def derivatives(self, u, v, order=2):
            d = super().derivatives(u, v, order)
            flat = lambda x: x * np.array([1.0, 1.0, 0.0])  # noqa: E731
            return type(d)(flat(d.S), flat(d.Su), flat(d.Sv), 0 * d.S, 0 * d.S, 0 * d.S)

    uv = np.random.default_rng(0).random((20, 2))
    out, original = densify_uv(Plane(), uv, 1e-6)
    assert np.array_equal(out, uv) and original.all()


def test_a_quarter_of_the_tolerance_needs_about_twice_the_points():
    s = Example1()
    uv = np.array([[0.0, 0.5], [1.0, 0.5]])  # across the ridge
    n1 = len(densify_uv(s, uv, 0.04)[0])
    n2 = len(densify_uv(s, uv, 0.01)[0])
    # Chord error ~ curvature * step^2 / 8: a quarter of the tolerance needs about twice the points.
    assert 1.4 < n2 / n1 < 2.8


@pytest.mark.parametrize("name", ["csfc", "adaptive-sfc", "zigzag", "spiral", "hilbert", "iso-scallop"])
def test_every_strategy_densifies_its_feed_moves(name):
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (21, 17))
    tol = 0.02
    strategy = default_registry().load("path", name)()
    tp = strategy.plan(request(s, g, {}, FakeStrip(s, width=6.0), chord_tolerance=tol))
    assert tp.info["densify_points_added"] > 0
    feed = np.flatnonzero(tp.kinds[1:] == MoveKind.FEED)  # segment k -> k+1 is a feed move
    pairs = np.stack([tp.uv[feed], tp.uv[feed + 1]], axis=1)
    t = np.linspace(0, 1, 33)[1:-1]
    q = pairs[:, :1, :] + t[None, :, None] * (pairs[:, 1:, :] - pairs[:, :1, :])
    X = s.point(q[..., 0], q[..., 1])
    err = chord_deviation(tp.points[feed][:, None, :], tp.points[feed + 1][:, None, :], X)
    assert err.max() <= tol * (1 + 1e-9)
