"""Differential geometry against closed forms, on expression surfaces.

Sign convention (csfc_core.contracts.geometry): curvature is positive where the surface
bends towards the normal Su x Sv. All closed forms below are written for the
normal the parametrisation gives, and flipped with ``flip_normal``.
"""

import doctest

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import csfc_core.contracts.geometry
from csfc_surfaces._symbolic import Graph, Program
from csfc_surfaces.expression import ExpressionSurface, parse_expression

RTOL = 1e-6
rng = np.random.default_rng(20090101)


def dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def assert_frame(surface, u, v):
    """d1, d2, n form a right-handed orthonormal frame."""
    k1, k2, d1, d2 = surface.principal_curvatures(u, v)
    n = surface.normal(u, v)
    assert np.all(k1 >= k2)
    for a, b in [(d1, d2), (d1, n), (d2, n)]:
        assert_allclose(dot(a, b), 0, atol=1e-12)
    assert_allclose(np.linalg.norm(d1, axis=-1), 1, rtol=1e-12)
    assert_allclose(np.cross(d1, d2), n, atol=1e-12)


def assert_close(got, want, rtol, atol):
    """Like assert_allclose, with an array of absolute tolerances."""
    err = np.abs(got - want)
    bad = ~(err <= rtol * np.abs(want) + atol)
    assert not np.any(bad), f"{int(bad.sum())} mismatches, e.g. got {got[bad][:3]}, want {want[bad][:3]}"


def parallel(a, b):
    """|cos| of the angle between the vectors (1 when parallel either way)."""
    return np.abs(dot(a, b)) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))


# ------------------------------------------------------------------ sphere
R_SPHERE = 40.0
SPHERE = dict(x=f"{R_SPHERE}*cos(v)*cos(u)", y=f"{R_SPHERE}*cos(v)*sin(u)", z=f"{R_SPHERE}*sin(v)",
              u=(0.0, 2 * np.pi), v=(-1.4, 1.4))


@pytest.mark.parametrize("flip", [False, True])
def test_sphere(flip):
    s = ExpressionSurface(**SPHERE, flip_normal=flip)
    u, v = rng.uniform(0, 2 * np.pi, 500), rng.uniform(-1.4, 1.4, 500)
    S = s.point(u, v)
    outward = S / R_SPHERE
    assert_allclose(np.linalg.norm(S, axis=-1), R_SPHERE, rtol=1e-12)
    sign = -1.0 if flip else 1.0  # Su x Sv points outwards unless flipped
    assert_allclose(s.normal(u, v), sign * outward, atol=1e-12)
    k1, k2, _, _ = s.principal_curvatures(u, v)
    # Seen from outside the sphere is convex (-1/R); from inside it is a bowl (+1/R).
    assert_allclose(k1, -sign / R_SPHERE, rtol=RTOL)
    assert_allclose(k2, -sign / R_SPHERE, rtol=RTOL)
    assert_frame(s, u, v)
    theta = rng.uniform(0, np.pi, 500)
    assert_allclose(s.normal_curvature(u, v, np.cos(theta), np.sin(theta)), -sign / R_SPHERE, rtol=RTOL)


def test_sphere_fundamental_forms():
    s = ExpressionSurface(**SPHERE)
    u, v = rng.uniform(0, 2 * np.pi, 200), rng.uniform(-1.4, 1.4, 200)
    R, c = R_SPHERE, np.cos(v)
    g = s.fundamental_forms(u, v)
    assert_allclose(g.E, R * R * c * c, rtol=1e-12)
    assert_allclose(g.F, 0, atol=1e-9)
    assert_allclose(g.G, R * R, rtol=1e-12)
    assert_allclose(g.L, -R * c * c, rtol=1e-10)
    assert_allclose(g.M, 0, atol=1e-9)
    assert_allclose(g.N, -R, rtol=1e-12)
    # The separate accessors agree with the combined one.
    assert_allclose(np.array(s.first_fundamental_form(u, v)), np.array([g.E, g.F, g.G]))
    assert_allclose(np.array(s.second_fundamental_form(u, v)), np.array([g.L, g.M, g.N]))


