"""The iso-scallop strategy (issue 13): tracks offset by the local strip width.

Where the strip width is constant (a ball end on a plane, and on a cylinder along or across
its axis) the iso-scallop path is the shortest that covers: its CC length is the area over the
strip width ``w``, which the tests take from the closed forms of the ball's scallop geometry
(not from the strip model), plus the links and at most one track. Its verdict on a plate with
islands is checked in ``test_coverage_holes.py``, with every other strategy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import steps
from csfc_paths import iso_scallop

REGISTRY = default_registry()
R_BALL, H = 3.0, 0.05
RHO = 60.0  # cylinder radius (mm)
ANGLE = 1.2  # the cylinder's angular span (rad)


def _job(surface: str, direction: str, extra: str = "") -> str:
    return f"""\
[surface]
kind = "expression"
{surface}
u = [0.0, 1.0]
v = [0.0, 1.0]

[cutter]
kind = "ball"
radius = {R_BALL}

[tolerance]
scallop = {H}

[grid]
generator = "iso-parametric"

[path]
strategy = "iso-scallop"
direction = "{direction}"
overlap = 0.0
{extra}"""


PLANE = 'x = "100*u"\ny = "100*v"\nz = "0*u"'
# Concave towards the tool (the normal Su x Sv points at the axis, y = 0, z = 0).
CYLINDER = f'x = "{RHO}*sin({ANGLE}*(u - 0.5))"\ny = "100*v"\nz = "-{RHO}*cos({ANGLE}*(u - 0.5))"'


def ball_width_plane(r: float, h: float) -> float:
    """Two passes of a ball ``s`` apart leave ``h = r - sqrt(r^2 - s^2 / 4)``."""
    return 2.0 * math.sqrt(2.0 * r * h - h * h)


def ball_width_concave(r: float, h: float, rho: float) -> float:
    """Arc length on a concave cylinder (radius rho) between passes along its axis: the ball's
    centre runs at rho - r from the axis; the cusp at rho - h lies r from both centres."""
    c, s = rho - r, rho - h
    phi = math.acos((s * s + c * c - r * r) / (2.0 * s * c))
    return 2.0 * rho * phi


def setup_of(text: str):
    job = load_job_text(text, source="job.toml", base_dir=Path("."), registry=REGISTRY)
    setup = steps.prepare(job, REGISTRY)
    return job, setup, steps.make_grid(setup, REGISTRY)


def planned(text: str):
    job, setup, grid = setup_of(text)
    return steps.make_path(setup, grid, REGISTRY)


CASES = {
    # name: (surface, direction, closed-form w, area mm^2)
    "plane": (PLANE, "v", ball_width_plane(R_BALL, H), 100.0 * 100.0),
    "cylinder-along-axis": (CYLINDER, "v", ball_width_concave(R_BALL, H, RHO), RHO * ANGLE * 100.0),
    "cylinder-across-axis": (CYLINDER, "u", ball_width_plane(R_BALL, H), RHO * ANGLE * 100.0),
}

#: Strips overlapping by 1 %: tracks exactly w apart leave the midline w/2 from both, and the
#: spurs of ``assemble`` (which measure that distance on a sampled path) would mend it.
OVERLAP = "overlap = 0.01"


@pytest.mark.parametrize("case", ["plane", "cylinder-across-axis"])
def test_cc_length_is_area_over_the_strip_width(case):
    surface, direction, w, area = CASES[case]
    path = planned(_job(surface, direction).replace("overlap = 0.0", OVERLAP))
    length = path.info["cutting_length_mm"]
    assert path.info["pieces"] == 1 and path.info["spurs"] == 0  # one boustrophedon, no air move
    assert length == pytest.approx(area / w, rel=0.03)


@pytest.mark.parametrize("case", sorted(CASES))
def test_neighbouring_tracks_are_one_strip_width_apart(case):
    """Every track is the last one moved by w (the closed form) on the surface, to 1 %, and the
    first strip's edge runs on the boundary."""
    surface, direction, w, area = CASES[case]
    job, setup, grid = setup_of(_job(surface, direction))
    request = PathRequest(setup.surface, setup.region, grid, setup.strip, {}, source="job.toml")
    found, info = iso_scallop.tracks(request, along_v=direction == "v", overlap=0.0)
    across = 0 if direction == "v" else 1
    # Distance across the tracks on the surface: arc length for the cylinder's angle u, y for v.
    scale = (RHO * ANGLE if surface == CYLINDER else 100.0) if across == 0 else 100.0
    s = [scale * np.median(p[:, across]) for parts in found for p in parts]
    assert s[0] == pytest.approx(w / 2, rel=0.01)
    gaps = np.diff(s[:-1])  # the last track is clamped onto the far edge
    assert gaps == pytest.approx(np.full(len(gaps), w), rel=0.01)
    assert len(found) in (math.ceil(scale / w), math.ceil(scale / w) + 1)


