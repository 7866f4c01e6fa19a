"""Docs from runs: docs/performance.md is what the measured benchmarks' artefact renders to."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from csfc_core.drivers import performance_page

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def artefact() -> dict:
    return json.loads((DOCS / performance_page.ARTEFACT).read_text(encoding="utf-8"))


def test_the_page_is_written_from_the_measured_runs(artefact):
    page = (DOCS / performance_page.PAGE).read_text(encoding="utf-8")
    assert page == performance_page.render(artefact), (
        "docs/performance.md differs: run python -m csfc_core.drivers.performance_page docs --render")
    # The times are the machine's, written with it and the load it was under.
    on = artefact["runs"][0]["after"]["machine"]
    assert on["processor"] in page and f"{on['cores']} cores" in page and on["date"] in page
    assert "load average" in page


def test_the_page_changes_with_the_runs(artefact):
    moved = json.loads(json.dumps(artefact))
    for run in moved["runs"]:
        run["after"]["jobs"]["unimodal"]["cpu_s"] += 1000.0
        run["after"]["jobs"]["unimodal"]["wall_s"] += 1000.0
    page = performance_page.render(moved)
    best = min(r["after"]["jobs"]["unimodal"]["cpu_s"] for r in moved["runs"])
    assert f"{best:.1f}" in page and page != performance_page.render(artefact)
    moved["profile_after"]["stages"][3]["cpu_s"] = 123.456
    assert "123.46" in performance_page.render(moved)


def test_the_artefact_measured_both_trees_and_every_job(artefact):
    assert artefact["runs"], "no runs"
    for run in artefact["runs"]:
        assert run["after"]["tree"] == "this tree" and run["before"]["tree"] != "this tree"
        for side in ("before", "after"):
            for job in performance_page.JOBS:
                got = run[side]["jobs"][job]
                assert got["exit_code"] in (0, 3) and got["cpu_s"] > 0 and got["wall_s"] > 0
    assert [s["stage"] for s in artefact["profile_after"]["stages"]] == list(performance_page.STAGES)


def test_no_path_of_the_measuring_machine_is_on_the_page_or_in_the_artefact():
    # The folder that holds this checkout, the temporary folder, home folders, installed packages.
    import tempfile

    here = Path(__file__).resolve().parents[2].as_posix().rstrip("/") + "/"
    places = [re.escape(Path(tempfile.gettempdir()).as_posix() + "/"), "/home/", "/root/", "site-packages"]
    places += [re.escape(here)] if here != "/" else []
    for name in (performance_page.PAGE, performance_page.ARTEFACT):
        text = (DOCS / name).read_text(encoding="utf-8")
        assert not re.search("|".join(places), text), name


def test_the_peer_section_is_every_peer_job_s_figures(artefact):
    # docs/performance.md's "Peer: OpenCAMLib" is benchmarks/peer_ocl.py's runs, one per job.
    runs = artefact["peer_ocl"]
    jobs = {job: got for run in runs for job, got in run["jobs"].items()}
    assert set(jobs) == set(performance_page.PEER_JOBS)
    page = performance_page.render(artefact)
    section = page[page.index("## Peer: OpenCAMLib"):page.index("## What changed")]
    for job, got in jobs.items():
        assert f"| {got['opencamlib']['cl_feed_length_mm']:.0f} |" in section
        if got["csfc"]["verdict"] == "error":  # no program: its error is on the page, no ratio
            assert got["csfc"]["reasons"][0] in section and f"| {job} | – |" in section
            continue
        assert f"| {got['csfc']['cl_feed_length_mm']:.0f} |" in section
        ratio = got["csfc"]["cl_feed_length_mm"] / got["opencamlib"]["cl_feed_length_mm"]
        assert got["csfc_over_opencamlib"]["cl_feed_length"] == pytest.approx(ratio, abs=1e-3)
        assert f"| {job} | {ratio:.3f} |" in section
    # The sentences follow the figures: a peer twice as long makes csfc's path shorter.
    moved = json.loads(json.dumps(artefact))
    got = next(g for run in moved["peer_ocl"] for g in run["jobs"].values() if g["csfc"]["verdict"] != "error")
    got["csfc_over_opencamlib"]["cl_feed_length"] = 0.5
    assert "is shorter (50.0 %)" in performance_page.render(moved)
    got["csfc_over_opencamlib"]["cl_feed_length"] = 1.25
    assert "is longer (25.0 %)" in performance_page.render(moved)
