"""The strip cover of a chain (what rest passes take as finished) against the verifier's cut.

A chain's cover is what the path stage counts as finished by it. If it counts more than the tool
finishes, the rest passes leave that material: the crescents of issue 12 on the inside of a
track's turn. These tests run chains through the built-in orientation and the verifier, and
assert that no sample inside the cover (less the sampling's margin) is left over the tolerance,
with a flat end on the concave cylinder of the coverage tests (its footprint trails the contact
point by up to a tool radius) and a ball end on the saddle; and that the cover is no empty
promise: it holds most of what the chain really finishes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from csfc_core.contracts.interfaces import OrientRequest, PathRequest, VerifyRequest
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import steps
from csfc_core.drivers.pipeline import run_job
from csfc_paths import strip_cover as sc
from csfc_paths._common import Chain, assemble
from test_coverage_trimmed import SIZE, SURFACES, TEMPLATE

H = 0.05
#: Samples this far (mm) inside the cover are judged: the verifier's samples lie 0.16 mm apart.
MARGIN_MM = 0.05


def _cut(surface: str, cutter: str, chains_mm: list[list[tuple[float, float]]]):
    """The chains (vertices in mm of the 40 mm patch) posed by the built-in orientation and
    machined by the verifier: the samples' (u, v), what each leaves (mm), and the chains' cover."""
    text = TEMPLATE.format(size=SIZE, z=SURFACES[surface], outer="[[0.01, 0.01], [0.99, 0.01], [0.99, 0.99], [0.01, 0.99]]",
                           holes="", cutter=cutter, grid="iso-parametric", strategy="zigzag", scallop=f"{H:g}")
    registry = default_registry()
    job = load_job_text(text, source="cover.toml", base_dir=Path("."), registry=registry)
    state = run_job(job, registry, until="grid", plots=False)
    request = PathRequest(surface=state.surface, region=state.region, grid=state.grid, strip=state.strip, options={},
                          chord_tolerance=job.chord_tolerance, source="cover.toml")
    chains = [np.asarray(c, float) / SIZE for c in chains_mm]
    path = assemble(request, [Chain(uv=c) for c in chains], strategy="test", safe_height=5.0, plan=None)
    policy = registry.load("orientation", job.plugin_name("orientation"))()
    path = policy.orient(OrientRequest(surface=state.surface, region=state.region, strip=state.strip, cutter=state.cutter,
                                       toolpath=path, options=job.plugin_options("orientation"),
                                       gouge_tolerance=job.gouge_tolerance, source="cover.toml"))
    verifier = registry.load("verifier", "nbuffer")()
    result = verifier.run(VerifyRequest(surface=state.surface, region=state.region, cutter=state.cutter.cutter, toolpath=path,
                                        scallop=job.scallop, options=steps._verify_options(job)))
    cover = shapely.union_all([sc.strip_cover(request, c) for c in chains])
    return result.samples.uv, np.nan_to_num(result.remaining, posinf=np.inf), cover


#: Chains that turn every way the built-in orientation turns: a U with an isolated jog (blended)
#: and a square corner (on the spot); a track that bends through two turns of 40 and 21 degrees
#: (each taken while feeding) into a link, then a corner of 124 degrees (the crescent of the
#: cylinder's zigzag cell at h = 0.05); an arc bent round a radius of 12 mm.
CHAINS = {
    "u-with-jog": [[(9, 25), (9, 15), (9.9, 10), (14, 10), (14, 25)]],
    "two-bends-and-corner": [[(7.78, 16.78), (8.34, 12.49), (8.58, 10.2), (8.81, 7.91), (9.24, 7.49), (10.54, 6.21),
                              (10.97, 6.02), (14.01, 4.67), (13.88, 5.38), (13.49, 7.48), (13.49, 12.49), (13.09, 14.51),
                              (12.45, 14.59)]],
    "arc": [[(8 + 12 - 12 * np.cos(a), 20 + 12 * np.sin(a)) for a in np.linspace(-0.7, 0.7, 57)]],
}


@pytest.mark.parametrize(("surface", "cutter"), [("cylinder", "flat"), ("saddle", "ball")])
@pytest.mark.parametrize("shape", list(CHAINS))
def test_what_the_cover_counts_the_tool_finishes(surface, cutter, shape):
    uv, left, cover = _cut(surface, cutter, CHAINS[shape])
    inside = shapely.contains_xy(cover.buffer(-MARGIN_MM / SIZE), uv[:, 0], uv[:, 1])
    assert inside.sum() > 300
    worst = float(left[inside].max())
    over = uv[inside & (left > 1.05 * H)] * SIZE
    assert worst <= 1.05 * H, f"{shape}: {len(over)} samples in the cover over h, worst {worst:.4f} mm, at {over[:3].tolist()}"
    # The cover is no empty promise: it holds most of what the chain finishes.
    finished = left <= H
    assert (inside & finished).sum() >= 0.55 * finished.sum()


def test_the_inside_of_a_bend_is_narrower_than_a_straight_strip():
    """A flat end on the concave cylinder, fed along its axis round a bend of radius 12 mm: the
    cover's reach inside the bend is less than half the straight strip, and by about what the
    swept footprint loses (the verifier measured 2.82 mm straight, 2.55 round 18 mm)."""
    registry = default_registry()
    text = TEMPLATE.format(size=SIZE, z=SURFACES["cylinder"], outer="[[0.01, 0.01], [0.99, 0.01], [0.99, 0.99], [0.01, 0.99]]",
                           holes="", cutter="flat", grid="iso-parametric", strategy="zigzag", scallop=f"{H:g}")
    job = load_job_text(text, source="cover.toml", base_dir=Path("."), registry=registry)
    state = run_job(job, registry, until="strip", plots=False)
    request = PathRequest(surface=state.surface, region=state.region, grid=None, strip=state.strip, options={},
                          source="cover.toml")
    arc = np.array(CHAINS["arc"][0]) / SIZE
    strips = sc.chain_strips(request, arc)
    middle = len(strips.P) // 2
    assert strips.right[middle] == pytest.approx(strips.half[middle] - 0.35, abs=0.15)  # the bend turns right (its inside)
    assert strips.left[middle] == strips.half[middle]
