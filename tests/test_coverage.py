"""Coverage of the finished surface, verified by virtual machining (issue 12).

The tool's bottom trails its contact point, so a path that turns or stops must not let the tool
leave its track early: every sample of the region at least 0.5 mm inside its boundary must be cut,
within 1.1 h (the verifier's sampling and peak search decide the last few per cent).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from csfc_core.contracts.interfaces import VerifyRequest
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


def _boundary_points(surface, region) -> np.ndarray:
    out = []
    for loop in region.boundary_curves():
        loop = np.asarray(loop, float)
        a, b = loop, np.roll(loop, -1, axis=0)
        t = np.linspace(0.0, 1.0, 80, endpoint=False)[None, :, None]
        uv = (a[:, None, :] + t * (b - a)[:, None, :]).reshape(-1, 2)
        out.append(surface.point(uv[:, 0], uv[:, 1]))
    return np.vstack(out)


def verified_inside(text: str) -> dict:
    """Run the job, machine its CL path virtually and measure the samples >= 0.5 mm inside the region."""
    registry = default_registry()
    job = load_job_text(text, source="coverage.toml", base_dir=Path("."), registry=registry)
    state = run_job(job, registry, verify=False, plots=False)
    verifier = registry.load("verifier", "nbuffer")()
    report = verifier.verify(
        VerifyRequest(surface=state.surface, region=state.region, cutter=state.cutter.cutter, toolpath=state.path,
                      scallop=job.scallop, options={})
    )
    result = verifier.last
    distance, _ = cKDTree(_boundary_points(state.surface, state.region)).query(result.samples.points)
    inside = distance >= INSIDE_MM
    s = result.remaining[inside]
    return {
        "uncut": int(np.count_nonzero(~np.isfinite(s))),
        "max_scallop": float(np.max(np.where(np.isfinite(s), s, np.inf))),
        "h": job.scallop,
        "gouge": report["max_gouge_mm"],
    }


CASES = {
    # zigzag U-turns on a plane: the tool used to take the next track's feed at the last node
    "plane-zigzag": ("0*u", 30.0, 0.1, 1.0, "iso-parametric", "zigzag", ""),
    "plane-zigzag-fine": ("0*u", 24.0, 0.05, 1.0, "harmonic", "zigzag", "v"),
    # a tilted flat end: a narrower footprint through the turns
    "plane-zigzag-lead5": ("0*u", 24.0, 0.05, 5.0, "iso-parametric", "zigzag", ""),
    # a curved (cylindrical) surface
    "cylinder-zigzag": ("-sqrt(900 - (30*u - 15)**2)", 30.0, 0.1, 1.0, "iso-parametric", "zigzag", "v"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_sample_inside_is_cut_within_tolerance(case):
    got = verified_inside(_job_text(*CASES[case]))
    assert got["uncut"] == 0, got
    assert got["max_scallop"] <= 1.1 * got["h"], got
    assert got["gouge"] <= 0.01, got
