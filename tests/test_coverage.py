"""Coverage of the finished surface, verified by virtual machining (issue 12).

The tool's bottom trails its contact point, so a path that turns or stops must not let the tool
leave its track early: every sample of the region at least 0.5 mm inside its boundary must be cut,
within 1.1 h (the verifier's sampling and peak search decide the last few per cent).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job

INSIDE_MM = 0.5


def _job_text(z: str, size: float, h: float, lead: float, grid: str, strategy: str, direction: str = "") -> str:
    options = f'direction = "{direction}"\n' if direction else ""
    return f"""\
[surface]
kind = "expression"
x = "{size}*u"
y = "{size}*v"
z = "{z}"
u = [0.0, 1.0]
v = [0.0, 1.0]

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = {h}

[orientation]
lead = {lead}

[grid]
generator = "{grid}"
{options}
[path]
strategy = "{strategy}"
{options}"""


def verified(text: str) -> dict:
    """Run the job through every stage, verification and verdict included."""
    registry = default_registry()
    job = load_job_text(text, source="coverage.toml", base_dir=Path("."), registry=registry)
    return run_job(job, registry, plots=False).report


CASES = {
    # zigzag U-turns on a plane: the tool used to take the next track's feed at the last node
    "plane-zigzag": ("0*u", 30.0, 0.1, 1.0, "iso-parametric", "zigzag", ""),
    "plane-zigzag-fine": ("0*u", 24.0, 0.05, 1.0, "harmonic", "zigzag", "v"),
    # a tilted flat end: a narrower footprint through the turns
    "plane-zigzag-lead5": ("0*u", 24.0, 0.05, 5.0, "iso-parametric", "zigzag", ""),
    # a curved (cylindrical) surface
    "cylinder-zigzag": ("-sqrt(900 - (30*u - 15)**2)", 30.0, 0.1, 1.0, "iso-parametric", "zigzag", "v"),
    # CSFC visits cell centres: on a 7 x 7 grid (no Hamiltonian cycle) the open path's ends stopped
    # half a cell from the edge and left a triangle ahead of the last contact point uncut
    "plane-csfc": ("0*u", 40.0, 0.1, 1.0, "iso-parametric", "csfc", ""),
    "plane-csfc-harmonic": ("0*u", 40.0, 0.05, 1.0, "harmonic", "csfc", ""),
    # the spiral ends at the centre node: its last track, stopped there, left the half step ahead
    # of it to nobody (3.8 h 0.9 mm ahead of the centre, 14 samples uncut)
    "plane-spiral": ("0*u", 30.0, 0.1, 1.0, "iso-parametric", "spiral", ""),
    # gilbert's curve on the 6 x 7 cells has one diagonal step: the tool turned back by 135 degrees
    # and left 1.25 h in the cell it turned in (peak at (u, v) = (0.68, 0.73))
    "cylinder-hilbert": ("-sqrt(900 - (30*u - 15)**2)", 30.0, 0.1, 1.0, "iso-parametric", "hilbert", ""),
    # iso-scallop: tracks offset by the strip width, linked along the domain's edges
    "plane-iso-scallop-lead5": ("0*u", 24.0, 0.05, 5.0, "iso-parametric", "iso-scallop", ""),
    "cylinder-iso-scallop": ("-sqrt(900 - (30*u - 15)**2)", 30.0, 0.1, 1.0, "iso-parametric", "iso-scallop", "u"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_sample_inside_is_cut_within_tolerance(case):
    report = verified(_job_text(*CASES[case]))
    judged, h = report["verification"]["judged"], report["verification"]["scallop_tolerance_mm"]
    assert report["verification"]["edge_margin_mm"] == INSIDE_MM
    assert judged["uncut_samples"] == 0, judged
    assert judged["max_scallop_mm"] <= 1.1 * h, judged
    assert report["verdict"]["status"] == "pass", report["verdict"]
