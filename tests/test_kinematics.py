"""Machine models: IK/FK round trips, LinuxCNC formulas, branches, singular pose, unwinding, limits."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext
from csfc_core.contracts.job import load_job_text, section_default
from csfc_core.contracts.model import Machine, RotaryAxis
from csfc_core.contracts.registry import Registry
from _jobs import BASE_JOB
from csfc_core.stages.kinematic_error import kinematic_error
from csfc_machines.kinematics import CHAINS, kinematics_for
from csfc_machines.machine_file import TurningAxis, load_machine_file, machine_from_table
from csfc_machines.plugin import BUILTIN_MACHINES, builtin_kinematics

BUILTINS = sorted(BUILTIN_MACHINES)


def unit(polar_deg, azimuth_deg):
    p, a = np.radians(polar_deg), np.radians(azimuth_deg)
    return np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], axis=-1)


def unlimited(kin):
    """The same chain without rotary or travel limits (reaches the whole sphere, any windup)."""
    m = kin.machine
    axes = tuple(replace(r, limits_deg=None, turns=math.inf) for r in m.rotary)
    return kinematics_for(replace(m, rotary=axes, linear_limits_mm={}))


def free_turns(kin):
    """The same machine (limits and travel kept) with its continuous axes free to wind."""
    axes = tuple(replace(r, turns=math.inf) if r.limits_deg is None else r for r in kin.machine.rotary)
    return kinematics_for(replace(kin.machine, rotary=axes))


def with_geometry(kin, pivot, offsets):
    return kinematics_for(replace(kin.machine, pivot_mm=tuple(pivot), offsets_mm={**kin.machine.offsets_mm, **offsets}))


poses = st.lists(
    st.tuples(
        st.floats(-200, 200), st.floats(-200, 200), st.floats(-100, 100),
        st.floats(0.0, 85.0), st.floats(-360.0, 360.0),
    ),
    min_size=1,
    max_size=40,
)


def split(rows):
    a = np.array(rows, dtype=float)
    return a[:, :3], unit(a[:, 3], a[:, 4])


# ------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", BUILTINS)
@settings(max_examples=60, deadline=None)
@given(rows=poses)
def test_round_trip_builtin_machines(name, rows):
    # Unrelated random poses wind a continuous axis at random: its turns are not what is tested here.
    kin = free_turns(builtin_kinematics(name, tool_length=40.0))
    tips, axes = split(rows)
    joints = kin.inverse(tips, axes)
    t, k = kin.forward(joints)
    np.testing.assert_allclose(t, tips, atol=1e-9, rtol=0)
    np.testing.assert_allclose(k, axes, atol=1e-9, rtol=0)


@pytest.mark.parametrize("name", BUILTINS)
@settings(max_examples=40, deadline=None)
@given(
    rows=st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-100, 100),
                            st.floats(0.0, 180.0), st.floats(-180.0, 180.0)), min_size=1, max_size=30),
    geometry=st.tuples(*[st.floats(-80, 80)] * 6),
)
def test_round_trip_whole_sphere_with_offsets(name, rows, geometry):
    kin = unlimited(builtin_kinematics(name))
    keys = kin.offset_keys
    kin = with_geometry(kin, geometry[:3], {k: abs(v) if k == "pivot_length" else v for k, v in zip(keys, geometry[3:])})
    tips, axes = split(rows)
    joints = kin.inverse(tips, axes)
    t, k = kin.forward(joints)
    np.testing.assert_allclose(t, tips, atol=1e-9, rtol=0)
    np.testing.assert_allclose(k, axes, atol=1e-9, rtol=0)
    # FK o IK o FK is FK: the joints found are a genuine solution.
    t2, k2 = kin.forward(kin.inverse(t, k))
    np.testing.assert_allclose(t2, t, atol=1e-9, rtol=0)


# ------------------------------------------------------- published formulas
def test_xyzac_matches_linuxcnc_trt_formula():
    kin = with_geometry(unlimited(builtin_kinematics("xyzac-trt")), (12.0, -7.0, 30.0), {"dy": 4.0, "dz": -9.0})
    rng = np.random.default_rng(1)
    P = rng.uniform(-50, 50, (200, 3))
    K = unit(rng.uniform(0, 80, 200), rng.uniform(-180, 180, 200))
    J = kin.inverse(P, K)
    a, c = np.radians(J[:, 3]), np.radians(J[:, 4])
    xr, yr, zr = 12.0, -7.0, 30.0
    dy, dz = 4.0, -9.0
    Dx, Dy, Dz = P[:, 0] - xr, P[:, 1] - yr, P[:, 2] - zr
    sa, ca, sc, cc = np.sin(a), np.cos(a), np.sin(c), np.cos(c)
    Jx = cc * Dx - sc * Dy + xr
    Jy = sc * ca * Dx + cc * ca * Dy - sa * Dz - ca * dy + sa * dz + dy + yr
    Jz = sc * sa * Dx + cc * sa * Dy + ca * Dz - sa * dy - ca * dz + dz + zr
    np.testing.assert_allclose(J[:, :3], np.stack([Jx, Jy, Jz], 1), atol=1e-9)
    np.testing.assert_allclose(K, np.stack([sc * sa, cc * sa, ca], 1), atol=1e-12)


def test_xyzbc_matches_linuxcnc_trt_formula():
    kin = with_geometry(unlimited(builtin_kinematics("xyzbc-trt")), (-5.0, 8.0, 20.0), {"dx": 6.0, "dz": 11.0})
    rng = np.random.default_rng(2)
    P = rng.uniform(-50, 50, (200, 3))
    K = unit(rng.uniform(0, 80, 200), rng.uniform(-180, 180, 200))
    J = kin.inverse(P, K)
    b, c = np.radians(J[:, 3]), np.radians(J[:, 4])
    xr, yr, zr, dx, dz = -5.0, 8.0, 20.0, 6.0, 11.0
    Dx, Dy, Dz = P[:, 0] - xr, P[:, 1] - yr, P[:, 2] - zr
    sb, cb, sc, cc = np.sin(b), np.cos(b), np.sin(c), np.cos(c)
    dpx = -cb * dx - sb * dz + dx
    dpz = sb * dx - cb * dz + dz
    Jx = cc * cb * Dx - sc * cb * Dy + sb * Dz + dpx + xr
    Jy = sc * Dx + cc * Dy + yr
    Jz = -cc * sb * Dx + sc * sb * Dy + cb * Dz + dpz + zr
    np.testing.assert_allclose(J[:, :3], np.stack([Jx, Jy, Jz], 1), atol=1e-9)
    np.testing.assert_allclose(K, np.stack([-cc * sb, sc * sb, cb], 1), atol=1e-12)


def test_maho_chain_with_reversed_senses_is_linuxcnc_xyzab_tdr():
    """xyzab-tdr (d_t = 0) is the assumed MAHO chain with sense -1 and p' = p + d, d' = -d."""
    xr, yr, zr, dx, dz = 3.0, -4.0, 15.0, 7.0, -12.0
    base = unlimited(builtin_kinematics("maho600e")).machine
    rotary = tuple(TurningAxis(r.letter, r.about, r.carrier, None, -1) for r in base.rotary)
    kin = kinematics_for(replace(base, rotary=rotary, pivot_mm=(xr + dx, yr, zr + dz), offsets_mm={"dx": -dx, "dz": -dz}))
    rng = np.random.default_rng(3)
    P = rng.uniform(-50, 50, (200, 3))
    K = unit(rng.uniform(0, 80, 200), rng.uniform(-180, 180, 200))
    J = kin.inverse(P, K)
    a, b = np.radians(J[:, 3]), np.radians(J[:, 4])
    q = np.stack([P[:, 0] - xr - dx, P[:, 1] - yr, P[:, 2] - zr - dz], 1)
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    Jx = cb * q[:, 0] + sa * sb * q[:, 1] - ca * sb * q[:, 2] + cb * dx - sb * dz + xr
    Jy = ca * q[:, 1] + sa * q[:, 2] + yr
    Jz = sb * q[:, 0] - sa * cb * q[:, 1] + ca * cb * q[:, 2] + sb * dx + cb * dz + zr
    np.testing.assert_allclose(J[:, :3], np.stack([Jx, Jy, Jz], 1), atol=1e-9)
    np.testing.assert_allclose(K, np.stack([sb, -sa * cb, ca * cb], 1), atol=1e-12)


def test_head_table_matches_formula():
    kin = with_geometry(unlimited(builtin_kinematics("head-table-bc", tool_length=30.0)), (5.0, -3.0, 0.0), {"pivot_length": 120.0})
    rng = np.random.default_rng(4)
    P = rng.uniform(-50, 50, (100, 3))
    K = unit(rng.uniform(0, 80, 100), rng.uniform(-180, 180, 100))
    J = kin.inverse(P, K)
    b, c = np.radians(J[:, 3]), np.radians(J[:, 4])
    np.testing.assert_allclose(K, np.stack([np.cos(c) * np.sin(b), -np.sin(c) * np.sin(b), np.cos(b)], 1), atol=1e-12)
    O = np.array([5.0, -3.0, 0.0])
    d = P - O
    turned = np.stack([np.cos(c) * d[:, 0] - np.sin(c) * d[:, 1], np.sin(c) * d[:, 0] + np.cos(c) * d[:, 1], d[:, 2]], 1)
    t = np.stack([np.sin(b), 0 * b, np.cos(b)], 1)
    np.testing.assert_allclose(J[:, :3], turned + O + 150.0 * (t - [0, 0, 1]), atol=1e-9)


# ------------------------------------------------ continuity and branches
@pytest.mark.parametrize("name", ["xyzac-trt", "xyzbc-trt", "head-table-bc"])
@pytest.mark.parametrize("start", [-20.0, -20.5])  # through the vertical exactly, or between two samples
@pytest.mark.parametrize("azimuth", [0.0, 37.0, 135.0])
def test_no_spin_across_the_singular_pose(name, start, azimuth):
    kin = builtin_kinematics(name)
    polar = np.arange(start, 20.01, 0.5)
    K = unit(np.abs(polar), np.where(polar < 0, azimuth + 180.0, azimuth))  # a straight sweep over the pole
    J = kin.inverse(np.zeros_like(K), K)
    steps = np.abs(np.diff(J[:, 3:], axis=0))
    assert steps.max() <= 0.5 + 1e-9, steps.max()  # no C jump: only the tilt moves, by the sweep step
    np.testing.assert_allclose(kin.forward(J)[1], K, atol=1e-12)


def test_singular_pose_keeps_previous_primary_angle():
    kin = builtin_kinematics("xyzac-trt")
    K = np.vstack([unit(10.0, 30.0), [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], unit(10.0, 60.0)])
    J = kin.inverse(np.zeros_like(K), K)
    c = J[:, 4]
    assert c[1] == pytest.approx(c[0]) and c[2] == pytest.approx(c[0])
    # Turning at the pole by 30 degrees of azimuth costs exactly 30 degrees of C, once.
    assert abs(c[3] - c[0]) == pytest.approx(30.0)


def test_branch_follows_previous_pose():
    kin = builtin_kinematics("xyzac-trt")
    K = unit(np.full(5, 25.0), np.linspace(10, 20, 5))
    plus = kin.inverse(np.zeros_like(K), K)
    minus = kin.inverse(np.zeros_like(K), K, previous=np.array([0, 0, 0, -25.0, plus[0, 4] + 180.0]))
    assert (plus[:, 3] > 0).all() and (minus[:, 3] < 0).all()
    np.testing.assert_allclose(minus[:, 4], plus[:, 4] + 180.0, atol=1e-9)
    np.testing.assert_allclose(kin.forward(minus)[1], K, atol=1e-12)


def test_tilt_limits_choose_the_other_branch():
    kin = builtin_kinematics("xyzac-trt")
    m = kin.machine
    only_negative = tuple(replace(r, limits_deg=(-100.0, 5.0)) if r.letter == "A" else r for r in m.rotary)
    kin = kinematics_for(replace(m, rotary=only_negative))
    K = unit(np.linspace(10, 40, 7), np.full(7, 50.0))
    J = kin.inverse(np.zeros_like(K), K)
    assert (J[:, 3] < 0).all()
    np.testing.assert_allclose(kin.forward(J)[1], K, atol=1e-12)


def test_limits_force_c_turn_at_pole_instead_of_negative_tilt():
    """A sweep over the pole would tilt A negative; with A >= -5 the C axis turns at the pole instead."""
    kin = builtin_kinematics("xyzac-trt")
    m = kin.machine
    axes = tuple(replace(r, limits_deg=(-5.0, 95.0)) if r.letter == "A" else r for r in m.rotary)
    kin = kinematics_for(replace(m, rotary=axes))
    polar = np.arange(-20.0, 20.01, 1.0)
    K = unit(np.abs(polar), np.where(polar < 0, 180.0, 0.0))
    J = kin.inverse(np.zeros_like(K), K)
    assert J[:, 3].min() >= -1e-9
    np.testing.assert_allclose(kin.forward(J)[1], K, atol=1e-12)


# -------------------------------------------------------------- unwinding
def test_c_unwinds_across_360():
    """A path crossing C = 359 -> 1 moves +2 degrees, not -358."""
    kin = builtin_kinematics("xyzac-trt")
    c_wanted = np.array([357.0, 359.0, 1.0, 3.0])
    K = np.stack([np.sin(np.radians(c_wanted)) * np.sin(np.radians(30)), np.cos(np.radians(c_wanted)) * np.sin(np.radians(30)),
                  np.full(4, np.cos(np.radians(30)))], 1)
    J = kin.inverse(np.zeros_like(K), K, previous=np.array([0, 0, 0, 30.0, 355.0]))
    np.testing.assert_allclose(J[:, 4], [357.0, 359.0, 361.0, 363.0], atol=1e-9)
    np.testing.assert_allclose(np.diff(J[:, 4]), 2.0, atol=1e-9)


def test_many_turns_unwind_continuously_and_limits_shift_or_fail():
    base = builtin_kinematics("xyzac-trt").machine  # its C may wind one turn: this path needs three
    kin = kinematics_for(replace(base, rotary=tuple(replace(r, turns=3.0) for r in base.rotary)))
    c = np.arange(0.0, 3 * 360.0, 10.0)
    K = unit(np.full(len(c), 20.0), 90.0 - c)  # C = atan2(Kx, Ky) grows by 10 degrees per point
    J = kin.inverse(np.zeros_like(K), K)
    np.testing.assert_allclose(np.diff(J[:, 4]), 10.0, atol=1e-9)  # three whole turns, no rewind
    m = kin.machine
    limited = tuple(replace(r, limits_deg=(-400.0, 400.0)) if r.letter == "C" else r for r in m.rotary)
    kin2 = kinematics_for(replace(m, rotary=limited))
    with pytest.raises(InputError, match=r"point \d+: C = .* outside the C-axis limits \[-400, 400\] deg"):
        kin2.inverse(np.zeros_like(K), K)
    # One turn fits after a shift of the whole path by -360 degrees.
    K1 = K[(c >= 400) & (c <= 700)]
    J1 = kin2.inverse(np.zeros_like(K1), K1)
    assert J1[:, 4].min() >= -400 and J1[:, 4].max() <= 400
    np.testing.assert_allclose(kin2.forward(J1)[1], K1, atol=1e-12)


# ---------------------------------------------------------------- errors
def test_unreachable_pose_names_point_and_limit():
    kin = builtin_kinematics("xyzac-trt")  # A in [-90, 90]: the lower hemisphere is out of reach
    K = unit(np.array([10.0, 20.0, 120.0, 30.0]), np.zeros(4))
    with pytest.raises(InputError) as info:
        kin.inverse(np.zeros_like(K), K)
    message = str(info.value)
    assert message.startswith("machine: point 2: A = ") and "[-90, 90] deg" in message and "other branch" in message


def test_travel_limit_names_point_and_axis():
    kin = builtin_kinematics("xyzac-trt")
    tips = np.array([[0.0, 0.0, 0.0], [1500.0, 0.0, 0.0]])
    with pytest.raises(InputError, match=r"point 1: X = 1500.000 mm is outside the X travel \[-400, 400\] mm"):
        kin.inverse(tips, np.array([[0.0, 0.0, 1.0]] * 2))


def test_bad_axis_is_an_input_error():
    kin = builtin_kinematics("xyzac-trt")
    with pytest.raises(InputError, match="point 1"):
        kin.inverse(np.zeros((2, 3)), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]))


# ------------------------------------------------------- kinematic error
def test_kinematic_error_matches_sagitta_formula():
    """A turn of the tilt axis by dθ about an axis at distance ρ sags by ρ (1 - cos(dθ/2)) (§5.3)."""
    kin = unlimited(builtin_kinematics("xyzac-trt"))
    rho = 50.0
    for name_deg in (1.0, 5.0, 10.0):
        K = unit(np.array([0.0, name_deg]), np.array([90.0, 90.0]))
        J = kin.inverse(np.array([[0.0, 0.0, rho]] * 2), K)
        err = kinematic_error(kin, J[:1], J[1:], samples=63)[0]
        assert err == pytest.approx(rho * (1 - math.cos(math.radians(name_deg) / 2)), rel=1e-3)


def test_kinematic_error_zero_for_translation_and_scales_quadratically():
    kin = builtin_kinematics("maho600e")
    tips = np.array([[0.0, 0.0, 0.0], [10.0, 5.0, 1.0]])
    J = kin.inverse(tips, unit(np.array([20.0, 20.0]), np.array([40.0, 40.0])))
    assert kinematic_error(kin, J[:1], J[1:])[0] < 1e-12
    # Halving the rotary step quarters the deviation (sagitta ~ ρ dθ² / 8).
    base = np.array([[30.0, -20.0, 10.0]])
    K = unit(np.array([0.0, 8.0, 4.0]), np.array([0.0, 0.0, 0.0]))
    J = kin.inverse(np.repeat(base, 3, 0), K)
    e_full = kinematic_error(kin, J[:1], J[1:2], samples=63)[0]
    e_half = kinematic_error(kin, J[:1], J[2:3], samples=63)[0]
    assert e_half == pytest.approx(e_full / 4, rel=0.02)


# ------------------------------------------------------ files and plugins
def test_every_builtin_machine_file_loads_and_matches_its_chain():
    for name, cls in BUILTIN_MACHINES.items():
        m = load_machine_file(cls.machine_file)
        kin = kinematics_for(m)
        assert m.name == name and type(kin) is CHAINS[m.chain]
        assert [r.letter for r in m.rotary] == sorted(r.letter for r in m.rotary)
    assert "not published" in BUILTIN_MACHINES["maho600e"].description
    assert section_default("machine", "model") in BUILTIN_MACHINES  # the job's default machine is built in


#: Travel, velocity and acceleration of every axis: required in every machine file.
AXIS_LIMITS = {
    "travel": {"X": [-500.0, 500.0], "Y": [-400.0, 400.0], "Z": [-400.0, 300.0]},
    "velocity": {"X": 20000.0, "Y": 20000.0, "Z": 15000.0, "A": 5400.0, "C": 9000.0},
    "acceleration": {"X": 3000.0, "Y": 3000.0, "Z": 2500.0, "A": 1800.0, "C": 3600.0},
}
LIMITS_TOML = (
    '[travel]\nX = [-500.0, 500.0]\nY = [-400.0, 400.0]\nZ = [-400.0, 300.0]\n'
    '[velocity]\nX = 20000.0\nY = 20000.0\nZ = 15000.0\nB = 5400.0\nC = 9000.0\n'
    '[acceleration]\nX = 3000.0\nY = 3000.0\nZ = 2500.0\nB = 1800.0\nC = 3600.0\n'
)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"chain": "xyzzy"}, "chain: must be one of"),
        ({"rotary": [{"letter": "A", "about": "Y"}, {"letter": "C", "about": "Z"}]}, "rotary[0].about: A turns about X"),
        ({"rotary": [{"letter": "B", "about": "Y"}, {"letter": "C", "about": "Z"}]}, "rotary[0].letter: chain xyzac-trt has"),
        ({"rotary": [{"letter": "A", "about": "X", "limits": [5, -5]}, {"letter": "C", "about": "Z"}]}, "rotary[0].limits"),
        ({"offsets": {"dq": 1.0}}, "offsets.dq: unknown key"),
        ({"travel": {"X": [1.0, -1.0], "Y": [-1.0, 1.0], "Z": [-1.0, 1.0]}}, "travel.X"),
        ({"travel": {"X": [-1.0, 1.0], "Y": [-1.0, 1.0]}}, "travel.Z: is required"),
        ({"velocity": {"X": 1.0, "Y": 1.0, "Z": 1.0, "A": 1.0}}, "velocity.C: is required"),
        ({"velocity": {**AXIS_LIMITS["velocity"], "B": 1.0}}, "velocity.B: unknown key"),
        ({"acceleration": {**AXIS_LIMITS["acceleration"], "X": 0.0}}, "acceleration.X: must be > 0"),
        ({"rotary": [{"letter": "A", "about": "X"}, {"letter": "C", "about": "Z", "turns": 0}]}, "rotary[1].turns"),
    ],
)
def test_machine_file_errors_name_the_key(change, message):
    raw = {"name": "m", "chain": "xyzac-trt", "rotary": [{"letter": "A", "about": "X"}, {"letter": "C", "about": "Z"}],
           **AXIS_LIMITS}
    raw.update(change)
    with pytest.raises(InputError) as info:
        machine_from_table(raw, source="my.toml")
    assert str(info.value).startswith("my.toml: ") and message in str(info.value)


def test_job_selects_builtin_and_file_machines(tmp_path):
    registry = Registry.from_entry_points()
    assert {"xyzac-trt", "xyzbc-trt", "maho600e", "head-table-bc", "file"} <= set(registry.names("machine"))
    (tmp_path / "mine.toml").write_text(
        'name = "mine"\nchain = "xyzbc-trt"\ntcp = true\n'
        '[[rotary]]\nletter = "B"\nabout = "Y"\nlimits = [-30.0, 120.0]\n[[rotary]]\nletter = "C"\nabout = "Z"\n'
        + LIMITS_TOML
    )
    base = BASE_JOB
    job = load_job_text(base + '[machine]\nmodel = "file"\nfile = "mine.toml"\ntcp = false\n', source="job.toml",
                        base_dir=tmp_path, registry=registry)
    kin = registry.load("machine", job.plugin_name("machine"))().build(job.plugin_options("machine"), LoadContext("job.toml", tmp_path, "machine"))
    assert kin.machine.name == "mine" and kin.letters == ("B", "C") and kin.machine.tcp is False
    assert kin.limits_rad("B") == pytest.approx((math.radians(-30), math.radians(120)))
    job = load_job_text(base, source="job.toml", base_dir=tmp_path, registry=registry)
    assert job.plugin_name("machine") == "xyzac-trt"  # the documented default


def test_plain_rotary_axis_machines_work_without_sense():
    m = Machine("plain", "xyzbc-trt", (RotaryAxis("B", "Y", "table", None), RotaryAxis("C", "Z", "table", None)), {})
    kin = kinematics_for(m)
    J = kin.inverse(np.array([[1.0, 2.0, 3.0]]), unit(np.array([30.0]), np.array([45.0])))
    np.testing.assert_allclose(kin.forward(J)[0], [[1.0, 2.0, 3.0]], atol=1e-12)
