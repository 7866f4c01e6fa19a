"""B-spline and NURBS surfaces: closed forms, exact derivatives, file formats, input errors."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext
from csfc_core.contracts.job import load_job_text
from csfc_core.drivers.steps import build_region, build_surface
from csfc_core.contracts.registry import default_registry
from csfc_surfaces.bspline import BSplineSurface, BSplineSurfaceLoader

CORNERS = np.array([[[0.0, 0.0, 0.0], [0.0, 10.0, 2.0]], [[12.0, 1.0, -1.0], [11.0, 9.0, 5.0]]])


def clamped(n: int, p: int, interior=None) -> np.ndarray:
    inner = np.linspace(0, 1, n - p + 1)[1:-1] if interior is None else np.asarray(interior, float)
    return np.r_[[0.0] * (p + 1), inner, [1.0] * (p + 1)]


def random_interior(rng, count: int) -> np.ndarray:
    """Interior knots with spans within a factor 3 of each other (bounded derivatives)."""
    edges = np.cumsum(rng.uniform(0.5, 1.5, count + 1))
    return edges[:-1] / edges[-1]


def random_surface(seed: int, rational: bool, p: int = 3, q: int = 2, n_u: int = 6, n_v: int = 5) -> BSplineSurface:
    rng = np.random.default_rng(seed)
    tu = clamped(n_u, p, random_interior(rng, n_u - p - 1))
    tv = 2.0 * clamped(n_v, q, random_interior(rng, n_v - q - 1))
    P = rng.normal(scale=10.0, size=(n_u, n_v, 3))
    W = rng.uniform(0.5, 2.0, (n_u, n_v)) if rational else None
    return BSplineSurface([p, q], tu, tv, P, W)


def quarter_cylinder(R: float, H: float) -> BSplineSurface:
    c = np.sqrt(0.5)
    ring = [[R, 0.0], [R, R], [0.0, R]]
    P = [[[x, y, 0.0], [x, y, H]] for x, y in ring]
    return BSplineSurface([2, 1], [0, 0, 0, 1, 1, 1], [0, 0, 1, 1], P, weights=[[1, 1], [c, c], [1, 1]])


# ------------------------------------------------------------------ closed forms
def test_bilinear_patch_is_bilinear_interpolation():
    s = BSplineSurface([1, 1], [0, 0, 1, 1], [0, 0, 1, 1], CORNERS)
    u, v = np.random.default_rng(0).uniform(0, 1, (2, 200))
    P00, P01, P10, P11 = CORNERS[0, 0], CORNERS[0, 1], CORNERS[1, 0], CORNERS[1, 1]
    U, V = u[:, None], v[:, None]
    d = s.derivatives(u, v)
    np.testing.assert_allclose(d.S, (1 - U) * (1 - V) * P00 + (1 - U) * V * P01 + U * (1 - V) * P10 + U * V * P11,
                               atol=1e-12)
    np.testing.assert_allclose(d.Su, (1 - V) * (P10 - P00) + V * (P11 - P01), atol=1e-12)
    np.testing.assert_allclose(d.Sv, (1 - U) * (P01 - P00) + U * (P11 - P10), atol=1e-12)
    np.testing.assert_allclose(d.Suv, np.broadcast_to(P11 - P10 - P01 + P00, d.S.shape), atol=1e-12)
    assert np.all(d.Suu == 0) and np.all(d.Svv == 0)


def test_greville_abscissae_give_linear_precision():
    """x_i at the Greville abscissae makes x(u) = u exactly, for any knots."""
    p, n = 3, 7
    t = clamped(n, p, [0.1, 0.15, 0.6])
    greville = np.array([t[i + 1:i + p + 1].mean() for i in range(n)])
    P = np.zeros((n, 2, 3))
    P[:, :, 0] = 40.0 * greville[:, None]
    P[:, 1, 1] = 5.0
    s = BSplineSurface([p, 1], t, [0, 0, 1, 1], P)
    u = np.linspace(0, 1, 101)
    d = s.derivatives(u, 0.3)
    np.testing.assert_allclose(d.S[:, 0], 40.0 * u, atol=1e-12)
    np.testing.assert_allclose(d.Su[:, 0], 40.0, atol=1e-11)
    np.testing.assert_allclose(d.Suu[:, 0], 0.0, atol=1e-9)


@pytest.mark.parametrize("R", [1.0, 25.0])
def test_nurbs_quarter_cylinder_is_exactly_circular(R):
    s = quarter_cylinder(R, 40.0)
    u, v = np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 5), indexing="ij")
    S = s.point(u, v)
    np.testing.assert_allclose(np.hypot(S[..., 0], S[..., 1]), R, rtol=1e-13)
    np.testing.assert_allclose(S[..., 2], 40.0 * v, atol=1e-12)
    # Su x Sv points outwards: the cylinder is convex as seen by the tool.
    k1, k2, d1, d2 = s.principal_curvatures(u, v)
    np.testing.assert_allclose(k2, -1.0 / R, rtol=1e-9)
    np.testing.assert_allclose(k1, 0.0, atol=1e-9 / R)
    np.testing.assert_allclose(np.abs(d1[..., 2]), 1.0, atol=1e-9)  # the straight direction is the axis
    flipped = s.reversed_v()
    k1f, _, _, _ = flipped.principal_curvatures(u, v)
    np.testing.assert_allclose(k1f, 1.0 / R, rtol=1e-9)


def test_reversed_v_runs_v_backwards_and_flips_the_normal():
    s = random_surface(3, rational=True)
    r = s.reversed_v()
    assert r.domain == s.domain
    (v0, v1) = s.domain[1]
    u, v = np.random.default_rng(1).uniform(0, 1, 50), np.random.default_rng(2).uniform(v0, v1, 50)
    np.testing.assert_allclose(r.point(u, v), s.point(u, v0 + v1 - v), atol=1e-11)
    np.testing.assert_allclose(r.normal(u, v), -s.normal(u, v0 + v1 - v), atol=1e-10)


# --------------------------------------------------- exact and independent values
def dense_basis(t: np.ndarray, p: int, x: np.ndarray) -> np.ndarray:
    """All basis functions at x, from scipy's design matrix (a second code path)."""
    return BSpline.design_matrix(x, t, p).toarray()


