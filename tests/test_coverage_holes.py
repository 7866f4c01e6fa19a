"""Issue 12: material finished right up to every hole, and no hole machined.

A 24 x 24 mm plane with one island, round or sharp-cornered (a square turned
by 30 degrees), flat and ball cutters, on the iso-parametric grid, for every
built-in strategy. Each run
must pass its verdict: no sample 0.5 mm or more inside the region uncut,
max scallop within 1.1 h there, no sample 0.5 mm or more inside the island
finished to within h. The old masking (every cell touching a hole dropped,
in 2x2 blocks) failed every case: uncut bands beside the island.
"""

from __future__ import annotations

import json
import math

import pytest

PLANE = """\
[surface]
kind = "expression"
x = "24*u"
y = "24*v"
z = "0*u"
u = [0.0, 1.0]
v = [0.0, 1.0]

[region]
outer = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
holes = [{hole}]

[cutter]
kind = "{cutter}"
radius = 3.0

[tolerance]
scallop = 0.2

[grid]
generator = "iso-parametric"

[path]
strategy = "{strategy}"
"""


def _round(cx=0.45, cy=0.5, r=0.17, n=24):
    return [[cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)] for k in range(n)]


def _square(cx=0.5, cy=0.45, r=0.2, turn=math.radians(30)):
    return [[cx + r * math.cos(turn + k * math.pi / 2), cy + r * math.sin(turn + k * math.pi / 2)] for k in range(4)]


ISLANDS = {"round": _round(), "sharp": _square()}


def _run(tmp_path, cli, island, cutter, strategy):
    hole = "[" + ", ".join(f"[{u:.5f}, {v:.5f}]" for u, v in ISLANDS[island]) + "]"
    job = tmp_path / "plate.toml"
    job.write_text(PLANE.format(hole=hole, cutter=cutter, strategy=strategy))
    result = cli("run", job, "--out", tmp_path / "out")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    return result, report


def _check(result, report):
    v = report["verification"]
    h = v["scallop_tolerance_mm"]
    assert v["holes"]["machined_samples"] == 0
    assert v["judged"]["uncut_samples"] == 0
    assert v["judged"]["max_scallop_mm"] <= 1.1 * h
    assert report["verdict"]["status"] == "pass", report["verdict"]["reasons"]
    assert result.code == 0, result.err
    assert report["path"]["contour_passes"] >= 1


@pytest.mark.parametrize("cutter", ["flat", "ball"])
@pytest.mark.parametrize("island", ["round", "sharp"])
@pytest.mark.parametrize("strategy", ["zigzag", "csfc", "hilbert", "adaptive-sfc", "iso-scallop"])
def test_every_strategy_finishes_up_to_the_island(tmp_path, cli, island, cutter, strategy):
    _check(*_run(tmp_path, cli, island, cutter, strategy))


@pytest.mark.parametrize("cutter", ["flat", "ball"])
def test_spiral_finishes_up_to_the_island(tmp_path, cli, cutter):
    """On this coarse grid the spiral's inner ring falls inside the island's band; the rest
    passes finish the patches it leaves between the band and the plate's edge passes."""
    result, report = _run(tmp_path, cli, "round", cutter, "spiral")
    _check(result, report)


def test_a_flat_end_keeps_its_footprint_reach_off_the_island(tmp_path, cli):
    """The pattern stays the footprint's reach (here the flat end's diameter: at h = 0.2 the
    whole disc finishes) from the island, and the band is finished by passes w = 6 mm apart."""
    _, report = _run(tmp_path, cli, "round", "flat", "zigzag")
    path = report["path"]
    assert path["footprint_reach_mm"] == pytest.approx(6.0, abs=0.15)
    assert path["contour_passes"] == 2


def test_open_holes_are_crossed_and_not_checked(tmp_path, cli):
    """A through hole: no keep-out, no contour pass, tracks run across it, the verdict still passes."""
    hole = "[" + ", ".join(f"[{u:.5f}, {v:.5f}]" for u, v in ISLANDS["round"]) + "]"
    job = tmp_path / "plate.toml"
    text = PLANE.format(hole=hole, cutter="ball", strategy="zigzag").replace("holes = [", "open_holes = true\nholes = [")
    job.write_text(text)
    result = cli("run", job, "--out", tmp_path / "out")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert result.code == 0, result.err
    assert "contour_passes" not in report["path"]
    assert "holes" not in report["verification"]
    assert report["verdict"]["status"] == "pass"
