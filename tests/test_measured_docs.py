"""Docs from runs: docs/table1.md is what the measured run's artefact renders to, and a fresh run
of one of its cells gives the artefact's figures (outputs are deterministic)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import measured
from csfc_core.drivers.compare import run_compare

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def artefact() -> dict:
    return json.loads((DOCS / measured.ARTEFACT).read_text(encoding="utf-8"))


def test_the_page_is_written_from_the_measured_run(artefact):
    page = (DOCS / measured.PAGE).read_text(encoding="utf-8")
    assert page == measured.render(artefact), "docs/table1.md differs: run python -m csfc_core.drivers.measured docs --render"
    # The times are the machine's, written with it.
    on = artefact["measured_on"]
    assert on["processor"] in page and f"{on['cores']} cores" in page and on["date"] in page
    assert f"{artefact['times']['wall_s'] / 60:.1f} min" in page


def test_the_page_changes_with_the_run(artefact):
    moved = json.loads(json.dumps(artefact))
    cell = next(c for c in moved["cells"] if (c["grid"], c["strategy"]) == ("harmonic", "csfc"))
    cell["path_length_mm"] += 100.0
    assert f"{cell['path_length_mm']:.1f}" in measured.render(moved)
    assert measured.render(moved) != measured.render(artefact)


def test_a_fresh_run_gives_the_pages_figures(artefact, tmp_path):
    """One cell of the Table 1 job run again (the one that ran fastest): every figure the page
    takes from it must come out the same."""
    cell = measured.check_cell(artefact)
    job = measured.table1_job(tmp_path)
    (row,) = run_compare(job, default_registry(), tmp_path / "out", grids=[cell["grid"]],
                         strategies=[cell["strategy"]], processes=1)
    assert artefact["lower_bound"]["lower_bound_mm"] == pytest.approx(
        json.loads((tmp_path / "out" / "compare.json").read_text())["lower_bound"]["lower_bound_mm"], rel=1e-9)
    for key in measured.CELL_KEYS:
        expected, got = cell[key], row.get(key)
        if isinstance(expected, float):
            assert got == pytest.approx(expected, rel=1e-9), key
        else:
            assert got == expected, key