@pytest.mark.parametrize("rational", [False, True])
def test_values_match_the_defining_sum(rational):
    s = random_surface(11, rational)
    (tu, tv), (p, q) = s.knots, s.degree
    rng = np.random.default_rng(5)
    u, v = rng.uniform(*s.domain[0], 300), rng.uniform(*s.domain[1], 300)
    Nu, Nv = dense_basis(tu, p, u), dense_basis(tv, q, v)
    W = s.weights if rational else np.ones(s.control_points.shape[:2])
    numerator = np.einsum("mi,mj,ij,ijk->mk", Nu, Nv, W, s.control_points)
    denominator = np.einsum("mi,mj,ij->m", Nu, Nv, W)
    np.testing.assert_allclose(s.point(u, v), numerator / denominator[:, None], rtol=1e-12, atol=1e-11)


def central_differences(s: BSplineSurface, u, v, h=1e-5):
    f = s.point
    Su = (f(u + h, v) - f(u - h, v)) / (2 * h)
    Sv = (f(u, v + h) - f(u, v - h)) / (2 * h)
    Suu = (f(u + h, v) - 2 * f(u, v) + f(u - h, v)) / h**2
    Svv = (f(u, v + h) - 2 * f(u, v) + f(u, v - h)) / h**2
    Suv = (f(u + h, v + h) - f(u + h, v - h) - f(u - h, v + h) + f(u - h, v - h)) / (4 * h * h)
    return Su, Sv, Suu, Suv, Svv


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), rational=st.booleans())
def test_derivatives_agree_with_finite_differences(seed, rational):
    s = random_surface(seed, rational)
    rng = np.random.default_rng(seed)
    # Stay away from knots, where second derivatives jump (C1 joins of a cubic are C2, of a quadratic C1).
    (tu, tv) = s.knots
    u, v = rng.uniform(*s.domain[0], 40), rng.uniform(*s.domain[1], 40)
    far = (np.min(np.abs(u[:, None] - tu[None]), 1) > 1e-3) & (np.min(np.abs(v[:, None] - tv[None]), 1) > 1e-3)
    u, v = u[far], v[far]
    d = s.derivatives(u, v, order=2)
    for exact, approx, tol in zip((d.Su, d.Sv, d.Suu, d.Suv, d.Svv), central_differences(s, u, v),
                                  (1e-7, 1e-7, 1e-4, 1e-4, 1e-4)):
        np.testing.assert_allclose(exact, approx, rtol=0, atol=tol * np.abs(exact).max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6), factor=st.floats(0.01, 100.0))
def test_scaling_all_weights_changes_nothing(seed, factor):
    s = random_surface(seed, rational=True)
    scaled = BSplineSurface(s.degree, *s.knots, s.control_points, s.weights * factor)
    u, v = np.random.default_rng(seed).uniform(0, 1, (2, 30))
    a, b = s.derivatives(u, 2 * v), scaled.derivatives(u, 2 * v)
    for x, y in zip((a.S, a.Su, a.Sv, a.Suu, a.Suv, a.Svv), (b.S, b.Su, b.Sv, b.Suu, b.Suv, b.Svv)):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9 * np.abs(x).max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_affine_invariance(seed):
    """Moving the control net by an affine map moves the surface and its derivatives alike."""
    s = random_surface(seed, rational=True)
    rng = np.random.default_rng(seed + 1)
    A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
    moved = BSplineSurface(s.degree, *s.knots, s.control_points @ A.T + b, s.weights)
    u, v = rng.uniform(0, 1, (2, 30))
    d, m = s.derivatives(u, 2 * v), moved.derivatives(u, 2 * v)
    np.testing.assert_allclose(m.S, d.S @ A.T + b, atol=1e-9 * (1 + np.abs(m.S).max()))
    for x, y in ((d.Su, m.Su), (d.Suu, m.Suu), (d.Suv, m.Suv), (d.Svv, m.Svv)):
        np.testing.assert_allclose(y, x @ A.T, atol=1e-9 * (1 + np.abs(y).max()))


