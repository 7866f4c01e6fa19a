"""Figures quoted in the docs' prose are marked and come from runs (csfc_core.drivers.figures):
each page's marked text is what its source gives, the cheap sources computed afresh here, and
the grid benchmark's artefact is what a fresh run of one of its rows gives."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from csfc_core.contracts.interfaces import GridRequest
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import figures
from csfc_core.drivers.steps import prepare

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def sources() -> figures.Sources:
    return figures.Sources(DOCS)


def test_every_marked_figure_is_what_its_run_gives(sources):
    """The artefacts' figures as committed, the cheap ones (estimate, bound, ridge, turns) from a
    run now: a change to csfc that moves one fails here until the pages are written again."""
    stale, count = [], 0
    for page in figures.pages(DOCS):
        for path, text in figures.figures_in(page.read_text(encoding="utf-8")):
            count += 1
            got = figures.figure(sources, path)
            if got != text:
                stale.append(f"{page.name}: {path}: the page says {text!r}, the run gives {got!r}")
    assert not stale, "run python -m csfc_core.drivers.measured docs --render\n" + "\n".join(stale)
    assert count >= 30  # README, concepts and algorithms quote them
    used = {path.split("/")[0] for page in figures.pages(DOCS)
            for path, _ in figures.figures_in(page.read_text(encoding="utf-8"))}
    assert used == set(figures.SOURCES)


def test_times_are_written_with_their_machine():
    """A page that quotes a measured time names the machine it was measured on, from the same artefact."""
    for page in figures.pages(DOCS):
        marked = [path for path, _ in figures.figures_in(page.read_text(encoding="utf-8"))]
        for path in marked:
            if "seconds" in path or "wall" in path:
                source = path.split("/")[0]
                assert f"{source}/machine" in marked, f"{page.name}: {path} without {source}/machine"


def test_a_stale_or_unknown_figure_is_caught():
    tree = {"a": {"rows": [{"k": 1, "x": 2.345}, {"k": 2, "x": 10500.0}]}}
    text = "x <!-- fig a/rows/k=1/x:.2f -->9.99<!-- /fig --> and <!-- fig a/rows/k=2/x:,.0f -->0<!-- /fig -->"
    assert figures.render_text(text, tree) == (
        "x <!-- fig a/rows/k=1/x:.2f -->2.35<!-- /fig --> and <!-- fig a/rows/k=2/x:,.0f -->10\u202f500<!-- /fig -->")
    with pytest.raises(KeyError, match="no 'y'"):
        figures.figure(tree, "a/y")
    with pytest.raises(KeyError, match="0 rows match"):
        figures.figure(tree, "a/rows/k=3/x")
    with pytest.raises(KeyError, match=r"no .nowhere. \(there are table1, grids"):
        figures.figure(figures.Sources(DOCS), "nowhere/x")


def test_render_rewrites_only_stale_pages(tmp_path):
    docs = tmp_path / "docs"
    (docs / "measured").mkdir(parents=True)
    (docs / "measured" / "grids.json").write_text(json.dumps({
        "methods": [{"size": 65, "seconds": 1.25}], "measured_on": {"processor": "P", "cores": 2, "date": "D"}}))
    (docs / "page.md").write_text("took <!-- fig grids/methods/size=65/seconds:.1f -->9.0<!-- /fig --> s\n")
    (docs / "other.md").write_text("no figures\n")
    (docs / "cli.md").write_text("<!-- fig grids/nothing -->x<!-- /fig -->\n")  # generated: not scanned
    assert figures.render_pages(docs) == [docs / "page.md"]
    assert (docs / "page.md").read_text() == "took <!-- fig grids/methods/size=65/seconds:.1f -->1.2<!-- /fig --> s\n"
    assert figures.render_pages(docs) == []


def test_the_grid_artefact_is_what_a_fresh_run_gives(sources):
    """The quickest example row of the grid benchmark, run again: the same grid (grids are deterministic)."""
    rows = sources.grids["examples"]
    row = min(rows, key=lambda r: r["seconds"])
    registry = default_registry()
    example = registry.load("example", row["example"])
    job = load_job_text(example.text, source=f"{row['example']}.toml", base_dir=DOCS, registry=registry,
                        name=row["example"])
    setup = prepare(job, registry)
    grid = registry.load("grid", row["generator"])().generate(
        GridRequest(surface=setup.surface, region=setup.region, strip=setup.strip, options=dict(row["options"])))
    report = grid.info["report"]
    assert (report["nodes"], list(report["node_shape"]), report["feasible"], report["iterations"]) == (
        row["nodes"], list(row["node_shape"]), row["feasible"], row["adaptation_steps"])
    assert round(report["worst_ratio"], 4) == row["worst_ratio"]
