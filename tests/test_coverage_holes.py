"""Issue 12: material finished right up to every hole, and no hole machined.

A 24 x 24 mm plane with one island, round or sharp-cornered (a square turned
by 30 degrees), flat and ball cutters, on the iso-parametric grid. Each run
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


FLAT_REACH = pytest.mark.xfail(
    strict=True,
    reason="a flat end's footprint reaches up to 2r ahead of its heel CC point, so tracks that run at the island "
    "finish it: the keep-out of grid CC points must be the footprint's reach along the feed, not w/2",
)


@pytest.mark.parametrize("cutter", [pytest.param("flat", marks=FLAT_REACH), "ball"])
@pytest.mark.parametrize("island", ["round", "sharp"])
def test_zigzag_finishes_up_to_the_island(tmp_path, cli, island, cutter):
    _check(*_run(tmp_path, cli, island, cutter, "zigzag"))


@pytest.mark.xfail(strict=True, reason="csfc.py does not pass its chains through finish_boundaries yet (one line, owned by the chain-ends work)")
@pytest.mark.parametrize("island", ["round", "sharp"])
def test_csfc_finishes_up_to_the_island(tmp_path, cli, island):
    _check(*_run(tmp_path, cli, island, "ball", "csfc"))
