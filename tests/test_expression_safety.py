"""Expression surfaces: only the allow-listed syntax runs, everything else is a clear InputError."""

import re
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

import csfc_surfaces._symbolic
import csfc_surfaces.expression
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext
from csfc_core.contracts.region import Region
from csfc_core.stages.surface_check import check_surface
from csfc_surfaces.expression import MAX_LENGTH, ExpressionSurfaceLoader

CONTEXT = LoadContext(source="job.toml", base_dir=Path("."))


def load(**options):
    table = {"x": "u", "y": "v", "z": "0", **options}
    return ExpressionSurfaceLoader().load(table, CONTEXT)


def rejected(z, key="z"):
    """Load a surface whose ``key`` formula is ``z``; return the error (fast)."""
    start = time.perf_counter()
    with pytest.raises(InputError) as info:
        load(**{key: z})
    assert time.perf_counter() - start < 1.0
    err = info.value
    assert err.source == "job.toml" and err.field == f"surface.{key}"
    assert str(err).startswith(f"job.toml: surface.{key}: ")
    return err.reason


REJECTED = [  # formula, words the reason must contain (including where)
    ("__import__('os').system('x')", ["attribute access", "'.system'", "column 18"]),
    ("__import__('os')", ["unknown function '__import__'", "column 1"]),
    ("u.real", ["attribute access", "'.real'", "column 3"]),
    ("(sin(u)).imag + 1", ["attribute access", "column 10"]),
    ("u + v[0]", ["subscripts", "column 6"]),
    ("(lambda: u)()", ["lambdas", "column 2"]),
    ("(lambda: u)", ["lambdas"]),
    ("sum(u for u in [1, 2])", ["unknown function 'sum'"]),
    ("[u for u in v]", ["comprehensions", "column 1"]),
    ("u + {u: 1 for u in v}", ["comprehensions", "column 5"]),
    ("u < v", ["comparisons", "column 1"]),
    ("u and v", ["'and'/'or'"]),
    ("not u", ["operator 'not'"]),
    ("~u", ["operator '~'"]),
    ("u % 2", ["operator '%'", "column 3"]),
    ("u // 2", ["operator '//'", "column 3"]),
    ("u @ v", ["operator '@'"]),
    ("u << 2", ["operator '<<'"]),
    ("u | v", ["operator '|'"]),
    ("u & v", ["operator '&'"]),
    ("f'{u}'", ["f-strings", "column 1"]),
    ("'u'", ["strings"]),
    ("b'u'", ["bytes"]),
    ("1j*u", ["complex numbers", "column 1"]),
    ("True + u", ["True/False"]),
    ("None", ["None"]),
    ("u if v else 1", ["'if'/'else'"]),
    ("(w := u)", ["':='"]),
    ("[u, v]", ["lists"]),
    ("(u, v)", ["tuples"]),
    ("w + u", ["unknown name 'w'", "column 1", "u, v, pi, e"]),
    ("u^2 + w", ["unknown name 'w'", "column 7"]),  # columns count the user's '^', not '**'
    ("sin", ["'sin'", "is a function"]),
    ("u(1)", ["'u'", "not a function"]),
    ("os.system('x')", ["attribute access"]),
    ("exec('1')", ["unknown function 'exec'"]),
    ("eval('u')", ["unknown function 'eval'"]),
    ("globals()", ["unknown function 'globals'"]),
    ("sin(x=u)", ["keyword arguments", "column 7"]),
    ("sin(**{'x': u})", ["keyword arguments"]),
    ("sin(*[u])", ["starred arguments", "column 5"]),
    ("sin()", ["sin() takes 1 argument, got 0"]),
    ("sin(u, v)", ["sin() takes 1 argument, got 2"]),
    ("atan2(u)", ["atan2() takes 2 arguments, got 1"]),
    ("atan2(u, v, 1)", ["atan2() takes 2 arguments, got 3"]),
    ("u +* v", ["not a valid formula", "column 4"]),
    ("(u + v", ["not a valid formula", "never closed"]),
    ("u = 1", ["not a valid formula"]),
    ("import os", ["not a valid formula"]),
    ("u\x00", ["not a valid formula"]),
    ("π*u", ["unknown name 'π'"]),
    ("9" * 400, ["number too large", "column 1"]),
    ("1e400 * u", ["number too large"]),
    ("", ["is empty"]),
    ("   ", ["is empty"]),
    ("u+" * 2001 + "u", ["too long", f"at most {MAX_LENGTH}"]),
    ("u+" * 1500 + "u", ["too large"]),
    ("sin(" * 120 + "u" + ")" * 120, ["nests too deeply"]),
    ("-" * 3000 + "u", ["nests too deeply"]),
    ("(" * 300 + "u" + ")" * 300, ["not a valid formula", "too many nested parentheses"]),
]