# ---------------------------------------------------------------- cylinder
@pytest.mark.parametrize("flip", [False, True])
def test_cylinder(flip):
    R = 7.5
    s = ExpressionSurface(f"{R}*cos(u)", f"{R}*sin(u)", "v", u=(0, 2 * np.pi), v=(-20, 20), flip_normal=flip)
    u, v = rng.uniform(0, 2 * np.pi, 300), rng.uniform(-20, 20, 300)
    radial = np.stack([np.cos(u), np.sin(u), 0 * u], -1)
    around = np.stack([-np.sin(u), np.cos(u), 0 * u], -1)
    axis = np.broadcast_to([0.0, 0.0, 1.0], radial.shape)
    sign = -1.0 if flip else 1.0
    assert_allclose(s.normal(u, v), sign * radial, atol=1e-12)
    k1, k2, d1, d2 = s.principal_curvatures(u, v)
    if not flip:  # convex: 0 along the axis, -1/R around it
        assert_allclose(k1, 0, atol=1e-12)
        assert_allclose(k2, -1 / R, rtol=RTOL)
        assert_allclose(parallel(d1, axis), 1, rtol=1e-12)
        assert_allclose(parallel(d2, around), 1, rtol=1e-12)
    else:  # seen from inside: +1/R around, 0 along the axis
        assert_allclose(k1, 1 / R, rtol=RTOL)
        assert_allclose(k2, 0, atol=1e-12)
        assert_allclose(parallel(d1, around), 1, rtol=1e-12)
        assert_allclose(parallel(d2, axis), 1, rtol=1e-12)
    assert_frame(s, u, v)


# ------------------------------------------------------------------ saddle
A_SADDLE = 25.0


def monge_closed_form(fx, fy, fxx, fxy, fyy):
    """Gaussian and mean curvature of z = f(x, y) with the upward normal."""
    w2 = 1 + fx * fx + fy * fy
    K = (fxx * fyy - fxy * fxy) / (w2 * w2)
    H = ((1 + fy * fy) * fxx - 2 * fx * fy * fxy + (1 + fx * fx) * fyy) / (2 * w2**1.5)
    return K, H


def test_saddle_at_origin():
    a = A_SADDLE
    s = ExpressionSurface("u", "v", f"(u^2 - v^2)/(2*{a})", u=(-10, 10), v=(-10, 10))
    k1, k2, d1, d2 = s.principal_curvatures(0.0, 0.0)
    assert_allclose([k1, k2], [1 / a, -1 / a], rtol=RTOL)
    assert_allclose(s.normal(0.0, 0.0), [0, 0, 1], atol=1e-15)
    assert_allclose(parallel(d1, np.array([1.0, 0, 0])), 1, rtol=1e-12)
    assert_allclose(parallel(d2, np.array([0, 1.0, 0])), 1, rtol=1e-12)


def test_saddle_away_from_origin():
    a = A_SADDLE
    s = ExpressionSurface("u", "v", f"(u^2 - v^2)/(2*{a})", u=(-30, 30), v=(-30, 30))
    x, y = rng.uniform(-30, 30, 500), rng.uniform(-30, 30, 500)
    fx, fy = x / a, -y / a
    K, H = monge_closed_form(fx, fy, 1 / a, 0.0, -1 / a)
    k1, k2, _, _ = s.principal_curvatures(x, y)
    assert_allclose(k1 * k2, K, rtol=RTOL)
    assert_allclose((k1 + k2) / 2, H, rtol=RTOL, atol=1e-12 / a)
    root = np.sqrt(H * H - K)
    assert_allclose(k1, H + root, rtol=RTOL)
    assert_allclose(k2, H - root, rtol=RTOL)
    up = np.stack([-fx, -fy, np.ones_like(x)], -1)
    assert_allclose(s.normal(x, y), up / np.linalg.norm(up, axis=-1, keepdims=True), atol=1e-14)
    assert_frame(s, x, y)


# ------------------------------------------------------------------- torus
@pytest.mark.parametrize("flip", [False, True])
def test_torus(flip):
    R, r = 30.0, 8.0
    s = ExpressionSurface(f"({R} + {r}*cos(v))*cos(u)", f"({R} + {r}*cos(v))*sin(u)", f"{r}*sin(v)",
                          u=(0, 2 * np.pi), v=(0, 2 * np.pi), flip_normal=flip)
    u, phi = rng.uniform(0, 2 * np.pi, 500), rng.uniform(0, 2 * np.pi, 500)
    v = 2 * np.pi - phi if flip else phi  # flip_normal evaluates the formulas at v0 + v1 - v
    outward = np.stack([np.cos(u) * np.cos(phi), np.sin(u) * np.cos(phi), np.sin(phi)], -1)
    sign = -1.0 if flip else 1.0
    assert_allclose(s.normal(u, v), sign * outward, atol=1e-12)
    parallel_k = -np.cos(phi) / (R + r * np.cos(phi))  # around the axis (convex outside, saddle inside)
    meridian_k = -1 / r * np.ones_like(phi)  # around the tube: always convex from outside
    k1, k2, d1, d2 = s.principal_curvatures(u, v)
    if not flip:
        assert_allclose(k1, parallel_k, rtol=RTOL, atol=1e-12)
        assert_allclose(k2, meridian_k, rtol=RTOL)
    else:
        assert_allclose(k1, -meridian_k, rtol=RTOL)
        assert_allclose(k2, -parallel_k, rtol=RTOL, atol=1e-12)
    g = s.fundamental_forms(u, v)
    w = R + r * np.cos(phi)
    assert_allclose([g.E, g.G], [w * w, r * r * np.ones_like(w)], rtol=1e-12)
    assert_allclose(g.F, 0, atol=1e-10)
    assert_allclose([g.L, g.M, g.N], sign * np.array([-w * np.cos(phi), 0 * w, -r * np.ones_like(w)]),
                    atol=1e-10)
    assert_frame(s, u, v)