def test_equal_weights_give_the_polynomial_spline_and_shapes_broadcast():
    s = random_surface(8, rational=False)
    r = BSplineSurface(s.degree, *s.knots, s.control_points, np.full(s.control_points.shape[:2], 3.0))
    u = np.linspace(0, 1, 12).reshape(3, 4)
    a, b = s.derivatives(u, 0.7), r.derivatives(u, 0.7)
    assert a.S.shape == (3, 4, 3) and a.Svv.shape == (3, 4, 3)
    np.testing.assert_allclose(a.Suv, b.Suv, atol=1e-10)
    assert s.derivatives(0.2, 0.3, order=1).Suu is None


# --------------------------------------------------------------- loader and files
def loader_load(options, tmp_path=Path(".")):
    return BSplineSurfaceLoader().load(options, LoadContext(source="job.toml", base_dir=tmp_path))


def test_json_and_npz_files_match_inline(tmp_path):
    s = random_surface(21, rational=True)
    net = s.to_dict()
    (tmp_path / "net.json").write_text(json.dumps(net))
    np.savez(tmp_path / "net.npz", **{k: np.asarray(v) for k, v in net.items()})
    inline = loader_load(net, tmp_path)
    u, v = np.random.default_rng(0).uniform(0, 1, (2, 50))
    for name in ("net.json", "net.npz"):
        from_file = loader_load({"file": name}, tmp_path)
        np.testing.assert_array_equal(from_file.derivatives(u, 2 * v).Suv, inline.derivatives(u, 2 * v).Suv)


def test_job_with_inline_nurbs_and_flip_normal(tmp_path):
    s = quarter_cylinder(10.0, 20.0)
    net = s.to_dict()
    text = textwrap.dedent(f"""\
        [surface]
        kind = "bspline"
        degree = {net['degree']}
        knots_u = {net['knots_u']}
        knots_v = {net['knots_v']}
        control_points = {net['control_points']}
        weights = {net['weights']}
        flip_normal = true

        [cutter]
        kind = "ball"
        radius = 3.0

        [tolerance]
        scallop = 0.05
        """)
    registry = default_registry()
    job = load_job_text(text, source="job.toml", base_dir=tmp_path, registry=registry)
    surface = build_surface(job, registry)
    region = build_region(job, surface)
    assert region.area == pytest.approx(1.0)
    k1, k2, _, _ = surface.principal_curvatures(0.5, 0.5)
    assert float(k1) == pytest.approx(0.1, rel=1e-9)  # concave after flipping: the inside of the cylinder


GOOD = {"degree": [1, 1], "knots_u": [0, 0, 1, 1], "knots_v": [0, 0, 1, 1], "control_points": CORNERS.tolist()}
CUBIC = {"degree": [3, 3], "knots_u": [0, 0, 0, 0, 1, 1, 1, 1], "knots_v": [0, 0, 0, 0, 1, 1, 1, 1],
         "control_points": [[[i, j, 0.0] for j in range(4)] for i in range(4)]}


def changed(base, **keys):
    out = json.loads(json.dumps(base))
    out.update(keys)
    return out