@pytest.mark.parametrize("formula, words", REJECTED, ids=[f"{k}:{f[:25]}" for k, (f, _) in enumerate(REJECTED)])
def test_rejected_quickly_with_a_clear_reason(formula, words):
    reason = rejected(formula)
    for word in words:
        assert word in reason


@pytest.mark.parametrize("key", ["x", "y", "z"])
def test_the_error_names_the_coordinate(key):
    assert "unknown name 'q'" in rejected("q", key=key)


def test_nothing_runs(tmp_path):
    marker = tmp_path / "pwned"
    for formula in [f"__import__('os').system('touch {marker}')", f"open('{marker}', 'w')",
                    "().__class__.__base__.__subclasses__()", "[c for c in ().__class__.__mro__]"]:
        rejected(formula)
    assert not marker.exists()


def test_multiline_positions():
    assert "line 1, column 4" in rejected("u +\n  w")  # a newline ends the formula
    assert "line 2, column 1" in rejected("\nw")
    assert "column 5" in rejected("    w")  # leading blanks are allowed and counted


def test_no_eval_exec_or_compile_in_the_implementation():
    for module in (csfc_surfaces.expression, csfc_surfaces._symbolic):
        source = Path(module.__file__).read_text()
        assert not re.search(r"\b(eval|exec|compile)\s*\(", source)


def test_non_strings():
    for value in (3, 2.5, None, ["u"], True):
        with pytest.raises(InputError, match="must be a string"):
            csfc_surfaces.expression.parse_expression(value, csfc_surfaces._symbolic.Graph(), {})
    with pytest.raises(InputError) as info:
        load(x=3)
    assert str(info.value) == "job.toml: surface.x: must be a string, got 3"


def test_huge_powers_are_float_inf_not_big_integers():
    for formula in ["9**9**9", "9^9^9", "(u + 9)**9**9**9", "10**10**10 * (u + 1)"]:
        start = time.perf_counter()
        s = load(z=formula)
        z = s.point(np.linspace(0, 1, 5), 0.5)[:, 2]
        assert np.all(np.isinf(z))
        with pytest.raises(InputError, match=r"surface: is not finite \(z = inf\) at u=0, v=0 \(and \d+ other"):
            check_surface(s, None, source="job.toml")
        assert time.perf_counter() - start < 1.0


# ------------------------------------------------------------ what is allowed
FUNCTION_CASES = {  # formula in u, numpy reference, sample range of u
    "sin(u)": (np.sin, (-3, 3)), "cos(u)": (np.cos, (-3, 3)), "tan(u)": (np.tan, (-1.5, 1.5)),
    "asin(u)": (np.arcsin, (-1, 1)), "acos(u)": (np.arccos, (-1, 1)), "atan(u)": (np.arctan, (-9, 9)),
    "atan2(u, 0.5 - u)": (lambda u: np.arctan2(u, 0.5 - u), (-3, 3)),
    "sinh(u)": (np.sinh, (-3, 3)), "cosh(u)": (np.cosh, (-3, 3)), "tanh(u)": (np.tanh, (-3, 3)),
    "exp(u)": (np.exp, (-3, 3)), "log(u)": (np.log, (0.01, 9)), "sqrt(u)": (np.sqrt, (0, 9)),
    "abs(u)": (np.abs, (-3, 3)),
}


@pytest.mark.parametrize("formula", FUNCTION_CASES)
def test_each_function_matches_numpy(formula):
    reference, (lo, hi) = FUNCTION_CASES[formula]
    u = np.linspace(lo, hi, 41)
    assert_allclose(load(z=formula, u=[lo, hi]).point(u, 0.0)[:, 2], reference(u), rtol=1e-15)


def test_operators_constants_and_caret():
    u, v = np.linspace(0.1, 2, 7), np.linspace(-1, 1, 7)

    def z(formula):
        return load(z=formula, u=[0.1, 2], v=[-1, 1]).point(u, v)[:, 2]

    assert_allclose(z("u^2 + 1"), u**2 + 1)  # '^' binds like '**', not like Python's xor
    assert_allclose(z("u^2 + 1"), z("u**2 + 1"), rtol=0)
    assert_allclose(z("2^3^u"), 2.0 ** (3.0**u))  # right-associative
    assert_allclose(z("-u^2"), -(u**2))
    assert_allclose(z("u^-1"), 1 / u)
    assert_allclose(z("1/2 + 0*u"), 0.5)  # true division
    assert_allclose(z("pi*u + e*v"), np.pi * u + np.e * v)
    assert_allclose(z("+u - -v"), u + v)
    assert_allclose(z("(u - v) * (u + v) / 4"), (u - v) * (u + v) / 4)
    assert_allclose(z("1_000 * u + 0x10"), 1000 * u + 16)
    assert_allclose(z("  u  "), u)


