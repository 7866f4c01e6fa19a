"""The verdict of a verified run: boundary zones, keep-out holes, pass/fail reasons, exit code 3."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _verify_surfaces import Plane, passes, region_box
from csfc_core.contracts.interfaces import VerifyRequest
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region
from csfc_core.stages.verdict import judge, summary, unverified
from csfc_verify.verifier import NBufferVerifier

PLANE = Plane(30.0, 30.0)
BALL = Cutter("ball", 3.0, 3.0)
H = 0.1
#: Ball step-over for h = 0.1: 2 sqrt(2 r h - h^2) = 1.536 mm; passes 1 mm apart keep the tolerance.
STEP = 1.0


def verify(path, region, **options):
    return NBufferVerifier().verify(VerifyRequest(PLANE, region, BALL, path, H, {"spacing": 0.25, **options}))


# ---------------------------------------------------------------- zones
def test_zones_split_the_samples_by_depth_below_the_boundary():
    region = region_box(5.0, 25.0, 5.0, 25.0)  # 20 x 20 mm, cutter radius 3
    rep = verify(passes(np.arange(3.0, 27.5, STEP), 0.0, 30.0), region)
    zones = rep["zones"]
    # Closed forms for a square of side 20: area deeper than d is (20 - 2 d)^2.
    assert zones["inner"]["area_mm2"] == pytest.approx(14.0**2, rel=0.03)
    assert zones["edge"]["area_mm2"] == pytest.approx(20.0**2 - 19.0**2, rel=0.05)
    assert zones["band"]["area_mm2"] == pytest.approx(19.0**2 - 14.0**2, rel=0.03)
    assert sum(z["samples"] for z in zones.values()) == rep["samples"]
    assert rep["judged"]["samples"] == zones["band"]["samples"] + zones["inner"]["samples"]
    for z in zones.values():
        assert z["uncut_samples"] == 0 and z["over_tolerance_samples"] == 0


def test_passes_that_stop_short_leave_the_band_uncut_and_the_inner_zone_clean():
    region = region_box(5.0, 25.0, 5.0, 25.0)
    # Tracks along x end 2 mm inside the region's edges x = 5 and x = 25. Beyond its last tip the
    # ball finishes the surface to within h only sqrt(2 r h - h^2) = 0.77 mm further, so the
    # strip from x = 5 to about 6.2 is left: all of it within one radius of the boundary.
    rep = verify(passes(np.arange(3.0, 27.5, STEP), 7.0, 23.0), region)
    zones = rep["zones"]
    assert zones["inner"]["uncut_samples"] == 0 and zones["inner"]["over_tolerance_samples"] == 0
    missed = zones["band"]["uncut_samples"] + zones["band"]["over_tolerance_samples"]
    assert missed > 0 and zones["edge"]["uncut_samples"] > 0
    verdict = judge(rep, scallop=H, gouge_limit=0.005)
    assert verdict["status"] == "fail"


# ---------------------------------------------------------------- holes
HOLE = [[12.0, 12.0], [18.0, 12.0], [18.0, 18.0], [12.0, 18.0]]


def test_a_path_across_a_keep_out_hole_machines_it():
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[HOLE])
    rep = verify(passes(np.arange(3.0, 27.5, STEP), 0.0, 30.0), region)
    holes = rep["holes"]
    # Samples at least 0.5 mm inside the 6 x 6 hole: a 5 x 5 square at 0.25 mm spacing.
    assert holes["samples"] == pytest.approx(400, rel=0.1)
    assert holes["machined_samples"] == holes["samples"] and holes["machined_fraction"] == pytest.approx(1.0)
    verdict = judge(rep, scallop=H, gouge_limit=0.005)
    assert verdict["status"] == "fail" and any("hole machined" in r for r in verdict["reasons"])


def test_a_path_that_keeps_out_of_the_hole_does_not_machine_it():
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[HOLE])
    # Only passes whose tool stays 3 mm (a radius) clear of the hole in y.
    ys = np.concatenate([np.arange(3.0, 9.0 + 1e-9, STEP), np.arange(21.0, 27.5, STEP)])
    rep = verify(passes(ys, 0.0, 30.0, linked=False), region)
    assert rep["holes"]["machined_samples"] == 0
    assert "hole" not in " ".join(judge(rep, scallop=H, gouge_limit=0.005)["reasons"])


def test_holes_are_not_checked_when_told():
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[HOLE])
    rep = verify(passes(np.arange(3.0, 27.5, STEP), 0.0, 30.0), region, check_holes=False)
    assert "holes" not in rep


# ---------------------------------------------------------------- judge
def clean(**changes):
    report = {
        "judged": {"max_scallop_mm": 0.09, "uncut_samples": 0, "uncut_fraction": 0.0},
        "scallop_limit_mm": 0.11, "edge_margin_mm": 0.5,
        "max_gouge_mm": 0.001, "rapids_through_part": 0, "holes": {"machined_samples": 0},
    }
    for key, value in changes.items():
        if key in report["judged"]:
            report["judged"][key] = value
        elif key == "holes":
            report["holes"]["machined_samples"] = value
        else:
            report[key] = value
    return report


@pytest.mark.parametrize("change, reason", [
    ({"max_scallop_mm": 0.1101}, "max scallop 0.1101 mm over the limit 0.11 mm"),
    ({"uncut_samples": 3, "uncut_fraction": 0.0002}, "3 samples uncut (0.02 %"),
    ({"max_gouge_mm": 0.0051}, "gouge 0.0051 mm deeper than the chord tolerance 0.005 mm"),
    ({"rapids_through_part": 2}, "2 rapid moves through the part"),
    ({"holes": 7}, "a hole machined (7 samples"),
])
def test_each_reason_fails_the_verdict_alone(change, reason):
    assert judge(clean(), scallop=0.1, gouge_limit=0.005)["status"] == "pass"
    verdict = judge(clean(**change), scallop=0.1, gouge_limit=0.005)
    assert verdict["status"] == "fail" and len(verdict["reasons"]) == 1
    assert verdict["reasons"][0].startswith(reason), verdict["reasons"]


def test_at_the_limit_passes():
    assert judge(clean(max_scallop_mm=0.11, max_gouge_mm=0.005), scallop=0.1, gouge_limit=0.005)["status"] == "pass"


def test_a_verifier_without_zones_is_judged_on_its_totals_with_the_default_slack():
    totals = {"max_scallop_mm": 0.115, "uncut_samples": 0, "max_gouge_mm": 0.0, "rapids_through_part": 0}
    verdict = judge(totals, scallop=0.1, gouge_limit=0.005)
    assert verdict["status"] == "fail" and verdict["limits"]["scallop_mm"] == pytest.approx(0.11)


def test_summaries():
    assert summary(judge(clean(), scallop=0.1, gouge_limit=0.005)) == "pass"
    assert summary(unverified("verification skipped")) == "unverified: verification skipped"


# ---------------------------------------------------------------- command line
PLANE_JOB = """
[surface]
kind = "expression"
x = "30*u"
y = "30*v"
z = "0*u"
[cutter]
kind = "ball"
radius = 3.0
[tolerance]
scallop = 0.05
[grid]
generator = "iso-parametric"
{shape}
[path]
strategy = "zigzag"
[output]
plots = false
"""


def test_a_coarse_grid_exits_3_naming_the_scallop_and_the_tolerance(tmp_path, cli):
    (tmp_path / "coarse.toml").write_text(PLANE_JOB.format(shape="shape = [8, 8]"))
    result = cli("run", str(tmp_path / "coarse.toml"), "--out", str(tmp_path / "out"))
    assert result.code == 3, result.err
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: out of tolerance: max scallop ")
    assert "limit 0.055 mm (tolerance 0.05 mm" in lines[0] and "samples uncut" in lines[0]
    # 8 nodes over 30 mm: tracks s = 30 / 7 = 4.29 mm apart. A ball of radius r = 3 leaves cusps of
    # r - sqrt(r^2 - (s/2)^2) = 0.90 mm, far above the verifier's uncut height 4 h = 0.2 mm: a sample
    # farther than x = sqrt(r^2 - (r - 4 h)^2) = 1.08 mm from its track is uncut, about half the area.
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["verdict"]["status"] == "fail"
    s, r, cap = 30 / 7, 3.0, 4 * 0.05
    x = np.sqrt(r**2 - (r - cap) ** 2)
    judged = report["verification"]["judged"]
    assert judged["uncut_fraction"] == pytest.approx((s / 2 - x) / (s / 2), abs=0.05)
    assert report["verdict"]["measured"]["max_scallop_mm"] > 0.055
    # Every file is still written, so that the user can look.
    assert {"report.json", "toolpath.cl", "coarse.ngc", "report.html", "timing.json"} <= {p.name for p in (tmp_path / "out").iterdir()}


def test_a_plane_finished_by_a_ball_zigzag_passes(tmp_path, cli):
    (tmp_path / "plane.toml").write_text(PLANE_JOB.format(shape=""))
    result = cli("run", str(tmp_path / "plane.toml"), "--out", str(tmp_path / "out"))
    assert result.code == 0, result.err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["verdict"]["status"] == "pass" and "verdict: pass" in result.out
    assert report["verification"]["judged"]["max_scallop_mm"] <= 1.1 * 0.05


def test_no_verify_is_unverified_and_exits_0(tmp_path, cli):
    (tmp_path / "coarse.toml").write_text(PLANE_JOB.format(shape="shape = [8, 8]"))
    result = cli("run", str(tmp_path / "coarse.toml"), "--out", str(tmp_path / "out"), "--no-verify")
    assert result.code == 0, result.err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["verdict"]["status"] == "unverified"