# -------------------------------------------------------- normal curvature
@pytest.mark.parametrize("surface", [
    ExpressionSurface("(30 + 8*cos(v))*cos(u)", "(30 + 8*cos(v))*sin(u)", "8*sin(v)", u=(0, 6.28), v=(0, 6.28)),
    ExpressionSurface("u", "v", "(u^2 - v^2)/50", u=(-30, 30), v=(-30, 30)),
    # A skewed parametrisation (F != 0) of a bumpy patch.
    ExpressionSurface("u + 0.3*v", "v", "3*sin(u/7)*cos(v/5)", u=(-20, 20), v=(-20, 20)),
], ids=["torus", "saddle", "skewed"])
def test_euler_formula(surface):
    (u0, u1), (v0, v1) = surface.domain
    u, v = rng.uniform(u0, u1, 300), rng.uniform(v0, v1, 300)
    theta = rng.uniform(0, 2 * np.pi, 300)
    g = surface.fundamental_forms(u, v)
    k1, k2, d1, d2 = g.principal()
    t = np.cos(theta)[:, None] * d1 + np.sin(theta)[:, None] * d2
    euler = k1 * np.cos(theta) ** 2 + k2 * np.sin(theta) ** 2
    scale = np.maximum(np.abs(k1), np.abs(k2))
    assert_close(g.normal_curvature_3d(t), euler, RTOL, 1e-9 * scale)
    # Parameter directions give the same curvature as the 3-D tangent they map to.
    du, dv = g.tangent_to_parameters(t)
    assert_allclose(du[:, None] * g.d.Su + dv[:, None] * g.d.Sv, t, atol=1e-12)
    assert_close(surface.normal_curvature(u, v, du, dv), euler, RTOL, 1e-9 * scale)
    # Components normal to the tangent plane are ignored.
    assert_close(g.normal_curvature_3d(t + 5 * g.n), euler, RTOL, 1e-9 * scale)


@settings(max_examples=60, deadline=None)
@given(coef=st.lists(st.floats(-0.5, 0.5), min_size=7, max_size=7),
       x=st.floats(-1, 1), y=st.floats(-1, 1))
def test_monge_patch_matches_closed_form(coef, x, y):
    """z = quadratic + cubic terms: K and H from the principal curvatures."""
    a, b, c, d, f, g, h = coef
    z = f"{a}*u + {b}*v + {c}*u^2 + {d}*u*v + {f}*v^2 + {g}*u^3 + {h}*u*v^2"
    s = ExpressionSurface("u", "v", z, u=(-1, 1), v=(-1, 1))
    fx = a + 2 * c * x + d * y + 3 * g * x * x + h * y * y
    fy = b + d * x + 2 * f * y + 2 * h * x * y
    fxx, fxy, fyy = 2 * c + 6 * g * x, d + 2 * h * y, 2 * f + 2 * h * x
    K, H = monge_closed_form(fx, fy, fxx, fxy, fyy)
    k1, k2, _, _ = s.principal_curvatures(x, y)
    scale = max(abs(float(k1)), abs(float(k2)), 1e-3)
    assert abs(k1 * k2 - K) <= RTOL * scale * scale
    assert abs((k1 + k2) / 2 - H) <= RTOL * scale


def test_geometry_doctest():
    assert doctest.testmod(csfc_core.contracts.geometry).failed == 0