BAD_NETS = [
    (changed(CUBIC, knots_u=[0, 0, 0, 0, 1, 0.5, 1, 1]),
     "surface.knots_u: must be non-decreasing, knots_u[5] = 0.5 < knots_u[4] = 1"),
    (changed(CUBIC, knots_v=[0, 0, 0, 0, 0.5, 1, 1, 1, 1]),
     "surface.knots_v: must have n_v + degree + 1 = 4 + 3 + 1 = 8 knots (4 control points, degree 3), got 9"),
    (changed(CUBIC, control_points=[[[0, 0, 0]] * 4, [[0, 0, 0]] * 3, [[0, 0, 0]] * 4, [[0, 0, 0]] * 4]),
     "surface.control_points[1]: has 3 points, row 0 has 4: every row needs n_v points"),
    (changed(CUBIC, control_points=[[[0, 0, 0]] * 4, [[0, 0, 0]] * 4, [[0, 0, 0], [1, 2], [0, 0, 0], [0, 0, 0]],
                                    [[0, 0, 0]] * 4]),
     "surface.control_points[2][1]: must be [x, y, z] (3 numbers), got [1, 2]"),
    (changed(CUBIC, control_points=[[0, 0, 0], [1, 0, 0]]),
     "surface.control_points: must be n_u rows of n_v [x, y, z] points (a list of lists of points), "
     "got a single list of points"),
    (changed(GOOD, control_points=[[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, "a"]]]),
     "surface.control_points[1][1]: must be [x, y, z] (3 numbers), got [1, 1, 'a']"),
    (changed(GOOD, weights=[[1, 1]]), "surface.weights: must have n_u = 2 rows like control_points, got 1"),
    (changed(GOOD, weights=[[1, 1], [1, 1, 1]]),
     "surface.weights[1]: has 3 weights, control_points has n_v = 2 points per row"),
    (changed(GOOD, weights=[[1, 1], [1, 0]]), "surface.weights[1][1]: must be > 0 and finite, got 0"),
    (changed(GOOD, weights=[[1, 1], [-2, 1]]), "surface.weights[1][0]: must be > 0 and finite, got -2"),
    (changed(GOOD, degree=[2, 1], knots_u=[0, 0, 0, 1, 1]),
     "surface.control_points: has 2 points along u, degree 2 needs at least 3"),
    (changed(CUBIC, control_points=[[[i, j, 0.0] for j in range(5)] for i in range(4)],
             knots_v=[0, 0, 0, 0, 0, 0.5, 1, 1, 1]),
     "surface.knots_v: an end knot is repeated more than degree + 1 = 4 times (a control point would have no "
     "influence)"),
    (changed(CUBIC, control_points=[[[i, j, 0.0] for j in range(4)] for i in range(8)],
             knots_u=[0, 0, 0, 0, 0.5, 0.5, 0.5, 0.5, 1, 1, 1, 1]),
     "surface.knots_u: interior knot 0.5 is repeated 4 times, at most degree = 3 allowed (more would make the "
     "surface discontinuous)"),
    (changed(GOOD, knots_u=[1, 1, 1, 1]), "surface.knots_u: the parametric domain [knots_u[1], knots_u[2]] = [1, 1] "
     "is empty"),
]


@pytest.mark.parametrize("net, message", BAD_NETS)
def test_bad_nets_name_the_field(net, message):
    with pytest.raises(InputError) as err:
        loader_load(net)
    assert str(err.value) == f"job.toml: {message}"


@pytest.mark.parametrize("options, message", [
    (changed(GOOD, degree=[0, 1]), "surface.degree: must be >= 1, got 0"),
    ({k: v for k, v in GOOD.items() if k != "control_points"},
     'surface.control_points: is required (or give the net in a file: file = "net.json")'),
    (changed(GOOD, file="net.json"), "surface.degree: give either file or the inline net, not both"),
    ({"file": "missing.json"}, "surface.file: file not found: missing.json"),
    ({"file": "net.txt"}, "surface.file: must be a .json or .npz file, got 'net.txt'"),
    (changed(GOOD, weight=[[1, 1], [1, 1]]), "surface.weight: unknown key (did you mean 'weights'?)"),
])
def test_bad_options(options, message, tmp_path):
    with pytest.raises(InputError) as err:
        loader_load(options, tmp_path)
    assert str(err.value) == f"job.toml: {message}"


def test_errors_inside_a_file_name_the_file(tmp_path):
    (tmp_path / "bad.json").write_text(json.dumps(changed(GOOD, weights=[[1, 1], [1, 0]])))
    (tmp_path / "typo.json").write_text(json.dumps(changed(GOOD, knot_u=[0, 1])))
    (tmp_path / "broken.json").write_text("{")
    np.savez(tmp_path / "bad.npz", **{**{k: np.asarray(v) for k, v in GOOD.items()}, "degree": np.array([1.5, 1])})
    cases = {
        "bad.json": "bad.json: weights[1][1]: must be > 0 and finite, got 0",
        "typo.json": "typo.json: knot_u: unknown key (did you mean 'knots_u'?)",
        "bad.npz": "bad.npz: degree: item 0: must be an integer, got 1.5",
    }
    for name, message in cases.items():
        with pytest.raises(InputError) as err:
            loader_load({"file": name}, tmp_path)
        assert str(err.value) == message
    with pytest.raises(InputError, match=r"^job.toml: surface.file: cannot read broken.json: Expecting"):
        loader_load({"file": "broken.json"}, tmp_path)


def test_listing_plugins_does_not_import_opencascade():
    code = ("import sys; from csfc_core.contracts.registry import default_registry; r = default_registry(); "
            "names = r.names('surface'); print(sorted(names), 'OCP' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert all(f"'{kind}'" in out for kind in ("bspline", "expression", "step", "iges"))
    assert out.strip().endswith("False")
