"""The tool tip's travel at the turns of a space-filling path (issue 13: length as the machine
travels it).

A flat end turns on the spot about its contact point (``csfc_core.stages.spot_turns``): the CC
point stands still while the tip, at ``r cos(lead)`` from the axis of the turn (the surface
normal at the contact point), swings round it. On a plane every spanning tree of the cell cover
has the same CC length, so the paper's pure length cost leaves the turns to chance, while the
default turn cost must find the fewest: a comb, two turns per row.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job

RADIUS = 3.0
PLANE_JOB = """\
[surface]
kind = "expression"
x = "150*u"
y = "100*v"
z = "0*u"

[cutter]
kind = "flat"
radius = {radius}

[tolerance]
scallop = 0.1

[grid]
generator = "iso-parametric"

[path]
strategy = "{strategy}"
{options}
"""


def oriented(strategy: str = "csfc", options: str = ""):
    registry = default_registry()
    text = PLANE_JOB.format(radius=RADIUS, strategy=strategy, options=options)
    job = load_job_text(text, source="plane.toml", base_dir=Path("."), registry=registry)
    return run_job(job, registry, until="orient", plots=False)


def turn_runs(path) -> list[float]:
    """Tip feed length of each run of moves over which the CC point stands still."""
    stays = np.linalg.norm(np.diff(path.points, axis=0), axis=1) <= 1e-9
    tip = np.linalg.norm(np.diff(path.tips, axis=0), axis=1)
    runs, current = [], None
    for still, length in zip(stays.tolist(), tip.tolist()):
        if still:
            current = (current or 0.0) + length
        elif current is not None:
            runs.append(current)
            current = None
    return runs + ([current] if current is not None else [])


@pytest.fixture(scope="module")
def plane_paths():
    return {"0.0": oriented(options="kinematic_weight = 0.0"), "default": oriented()}


def test_each_turn_on_the_spot_swings_the_tip_a_quarter_circle(plane_paths):
    """Each corner of the plane's grid path is a 90-degree turn: the tip's run there is at most the
    arc ``r cos(lead) pi / 2`` and at least its chord in 15-degree steps (the orientation's)."""
    state = plane_paths["default"]
    lead = float(np.nanmax(state.path.lead_rad))
    arc = RADIUS * math.cos(lead) * math.pi / 2
    chords = 6 * 2 * RADIUS * math.cos(lead) * math.sin(math.radians(7.5))
    runs = np.array(turn_runs(state.path))
    quarters = runs / chords
    assert len(runs) >= state.report["path"]["turns_grid"]
    np.testing.assert_allclose(quarters, np.round(quarters), atol=1e-3)  # whole quarter turns
    corners = runs[np.round(quarters) == 1]
    assert len(corners) >= state.report["path"]["turns_grid"] - 2  # the chain's ends may turn more
    assert np.all(corners <= arc)


def test_the_default_turn_cost_finds_the_comb_on_a_plane(plane_paths):
    """A closed cycle through an n x m cell grid (n <= m) that runs along the long side turns twice
    per row, a comb's 2 n turns (the fewest, up to the two at its spine); the default merge cost
    finds it, the pure length cost makes about twice as many, at the same CC length."""
    plain, default = plane_paths["0.0"], plane_paths["default"]
    # The default cost of a turn: the flat end's tip, r cos(lead) from the normal, on a quarter circle.
    lead = float(np.nanmax(default.path.lead_rad))
    assert default.report["path"]["turn_cost_mm"] == pytest.approx(RADIUS * math.cos(lead) * math.pi / 2, rel=1e-6)
    n = min(default.grid.cell_shape)
    assert default.report["path"]["turns_model"] <= 2 * n + 2
    assert default.report["path"]["turns_grid"] < 0.7 * plain.report["path"]["turns_grid"]
    cc = [s.report["path"]["cc_path_length_mm"] for s in (plain, default)]
    assert cc[1] == pytest.approx(cc[0], rel=1e-9)


def test_the_turn_share_of_the_tip_feed_is_bounded_by_the_turns(plane_paths):
    """Turn length within the quarter circles of the grid turns plus each chain's two ends (three
    quarter turns at most each), and its share of the CL feed length at the default falls with
    the turns."""
    shares = {}
    for weight, state in plane_paths.items():
        metrics = state.path.metrics()
        turns = state.report["path"]["turns_grid"]
        pieces = state.report["path"].get("pieces", 1)
        bound = (turns + 6 * pieces) * RADIUS * math.pi / 2
        assert 0.0 < metrics["turn_length_mm"] <= bound
        shares[weight] = metrics["turn_share"]
    assert shares["default"] < 0.7 * shares["0.0"]


def test_a_ball_end_s_turns_cost_only_its_tip_s_small_swing():
    """A ball end's centre lies on the normal through its contact point; at lead ``lam`` its tip,
    ``r`` down the axis from the centre, is ``r sin(lam)`` from the normal, and a quarter turn
    costs that quarter circle: the merge cost stays (nearly) the paper's."""
    registry = default_registry()
    text = PLANE_JOB.format(radius=RADIUS, strategy="csfc", options="").replace('kind = "flat"', 'kind = "ball"')
    job = load_job_text(text + "\n[orientation]\nlead = 2.0\n", source="plane.toml", base_dir=Path("."),
                        registry=registry)
    state = run_job(job, registry, until="path", plots=False)
    expected = RADIUS * math.sin(math.radians(2.0)) * math.pi / 2
    assert state.report["path"]["turn_cost_mm"] == pytest.approx(expected, rel=1e-6)