# ------------------------------------------- exact derivatives (expressions)
CLOSED_FORMS = {  # f(w), f'(w), f''(w) for w in (0.1, 0.9)
    "sin(w)": (np.sin, np.cos, lambda w: -np.sin(w)),
    "cos(w)": (np.cos, lambda w: -np.sin(w), lambda w: -np.cos(w)),
    "tan(w)": (np.tan, lambda w: 1 / np.cos(w) ** 2, lambda w: 2 * np.tan(w) / np.cos(w) ** 2),
    "asin(w)": (np.arcsin, lambda w: (1 - w * w) ** -0.5, lambda w: w * (1 - w * w) ** -1.5),
    "acos(w)": (np.arccos, lambda w: -((1 - w * w) ** -0.5), lambda w: -w * (1 - w * w) ** -1.5),
    "atan(w)": (np.arctan, lambda w: 1 / (1 + w * w), lambda w: -2 * w / (1 + w * w) ** 2),
    "sinh(w)": (np.sinh, np.cosh, np.sinh),
    "cosh(w)": (np.cosh, np.sinh, np.cosh),
    "tanh(w)": (np.tanh, lambda w: 1 / np.cosh(w) ** 2, lambda w: -2 * np.tanh(w) / np.cosh(w) ** 2),
    "exp(2*w)": (lambda w: np.exp(2 * w), lambda w: 2 * np.exp(2 * w), lambda w: 4 * np.exp(2 * w)),
    "log(w)": (np.log, lambda w: 1 / w, lambda w: -1 / w**2),
    "sqrt(w)": (np.sqrt, lambda w: 0.5 / np.sqrt(w), lambda w: -0.25 * w**-1.5),
    "abs(w - 0.5)": (lambda w: np.abs(w - 0.5), lambda w: np.sign(w - 0.5), lambda w: 0 * w),
    "w^3": (lambda w: w**3, lambda w: 3 * w * w, lambda w: 6 * w),
    "2^w": (lambda w: 2**w, lambda w: 2**w * np.log(2), lambda w: 2**w * np.log(2) ** 2),
    "w^w": (lambda w: w**w, lambda w: w**w * (np.log(w) + 1), lambda w: w**w * ((np.log(w) + 1) ** 2 + 1 / w)),
    "1/(1 + w)": (lambda w: 1 / (1 + w), lambda w: -1 / (1 + w) ** 2, lambda w: 2 / (1 + w) ** 3),
    "atan2(w, 2)": (lambda w: np.arctan2(w, 2), lambda w: 2 / (4 + w * w), lambda w: -4 * w / (4 + w * w) ** 2),
    "atan2(1, w)": (lambda w: np.arctan2(1, w), lambda w: -1 / (1 + w * w), lambda w: 2 * w / (1 + w * w) ** 2),
}


@pytest.mark.parametrize("formula", CLOSED_FORMS)
def test_derivatives_of_each_function(formula):
    f, df, ddf = CLOSED_FORMS[formula]
    w = np.linspace(0.1, 0.9, 17)
    w = w[np.abs(w - 0.5) > 1e-9]  # abs has a kink at 0.5
    for var in "uv":
        # z = f(var) * g(other), g = 1 + other^2, so that every second derivative is exercised.
        other = "v" if var == "u" else "u"
        s = ExpressionSurface("u", "v", f"({formula.replace('w', var)}) * (1 + {other}^2)")
        o = 0.3
        d = s.derivatives(w, o) if var == "u" else s.derivatives(o, w)
        g, dg = 1 + o * o, 2 * o
        d_var, d_other = (d.Su, d.Sv) if var == "u" else (d.Sv, d.Su)
        dd_var, dd_other = (d.Suu, d.Svv) if var == "u" else (d.Svv, d.Suu)
        assert_allclose(d.S[:, 2], f(w) * g, rtol=1e-13)
        assert_allclose(d_var[:, 2], df(w) * g, rtol=1e-12)
        assert_allclose(d_other[:, 2], f(w) * dg, rtol=1e-12)
        assert_allclose(dd_var[:, 2], ddf(w) * g, rtol=1e-11, atol=1e-14)
        assert_allclose(d.Suv[:, 2], df(w) * dg, rtol=1e-12)
        assert_allclose(dd_other[:, 2], f(w) * 2, rtol=1e-12)


def test_atan2_of_both_parameters():
    s = ExpressionSurface("u", "v", "atan2(v, u)", u=(0.5, 2), v=(0.5, 2))
    u, v = rng.uniform(0.5, 2, 50), rng.uniform(0.5, 2, 50)
    d, r2 = s.derivatives(u, v), u * u + v * v
    assert_allclose(d.Su[:, 2], -v / r2, rtol=1e-12)
    assert_allclose(d.Sv[:, 2], u / r2, rtol=1e-12)
    assert_allclose(d.Suu[:, 2], 2 * u * v / r2**2, rtol=1e-12)
    assert_allclose(d.Suv[:, 2], (v * v - u * u) / r2**2, rtol=1e-9, atol=1e-14)
    assert_allclose(d.Svv[:, 2], -2 * u * v / r2**2, rtol=1e-12)