def test_overlap_moves_the_tracks_closer():
    base = planned(_job(PLANE, "v")).info
    closer = planned(_job(PLANE, "v").replace("overlap = 0.0", "overlap = 0.1")).info
    assert closer["tracks"] > base["tracks"]
    assert closer["cutting_length_mm"] == pytest.approx(base["cutting_length_mm"] / 0.9, rel=0.03)


def test_the_grid_is_the_one_of_a_zigzag_along_the_same_family():
    for direction in ("u", "v"):
        job = load_job_text(_job(PLANE, direction), source="job.toml", base_dir=Path("."), registry=REGISTRY)
        assert steps.grid_options(job, REGISTRY)["direction"] == direction


def test_same_job_same_path():
    text = _job(CYLINDER, "v")
    a, b = planned(text), planned(text)
    np.testing.assert_array_equal(a.uv, b.uv)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.kinds, b.kinds)


def test_folds_are_dropped_and_no_track_crosses_itself():
    """Offsets of the first track round a concave bend (towards the step) fold; the kept
    tracks are simple polylines that run the same way as the first one."""
    from shapely.geometry import LineString

    from _jobs import BASE_JOB

    # The paper's Example 1 (a flat end): the strip is much narrower on the ridge than beside it,
    # so the tracks bend round it and fold where they come off it.
    text = BASE_JOB + '\n[grid]\ngenerator = "iso-parametric"\n\n[path]\nstrategy = "iso-scallop"\n'
    job, setup, grid = setup_of(text)
    request = PathRequest(setup.surface, setup.region, grid, setup.strip, {}, source="job.toml")
    found, info = iso_scallop.tracks(request, along_v=True, overlap=0.0)
    assert info["fold_points_dropped"] + info["loops_cut"] > 0
    for parts in found:
        for p in parts:
            assert LineString(p).is_simple
            assert p[-1, 1] >= p[0, 1]  # along +v, as the first track (a corner piece may lie on an edge)


def test_safe_smooth_is_nowhere_larger():
    rng = np.random.default_rng(3)
    d = rng.random(200) + 1.0
    s = iso_scallop.safe_smooth(d, 5)
    assert np.all(s <= d + 1e-12)
    assert np.std(np.diff(s)) < np.std(np.diff(d))


@pytest.mark.parametrize(
    "options, field",
    [({"direction": "w"}, "path.direction"), ({"overlap": 0.5}, "path.overlap"), ({"overlap": -0.1}, "path.overlap")],
)
def test_bad_options_name_the_field(options, field):
    strategy = REGISTRY.load("path", "iso-scallop")()
    job, setup, grid = setup_of(_job(PLANE, "v"))
    request = PathRequest(setup.surface, setup.region, grid, setup.strip, options, source="job.toml")
    with pytest.raises(InputError) as err:
        strategy.plan(request)
    assert str(err.value).startswith(f"job.toml: {field}: ")


