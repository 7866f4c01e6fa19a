"""Complete programs: work offset, coolant, smoothing mode, approach, one clearance, home, inch."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from _gcode import parse_gcode, sample_request, toolpath_from, unit_axes
from _jobs import BUMP_JOB
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.model import MoveKind
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job
from csfc_core.stages.approach import add_approaches
from csfc_machines.plugin import builtin_kinematics
from csfc_post.gcode import FanucPost, LinuxcncPost
from csfc_post.heidenhain import HeidenhainPost
from csfc_post.sinumerik import SinumerikPost

#: What each dialect must write: (work offset, coolant on, smoothing, home, end) for the defaults.
EXPECTED = {
    LinuxcncPost: ["G54", "G64 P0.00500", "M8", "M9", "G53 G0 Z0", "G53 G0 X0 Y0", "M2"],
    FanucPost: ["G54", "M8", "M9", "G91 G28 Z0", "G28 X0 Y0", "G90", "M30"],
    HeidenhainPost: ["Q339=+1 ;DATUM NUMBER", "CYCL DEF 32.0 TOLERANCE", "CYCL DEF 32.1 T0.00500", "M8", "M9",
                     "L Z+0 R0 FMAX M91", "L X+0 Y+0 R0 FMAX M91", "M30"],
    SinumerikPost: ["G54", "M8", "CYCLE832(0.005,_ORI_FINISH,1)", "CYCLE832(0,_OFF,1)", "M9", "G0 SUPA Z0 D0",
                    "G0 SUPA X0 Y0", "M30"],
}


def blocks(post, **options) -> list[str]:
    lines = post().write(sample_request(builtin_kinematics("xyzac-trt"), **options)).decode().splitlines()
    return [line.split(" ", 1)[1].strip() if post is HeidenhainPost and " " in line else line for line in lines]


@pytest.mark.parametrize("post", list(EXPECTED))
def test_every_dialect_writes_the_setup_and_end_blocks_in_order(post):
    lines = blocks(post)
    positions = [lines.index(word) for word in EXPECTED[post]]
    assert positions == sorted(positions), list(zip(EXPECTED[post], positions))
    # The spindle starts before coolant, and coolant is off before the return home.
    spindle = next(i for i, l in enumerate(lines) if "M3" in l.split())
    assert spindle < lines.index("M8") and lines.index("M9") < positions[-2]


@pytest.mark.parametrize("post", [FanucPost, SinumerikPost])
def test_work_offset_and_coolant_options(post):
    lines = blocks(post, work_offset="G57", coolant="mist")
    assert "G57" in lines and "G54" not in lines and "M7" in lines and "M8" not in lines


def test_heidenhain_preset_follows_the_work_offset_and_fanuc_smoothing_is_an_option():
    assert "Q339=+4 ;DATUM NUMBER" in blocks(HeidenhainPost, work_offset="G57")
    assert "G05.1 Q1" not in blocks(FanucPost)
    lines = blocks(FanucPost, fanuc_smoothing=True)
    assert lines.index("G05.1 Q1") < lines.index("G93") < lines.index("G05.1 Q0") < lines.index("M5")


@pytest.mark.parametrize("post", [FanucPost, HeidenhainPost, SinumerikPost])
def test_inch_programs(post):
    mm = "\n".join(blocks(post))
    inch = "\n".join(blocks(post, units="inch"))
    marker = {FanucPost: "G20", HeidenhainPost: "INCH", SinumerikPost: "G700"}[post]
    assert marker in inch and marker not in mm
    if post is FanucPost:  # the same motion, lengths / 25.4, angles unchanged
        a, b = parse_gcode(mm), parse_gcode(inch)
        assert len(a) == len(b)
        for m, n in zip(a, b):
            for axis, value in m.position.items():
                assert n.position[axis] == pytest.approx(value, abs=2e-3), axis


def test_the_old_post_safe_height_is_refused_naming_the_one_clearance():
    registry = default_registry()
    with pytest.raises(InputError, match=r"^job.toml: post.safe_height: removed: the one clearance is `\[path\] safe_height`"):
        load_job_text(BUMP_JOB + "\n[post]\nsafe_height = 10.0\n", source="job.toml", base_dir=Path("."), registry=registry)


def test_the_program_starts_and_ends_at_the_path_clearance():
    """One clearance: ``[path] safe_height`` is the rapid plane of the path and the program's start height."""
    registry = default_registry()
    job = load_job_text(BUMP_JOB + '\n[path]\nstrategy = "zigzag"\nsafe_height = 7.0\n', source="job.toml",
                        base_dir=Path("."), registry=registry)
    state = run_job(job, registry, until="post", plots=False)
    text = state.outputs.files["job.ngc"].decode()
    start = next(m for m in parse_gcode(text) if m.motion == "G0" and "X" in m.words)
    assert start.position["Z"] == pytest.approx(state.joints[:, 2].max() + 7.0, abs=1e-4)
    plane = float(state.path.info["safe_z_mm"])
    cutting = state.path.kinds == MoveKind.FEED
    assert plane == pytest.approx(float(state.path.points[cutting, 2].max()) + 7.0, abs=0.05)


def entry_path():
    """A rapid above the entry, the plunge onto it, two cutting moves along +X with the axis leaned 10 deg."""
    tips = np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    axes = unit_axes(np.full(4, 10.0), np.full(4, 90.0))
    return toolpath_from(tips, axes, [MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED, MoveKind.FEED])


def test_ramp_approach_descends_at_the_ramp_angle_along_the_cut():
    path = entry_path()
    out, report = add_approaches(path, {"approach": "ramp", "approach_height": 2.0, "ramp_angle": 30.0}, 0.01)
    assert report == {"kind": "ramp", "entries": 1, "points_added": 1}
    assert out.kinds.tolist() == [MoveKind.RAPID, MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED, MoveKind.FEED]
    start, entry, axis = out.tips[1], out.tips[2], path.axes[1]
    ramp = entry - start
    assert (start - entry) @ axis == pytest.approx(2.0)  # h above the entry along the tool axis
    rise = math.degrees(math.asin((start - entry) @ axis / np.linalg.norm(ramp)))
    assert rise == pytest.approx(30.0)
    across = ramp - (ramp @ axis) * axis
    assert across[0] > 0 and abs(across[1]) < 1e-9  # it arrives moving along the cut (+X)
    np.testing.assert_allclose(out.tips[0][:2], start[:2])  # the rapid goes above the ramp's start
    assert out.tips[0][2] == 20.0


def test_arc_approach_is_tangent_to_the_cut_and_plunge_is_unchanged():
    path = entry_path()
    out, report = add_approaches(path, {"approach": "arc", "approach_height": 2.0}, 0.001)
    n = report["points_added"]
    arc = np.vstack([out.tips[1 : 1 + n], out.tips[1 + n]])
    axis = path.axes[1]
    f = np.array([1.0, 0.0, 0.0]) - axis[0] * axis
    f /= np.linalg.norm(f)
    centre = arc[-1] + 2.0 * axis
    np.testing.assert_allclose(np.linalg.norm(arc - centre, axis=1), 2.0, atol=1e-12)
    last = arc[-1] - arc[-2]
    assert math.degrees(math.acos(last @ f / np.linalg.norm(last))) < 360 / (4 * n) + 1e-9  # tangent at the entry
    sagitta = 2.0 * (1 - math.cos(math.pi / 4 / n))  # n chords over the quarter turn
    assert sagitta <= 0.001 + 1e-12
    same, rep = add_approaches(path, {"approach": "plunge"}, 0.01)
    assert rep["points_added"] == 0 and same is path
