"""The nbuffer verifier as a plugin: registration, options, report, colour map."""

from __future__ import annotations

import io
import json
from dataclasses import replace

import numpy as np
import pytest

from _verify_surfaces import Plane, passes, region_box
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import VerifyRequest
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import Registry
from csfc_verify.verifier import NBufferVerifier

PLANE = Plane(30.0, 30.0)
REGION = region_box(5.0, 25.0, 5.0, 25.0)
BALL = Cutter("ball", 3.0, 3.0)


def request(path=None, region=REGION, **options):
    path = passes(np.arange(-3.0, 34.0, 2.0), -5.0, 35.0) if path is None else path
    return VerifyRequest(PLANE, region, BALL, path, 0.1, options)


def test_registered_as_a_verifier_plugin():
    registry = Registry.from_entry_points()
    assert registry.load("verifier", "nbuffer") is NBufferVerifier


def test_report_is_strict_json_and_complete():
    rep = NBufferVerifier().verify(request(spacing=0.5))
    text = json.dumps(rep, allow_nan=False)
    again = json.loads(text)
    for key in (
        "samples", "spacing_mm", "sub_poses", "pairs", "max_scallop_mm", "p99_scallop_mm",
        "within_tolerance_fraction", "max_gouge_mm", "max_gouge_at_uv", "gouge_samples",
        "uncut_fraction", "rapids_through_part", "time_s", "pairs_per_second",
    ):
        assert key in again
    assert rep["samples"] == 40 * 40 and rep["spacing_mm"] == 0.5
    assert rep["pairs"] > rep["samples"] and rep["pairs_per_second"] > 0
    assert rep["max_gouge_at_uv"] is None and rep["max_gouge_mm"] == 0.0


def test_colour_map_png_is_deterministic():
    verifier = NBufferVerifier()
    with pytest.raises(RuntimeError):
        verifier.scallop_png()
    verifier.verify(request(spacing=0.5))
    first, second = verifier.scallop_png(), verifier.last.png()
    assert first[:8] == b"\x89PNG\r\n\x1a\n" and first == second
    from PIL import Image

    assert Image.open(io.BytesIO(first)).size == (660, 530)  # 6.6 x 5.3 in at 100 dpi


def test_progress_reaches_the_total():
    calls = []
    req = replace(request(spacing=0.5, chunk=300), progress=lambda done, total, msg: calls.append((done, total, msg)))
    NBufferVerifier().verify(req)
    assert len(calls) >= 5
    assert all(0 <= d <= t for d, t, _ in calls)
    assert calls[-1][0] == calls[-1][1]
    done = [d for d, _, _ in calls]
    assert done == sorted(done)


@pytest.mark.parametrize(
    "options, field",
    [
        ({"spacing": -1.0}, "verify.spacing"),
        ({"spacng": 0.5}, "verify.spacng"),
        ({"max_samples": 0}, "verify.max_samples"),
        ({"refine_motion": "yes"}, "verify.refine_motion"),
    ],
)
def test_bad_options_are_input_errors(options, field):
    with pytest.raises(InputError) as err:
        NBufferVerifier().verify(request(**options))
    assert err.value.field == field


def test_bad_tolerance_and_empty_path():
    with pytest.raises(InputError, match="must be > 0"):
        NBufferVerifier().verify(replace(request(), scallop=0.0))
    path = passes([10.0], 0.0, 30.0)
    empty = path.__class__(**{**path.__dict__, **{k: getattr(path, k)[:0] for k in ("uv", "points", "normals", "feed", "kinds", "axes", "tips")}})
    with pytest.raises(InputError, match="has no points"):
        NBufferVerifier().verify(request(path=empty))


def test_max_samples_coarsens_the_spacing():
    rep = NBufferVerifier().verify(request(spacing=0.1, max_samples=5000))
    assert rep["spacing_limited"] and rep["samples"] <= 5000 and rep["spacing_mm"] > 0.1


def test_region_hole_is_not_sampled():
    hole = [[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]]
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[hole])
    rep = NBufferVerifier().verify(request(region=region, spacing=0.5))
    assert rep["samples"] == 1600 - 400
    assert rep["area_mm2"] == pytest.approx(300.0)


def test_unoriented_path_uses_the_normals():
    path = passes(np.arange(-3.0, 34.0, 2.0), -5.0, 35.0)
    bare = replace(path, tips=None, axes=None)
    oriented = NBufferVerifier().verify(request(path=path, spacing=0.5))
    assumed = NBufferVerifier().verify(request(path=bare, spacing=0.5))
    assert assumed["orientation"].startswith("normals")
    assert assumed["max_scallop_mm"] == pytest.approx(oriented["max_scallop_mm"])