def test_a_bad_option_is_one_line_and_exit_2(tmp_path, cli):
    job = tmp_path / "job.toml"
    job.write_text(_job(PLANE, "v").replace("overlap = 0.0", "overlap = 0.7"))
    result = cli("run", job, "--out", tmp_path / "out")
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "path.overlap" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_verified_run_passes_on_a_curved_surface(tmp_path, cli):
    """End to end on a gentle bump (flat end), with the job's default overlap: verdict pass."""
    from _jobs import SMALL_JOB

    job = tmp_path / "job.toml"
    job.write_text(SMALL_JOB.replace('strategy = "zigzag"', 'strategy = "iso-scallop"'))
    result = cli("run", job, "--out", tmp_path / "out")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["verdict"]["status"] == "pass", report["verdict"]["reasons"]
    assert result.code == 0
    assert report["verification"]["judged"]["uncut_samples"] == 0


TRIMMED = """\
[surface]
kind = "expression"
x = "40*u"
y = "40*v"
z = "{z}"
u = [0.0, 1.0]
v = [0.0, 1.0]

[region]
outer = {outer}
holes = [{hole}]

[cutter]
kind = "{cutter}"
radius = 3.0

[tolerance]
scallop = 0.2

[grid]
generator = "iso-parametric"

[path]
strategy = "iso-scallop"
"""


def _loop(cx, cy, rx, ry, n):
    return "[" + ", ".join(
        f"[{cx + rx * math.cos(2 * math.pi * k / n):.5f}, {cy + ry * math.sin(2 * math.pi * k / n):.5f}]" for k in range(n)
    ) + "]"


@pytest.mark.parametrize("cutter", ["flat", "ball"])
@pytest.mark.parametrize("surface", ["plane", "cylinder"])
def test_a_trimmed_region_with_an_island_passes_its_verdict(tmp_path, cli, surface, cutter):
    """A curved (elliptic) outer loop and a round island: every sample 0.5 mm inside is cut within
    1.1 h, the island is not machined, the run exits 0 with verdict pass (issue 12's rules)."""
    z = "0*u" if surface == "plane" else "-sqrt(1600 - (40*u - 20)**2)"
    text = TRIMMED.format(z=z, outer=_loop(0.5, 0.5, 0.46, 0.4, 48), hole=_loop(0.56, 0.45, 0.12, 0.12, 24), cutter=cutter)
    job = tmp_path / "job.toml"
    job.write_text(text)
    result = cli("run", job, "--out", tmp_path / "out")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    v = report["verification"]
    assert v["holes"]["machined_samples"] == 0
    assert v["judged"]["uncut_samples"] == 0
    assert v["judged"]["max_scallop_mm"] <= 1.1 * v["scallop_tolerance_mm"]
    assert report["verdict"]["status"] == "pass", report["verdict"]["reasons"]
    assert result.code == 0
    assert report["path"]["contour_passes"] >= 2  # the outer loop's and the island's


def test_offsets_that_cycle_end_the_tracks_with_each_track_once():
    """On the trimmed saddle with a flat end and the harmonic grid, the first track runs along the
    curved outer loop; its offsets fold, their ends are carried to the box and stepped back, and
    from some offset on the fronts repeat. The tracks end at the first repeated front (they used to
    run to the guard and fail with "no end of the tracks"), and no track is emitted twice."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_coverage_trimmed import job_text

    job, setup, grid = setup_of(job_text("saddle", "one-round", "flat", "harmonic", "iso-scallop"))
    request = PathRequest(setup.surface, setup.region, grid, setup.strip, {}, source="job.toml")
    found, info = iso_scallop.tracks(request, along_v=True, overlap=0.02)
    assert info.get("cycle_stopped") is True
    keys = [np.round(np.vstack(parts), 9).tobytes() for parts in found]
    assert len(keys) == len(set(keys))