ANALYTIC = ["sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt"]
leaves = st.sampled_from(["u", "v", "u", "v", "pi", "e", "0.5", "1.7", "3"])


def _extend(inner):
    return st.one_of(
        st.tuples(inner, st.sampled_from("+-*/"), inner).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(inner, st.sampled_from(["2", "3", "0.5", "-1", "1.5", "-2"])).map(lambda t: f"({t[0]})^{t[1]}"),
        st.tuples(inner, inner).map(lambda t: f"({t[0]})**({t[1]})"),
        st.tuples(st.sampled_from(ANALYTIC), inner).map(lambda t: f"{t[0]}({t[1]})"),
        inner.map(lambda a: f"-{a}"),
    )


small_formulas = st.recursive(leaves, _extend, max_leaves=12)
# Hypothesis favours tiny trees: combine three of them so that most examples are sizeable.
formulas = st.tuples(small_formulas, small_formulas, small_formulas, st.sampled_from("+-*/"),
                     st.sampled_from("+-*/"), st.sampled_from(ANALYTIC)).map(
    lambda t: f"{t[5]}({t[0]}) {t[3]} ({t[1]}) {t[4]} ({t[2]})")


@settings(max_examples=80, deadline=None)
@given(formula=formulas)
def test_symbolic_derivatives_match_complex_step(formula):
    """First derivatives of S and of Su, Sv (hence all second derivatives)
    against the complex step f'(x) = Im f(x + ih) / h, exact to rounding."""
    g = Graph()
    S = parse_expression(formula, g, {"u": g.var("u"), "v": g.var("v")})
    Su, Sv = g.diff(S, "u"), g.diff(S, "v")
    second = [g.diff(Su, "u"), g.diff(Su, "v"), g.diff(Sv, "v")]
    real = Program([S, Su, Sv, *second])
    complex_ = Program([S, Su, Sv])
    u, v = np.linspace(0.15, 0.85, 8), np.linspace(0.8, 0.2, 8)
    h = 1e-40
    values = [np.broadcast_to(x, u.shape) for x in real(u, v)]
    along_u = [np.broadcast_to(x, u.shape) for x in complex_(u + 1j * h, v + 0j)]
    along_v = [np.broadcast_to(x, u.shape) for x in complex_(u + 0j, v + 1j * h)]
    expected = [along_u[0].imag / h, along_v[0].imag / h,
                along_u[1].imag / h, along_v[1].imag / h, along_v[2].imag / h]
    for got, want in zip(values[1:], expected):
        ok = np.isfinite(got) & np.isfinite(want) & np.isfinite(values[0]) & (np.abs(want) < 1e8)
        assert_close(got[ok], want[ok], 1e-7, 1e-9 * (1 + np.abs(values[0][ok])))


def test_evaluation_in_chunks_matches_pointwise():
    from csfc_surfaces.expression import CHUNK

    s = ExpressionSurface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)^2) - 15")
    u, v = rng.uniform(0, 1, 2 * CHUNK + 7), rng.uniform(0, 1, 2 * CHUNK + 7)
    batch = s.derivatives(u, v)
    for k in [0, CHUNK - 1, CHUNK, 2 * CHUNK + 6]:
        one = s.derivatives(u[k], v[k])
        for name in ("S", "Su", "Sv", "Suu", "Suv", "Svv"):
            assert_allclose(getattr(batch, name)[k], getattr(one, name), rtol=1e-15)


def test_shapes_and_orders():
    s = ExpressionSurface("u", "v", "u*v")
    assert s.derivatives(0.5, 0.5).S.shape == (3,)
    d = s.derivatives(np.zeros((4, 1)), np.zeros(5), order=1)
    assert d.S.shape == d.Su.shape == d.Sv.shape == (4, 5, 3)
    assert d.Suu is None and d.Svv is None
    d = s.derivatives(np.zeros((4, 1)), np.zeros(5))
    assert d.Suu.shape == d.Suv.shape == d.Svv.shape == (4, 5, 3)
    assert s.derivatives(np.zeros(0), np.zeros(0)).Svv.shape == (0, 3)
    assert_allclose(s.derivatives(0.25, 0.5).Suv, [0, 0, 1])
