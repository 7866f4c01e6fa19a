"""The discrete harmonic functional (Eq. 1 on corner triangles) and its minimisers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_grids.boundary import coons, is_valid, split_loop, winslow_smooth
from csfc_grids.functional import GridFunctional, Metric, corner_jacobians
from csfc_grids.minimise import Layout, Problem, minimise, minimise_nested
from csfc_core.contracts.model import Grid


def perturbed_grid(shape=(6, 5), noise=0.02, seed=0):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, shape[0]), np.linspace(0, 1.3, shape[1]), indexing="ij")
    return np.stack([x, y], -1) + rng.normal(0, noise, shape + (2,))


def numeric_gradient(f, P, eps=1e-6):
    g = np.zeros_like(P)
    for idx in np.ndindex(P.shape):
        plus, minus = P.copy(), P.copy()
        plus[idx] += eps
        minus[idx] -= eps
        g[idx] = (f(plus) - f(minus)) / (2 * eps)
    return g


def random_metric(shape, seed=1):
    rng = np.random.default_rng(seed)
    return Metric.from_control(rng.uniform(0, 2, shape), rng.uniform(0, 2, shape))


@pytest.mark.parametrize("with_metric", [False, True])
@pytest.mark.parametrize("with_volume", [False, True])
def test_gradient_matches_finite_differences(with_metric, with_volume):
    P = perturbed_grid()
    shape = P.shape[:2]
    w = np.random.default_rng(2).uniform(0.5, 2.0, shape) if with_volume else None
    F = GridFunctional(shape, random_metric(shape) if with_metric else None, volume_weight=w, volume_scale=0.7, reference_area=0.05)
    value, grad = F.value_and_gradient(P)
    assert value == pytest.approx(F.value(P), rel=1e-14)
    numeric = numeric_gradient(F.value, P)
    assert np.abs(numeric - grad).max() <= 1e-6 * np.abs(grad).max()


def test_node_hessians_match_finite_differences_of_the_gradient():
    P = perturbed_grid((5, 4))
    F = GridFunctional(P.shape[:2], random_metric(P.shape[:2]))
    H = F.node_hessians(P)
    eps = 1e-6
    for i, j in np.ndindex(P.shape[:2]):
        for d in range(2):
            plus, minus = P.copy(), P.copy()
            plus[i, j, d] += eps
            minus[i, j, d] -= eps
            column = (F.value_and_gradient(plus)[1][i, j] - F.value_and_gradient(minus)[1][i, j]) / (2 * eps)
            assert np.allclose(column, H[i, j, :, d], rtol=1e-6, atol=1e-6 * np.abs(H).max())
    # Quadratic over linear: every block is positive definite on a convex grid.
    assert np.all(np.linalg.eigvalsh(H) > 0)


def test_zero_control_is_exactly_the_winslow_functional():
    P = perturbed_grid((7, 6), noise=0.03, seed=5)
    zero = np.zeros(P.shape[:2])
    harmonic = GridFunctional(P.shape[:2], Metric.from_control(zero, zero))
    winslow = GridFunctional.winslow(P.shape[:2])
    assert harmonic.value(P) == winslow.value(P)
    assert np.array_equal(harmonic.value_and_gradient(P)[1], winslow.value_and_gradient(P)[1])
    # Winslow in closed form: sum over cells of 1/4 sum_k (|a_k|^2 + |b_k|^2) / (a_k x b_k).
    X, Y = P[1:, :] - P[:-1, :], P[:, 1:] - P[:, :-1]
    total = 0.0
    for a, b in ((X[:, :-1], Y[:-1, :]), (X[:, :-1], Y[1:, :]), (X[:, 1:], Y[1:, :]), (X[:, 1:], Y[:-1, :])):
        total += 0.25 * ((a**2).sum(-1) + (b**2).sum(-1)) / (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])
    assert winslow.value(P) == pytest.approx(total.sum(), rel=1e-13)


def test_rectangular_cells_closed_form():
    # Cells a x b: every corner term is (a^2 + b^2) / (a b).
    a, b = 2.0, 0.5
    grid = Grid.uniform((0, 4 * a), (0, 3 * b), (5, 4))
    P = grid.nodes()
    assert GridFunctional.winslow((5, 4)).value(P) == pytest.approx(12 * (a * a + b * b) / (a * b))


def test_graph_metric_of_a_linear_function_gives_the_surface_energy():
    # f = c u: G = I + (c, 0)(c, 0)^T; a unit square cell has energy ((1 + c^2) + 1) / sqrt(1 + c^2).
    c = 1.7
    P = Grid.uniform((0, 1), (0, 1), (2, 2)).nodes()
    F = GridFunctional((2, 2), Metric.from_control(np.full((2, 2), c), np.zeros((2, 2))))
    assert F.value(P) == pytest.approx((2 + c * c) / np.sqrt(1 + c * c))


def test_cross_term_is_the_corrected_one():
    # p = (1, 1): G = [[2, 1], [1, 2]]; the cross term 2 f_u f_v (u_xi v_xi + u_eta v_eta)
    # is what a^T G a + b^T G b gives; the printed (u_xi v_eta + u_eta v_xi) would not.
    P = np.array([[[0.0, 0.0], [0.3, 1.0]], [[1.0, 0.2], [1.2, 1.1]]])
    one = np.ones((2, 2))
    F = GridFunctional((2, 2), Metric.from_control(one, one))
    X, Y = P[1:, :] - P[:-1, :], P[:, 1:] - P[:, :-1]
    total = 0.0
    for a, b in ((X[0, 0], Y[0, 0]), (X[0, 0], Y[1, 0]), (X[0, 1], Y[1, 0]), (X[0, 1], Y[0, 0])):
        u_xi, v_xi, u_eta, v_eta = a[0], a[1], b[0], b[1]
        num = (u_xi**2 + u_eta**2) * 2 + (v_xi**2 + v_eta**2) * 2 + 2 * (u_xi * v_xi + u_eta * v_eta)
        total += 0.25 * num / ((u_xi * v_eta - u_eta * v_xi) * np.sqrt(3.0))
    assert F.value(P) == pytest.approx(total, rel=1e-13)
    no_cross = GridFunctional((2, 2), Metric.from_control(one, one, cross_term=False))
    assert no_cross.value(P) != pytest.approx(total)


def test_infinite_barrier_on_folded_cells():
    P = Grid.uniform((0, 1), (0, 1), (3, 3)).nodes()
    P[1, 1] = [1.2, 0.5]  # the centre node leaves through the right side: cells fold
    F = GridFunctional.winslow((3, 3))
    assert F.value(P) == np.inf
    assert F.value_and_gradient(P) == (np.inf, None)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.05, 20.0), st.integers(0, 10_000))
def test_conformal_invariance(c, seed):
    # G -> c G leaves the functional unchanged (docs/algorithms.md#conformal-invariance).
    P = perturbed_grid((5, 5), seed=seed)
    m = random_metric((5, 5), seed=seed)
    scaled = Metric(c * m.g11, c * m.g12, c * m.g22)
    a = GridFunctional((5, 5), m).value(P)
    assert GridFunctional((5, 5), scaled).value(P) == pytest.approx(a, rel=1e-12)


# ------------------------------------------------------------- minimisers
def square_problem(n=17, amplitude=3.0):
    sides = split_loop(np.array([[0, 0], [100, 0], [100, 100], [0, 100.0]]))
    P, _ = coons(sides, (n, n))
    t = 2 * P[..., 0] / 100 - 0.5 - P[..., 1] / 100
    band = amplitude * np.exp(-40 * t * t)
    return sides, P, Metric.from_control(band, 0.5 * band)


def test_uniform_grid_is_the_winslow_minimum_of_a_square():
    sides, P, _ = square_problem(9)
    F = GridFunctional.winslow((9, 9))
    result = minimise(F, Layout((9, 9), sides), P)
    assert np.allclose(result.P, P, atol=1e-9)


@pytest.mark.parametrize("method", ["lbfgs", "lbfgs-b", "newton"])
def test_methods_reach_the_same_minimum(method):
    sides, P, metric = square_problem(9)
    F = GridFunctional((9, 9), metric)
    reference = minimise(F, Layout((9, 9), sides), P, method="lbfgs", max_iter=3000, ftol=1e-13, gtol=1e-12)
    result = minimise(F, Layout((9, 9), sides), P, method=method, max_iter=3000, ftol=1e-12, gtol=1e-11)
    assert result.value < result.initial_value
    assert result.value == pytest.approx(reference.value, rel=1e-7)
    assert np.abs(result.P - reference.P).max() < 1e-2  # mm, cells are 12.5 mm


def test_sliding_boundary_nodes_stay_on_their_sides_and_corners_stay_fixed():
    loop = np.array([[0, 0], [100, 10], [90, 90], [40, 110], [-10, 80.0]])
    sides = split_loop(loop)
    P, _ = coons(sides, (9, 8))
    _, _, metric = square_problem(9)
    F = GridFunctional((9, 8), Metric.from_control(np.linspace(0, 2, 72).reshape(9, 8), np.zeros((9, 8))))
    layout = Layout((9, 8), sides)
    result = minimise(F, layout, P, max_iter=300)
    for s in layout.sides:
        pts = result.P[s.index]
        assert np.allclose(s.side.at(s.side.project(pts)), pts, atol=1e-9)
    for corner in [(0, 0), (-1, 0), (-1, -1), (0, -1)]:
        assert np.array_equal(result.P[corner], P[corner])
    assert result.value < result.initial_value


def test_nested_minimisation_reaches_the_single_level_minimum():
    sides, P, metric = square_problem(33)
    F = GridFunctional((33, 33), metric)
    direct = minimise(F, Layout((33, 33), sides), P, max_iter=5000, ftol=1e-12)
    nested = minimise_nested(Problem(metric), sides, P, min_nodes=9, max_iter=5000, ftol=1e-12)
    assert nested.value == pytest.approx(direct.value, rel=1e-7)


@st.composite
def four_corner_loops(draw):
    """Star-shaped loops with four clear corners: a perturbed quadrilateral
    whose sides bulge smoothly in or out."""
    corners = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])
    corners += np.array(draw(st.lists(st.floats(-15, 15), min_size=8, max_size=8))).reshape(4, 2)
    bulges = draw(st.lists(st.floats(-0.12, 0.12), min_size=4, max_size=4))
    points = []
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        normal = np.array([b[1] - a[1], a[0] - b[0]])  # outward for a CCW loop
        for s in np.linspace(0, 1, 9)[:-1]:
            points.append(a + s * (b - a) + bulges[k] * np.sin(np.pi * s) * normal)
    return np.array(points)


@settings(max_examples=25, deadline=None)
@given(four_corner_loops(), st.lists(st.floats(0.0, 3.0), min_size=3, max_size=3), st.sampled_from(["lbfgs", "newton"]))
def test_no_cell_ever_folds(loop, amplitudes, method):
    sides = split_loop(loop)
    P, _ = coons(sides, (9, 9))
    if not is_valid(P):
        P, _ = winslow_smooth(P, 3000, until_valid=True)
    assert is_valid(P)
    # A smooth random control: f_u, f_v from Gaussian bumps placed by the loop.
    x, y = P[..., 0] / 100, P[..., 1] / 100
    f_u = amplitudes[0] * np.exp(-8 * ((x - 0.3) ** 2 + (y - 0.6) ** 2)) + amplitudes[2] * x
    f_v = amplitudes[1] * np.exp(-8 * ((x - 0.7) ** 2 + (y - 0.3) ** 2))
    F = GridFunctional((9, 9), Metric.from_control(f_u, f_v))
    seen = []

    def check(Q):
        seen.append(float(corner_jacobians(Q).min()))

    result = minimise(F, Layout((9, 9), sides), P, method=method, max_iter=40, callback=check)
    assert min(seen, default=1.0) > 0  # every accepted iterate (none when already optimal)
    assert np.all(corner_jacobians(result.P) > 0)
    assert result.value <= result.initial_value