def test_loader_options():
    loader = ExpressionSurfaceLoader()
    assert loader.name == "expression" and loader.description
    assert loader.options.names() == ["x", "y", "z", "u", "v", "flip_normal"]
    s = load(u=[-1, 2])
    assert s.domain == ((-1.0, 2.0), (0.0, 1.0))
    assert load(kind="expression").domain == ((0.0, 1.0), (0.0, 1.0))
    for options, field, words in [
        ({"u": [1, 1]}, "surface.u", "lo < hi, got [1, 1]"),
        ({"v": [2, -1]}, "surface.v", "lo < hi"),
        ({"v": [0, 1, 2]}, "surface.v", "must have 2 items"),
        ({"flip_normal": "yes"}, "surface.flip_normal", "true or false"),
        ({"zz": "u"}, "surface.zz", "did you mean 'z'"),
    ]:
        with pytest.raises(InputError) as info:
            load(**options)
        assert info.value.field == field and words in info.value.reason
    with pytest.raises(InputError, match="surface.y: is required"):
        loader.load({"x": "u", "z": "0"}, CONTEXT)


def test_flip_normal_runs_v_backwards():
    plain = load(z="u*u + sin(v)", v=[-1, 2])
    flipped = load(z="u*u + sin(v)", v=[-1, 2], flip_normal=True)
    u, v = np.linspace(0, 1, 9), np.linspace(-1, 2, 9)
    assert_allclose(flipped.point(u, v), plain.point(u, 1 - v))
    assert_allclose(flipped.normal(u, v), -plain.normal(u, 1 - v), atol=1e-15)
    k_plain, k_flipped = plain.principal_curvatures(u, 1 - v)[:2], flipped.principal_curvatures(u, v)[:2]
    assert_allclose(k_flipped[0], -k_plain[1], atol=1e-14)
    assert_allclose(k_flipped[1], -k_plain[0], atol=1e-14)


# ------------------------------------------------------------ surface check
def test_check_accepts_regular_surfaces():
    check_surface(load(z="10*exp(-40*(2*u - 0.5 - v)^2) - 15"), None, source="job.toml")
    check_surface(load(x="u", y="u", z="v"), None, source="job.toml")  # the plane x = y is regular


def test_check_finds_a_vanishing_normal():
    with pytest.raises(InputError) as info:
        check_surface(load(x="(u - 0.5)^2"), None, source="job.toml")  # Su = 0 along u = 0.5
    assert str(info.value) == (
        "job.toml: surface: normal vanishes (Su x Sv = 0) at u=0.5, v=0 (and 128 other samples)")
    with pytest.raises(InputError, match=r"normal vanishes .* at u=0, v=0 \(and 128 other"):
        check_surface(load(x="u*cos(v)", y="u*sin(v)", z="u", v=[0, 6]), None, source="job.toml")  # cone apex
    with pytest.raises(InputError, match=r"normal vanishes .* at u=0, v=0 \(and \d+ other"):
        check_surface(load(x="u + v", y="u + v", z="u + v"), None, source="job.toml")  # a line, not a surface


def test_check_finds_non_finite_values():
    with pytest.raises(InputError) as info:
        check_surface(load(z="log(u - 0.5)"), None, source="job.toml")
    assert re.fullmatch(r"job.toml: surface: is not finite \(z = nan\) at u=0, v=0 \(and \d+ other samples\)",
                        str(info.value))
    with pytest.raises(InputError, match=r"has non-finite derivatives .* at u=0, v=0"):
        check_surface(load(z="sqrt(u)"), None, source="job.toml")  # vertical tangent at u = 0


def test_check_only_looks_inside_the_region():
    pole = load(z="1/((u - 0.5)^2 + (v - 0.5)^2)")
    with pytest.raises(InputError, match=r"z = inf\) at u=0.5, v=0.5$"):
        check_surface(pole, None, source="job.toml")
    around_pole = Region([[0, 0], [1, 0], [1, 1], [0, 1]], holes=[[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]])
    check_surface(pole, around_pole, source="job.toml")
    # A singular corner of a hole is found too (no grid sample lands on it).
    edge = load(z="sqrt(abs(u - 0.6) + abs(v - 0.6))")
    with pytest.raises(InputError, match=r"non-finite derivatives .* at u=0.6, v=0.6$"):
        check_surface(edge, around_pole, source="job.toml")
