"""Issue 13: grid and path agree by construction. A path strategy declares the grid families it
feeds along (PathStrategy.grid_direction); a job that leaves [grid] direction unset gets that
grid, compare uses the same rule with no per-cell grid options, and a contradicting job is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _jobs import SMALL_JOB
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import PathStrategy
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import steps
from csfc_core.drivers.compare import Cell, cell_jobs, grid_key

REGISTRY = default_registry()


def job_of(text: str):
    return load_job_text(text, source="job.toml", base_dir=Path("."), registry=REGISTRY)


def with_path(strategy: str, grid_direction: str | None = None, path_direction: str | None = None) -> str:
    text = SMALL_JOB.replace('strategy = "zigzag"', f'strategy = "{strategy}"')
    if path_direction is not None:
        text = text.replace(f'strategy = "{strategy}"', f'strategy = "{strategy}"\ndirection = "{path_direction}"')
    if grid_direction is not None:
        text = text.replace('generator = "iso-parametric"', f'generator = "iso-parametric"\ndirection = "{grid_direction}"')
    return text


@pytest.mark.parametrize("strategy, path_direction, expected", [
    ("zigzag", None, "v"), ("zigzag", "u", "u"), ("zigzag", "v", "v"),
    ("csfc", None, "both"), ("hilbert", None, "both"), ("adaptive-sfc", None, "both"), ("spiral", None, "both"),
    ("iso-scallop", None, "v"), ("iso-scallop", "u", "u"),
])
def test_an_unset_grid_direction_is_the_paths(strategy, path_direction, expected):
    assert steps.grid_options(job_of(with_path(strategy, path_direction=path_direction)), REGISTRY)["direction"] == expected


def test_the_plain_zigzag_job_gets_the_grid_of_its_tracks():
    """The grid made with no grid option is the one-direction grid that `direction = "v"` asks for,
    not the both-families grid: fewer tracks' worth of nodes across, finer along."""
    def grid(text):
        return steps.make_grid(steps.prepare(job_of(text), REGISTRY), REGISTRY)

    plain = grid(with_path("zigzag"))
    explicit = grid(with_path("zigzag", grid_direction="v"))
    both = grid(with_path("zigzag", grid_direction="both"))
    np.testing.assert_array_equal(plain.U, explicit.U)
    np.testing.assert_array_equal(plain.V, explicit.V)
    assert plain.U.shape != both.U.shape


@pytest.mark.parametrize("strategy, grid_direction, path_direction", [
    ("zigzag", "u", None),  # tracks along v on a grid constrained between v-neighbours only
    ("zigzag", "v", "u"),
    ("csfc", "v", None),  # a space-filling path on a one-direction grid
    ("hilbert", "u", None),
])
def test_a_contradicting_grid_direction_is_refused(strategy, grid_direction, path_direction):
    job = job_of(with_path(strategy, grid_direction=grid_direction, path_direction=path_direction))
    with pytest.raises(InputError) as err:
        steps.grid_options(job, REGISTRY)
    assert err.value.field == "grid.direction"
    assert f'is "{grid_direction}"' in err.value.reason and strategy in err.value.reason


def test_a_both_families_grid_is_allowed_under_a_zigzag():
    job = job_of(with_path("zigzag", grid_direction="both"))
    assert steps.grid_options(job, REGISTRY)["direction"] == "both"


def test_run_refuses_a_contradiction_before_any_file(tmp_path, cli):
    job = tmp_path / "job.toml"
    job.write_text(with_path("csfc", grid_direction="v"))
    result = cli("run", job, "--out", tmp_path / "out")
    assert result.code == 2
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "grid.direction" in lines[0]
    assert not (tmp_path / "out").exists()


def test_compare_cells_follow_their_paths_and_share_only_equal_grids():
    text = with_path("zigzag") + '\n[compare]\ngrids = ["iso-parametric"]\nstrategies = ["zigzag", "csfc", "hilbert"]\n'
    job = job_of(text)
    cells = [Cell("iso-parametric", s) for s in ("zigzag", "csfc", "hilbert")]
    jobs = cell_jobs(job, REGISTRY, cells)
    assert [j.sections["grid"]["direction"] for j in jobs] == ["v", "both", "both"]
    keys = [grid_key(j) for j in jobs]
    assert keys[0] != keys[1] and keys[1] == keys[2]


def test_a_third_party_strategy_feeds_both_families_unless_it_says_otherwise():
    class Mine(PathStrategy):
        name = "mine"

        def plan(self, request):  # pragma: no cover - never planned here
            raise NotImplementedError

    assert Mine().grid_direction({}) == "both"


def test_the_example_compare_has_no_per_cell_grid_options():
    text = REGISTRY.load("example", "unimodal").text
    assert "grid_options" not in text
    job = load_job_text(text, source="unimodal.toml", base_dir=Path("."), registry=REGISTRY, name="unimodal")
    cells = [Cell(g, s) for g in ("iso-parametric", "harmonic") for s in ("zigzag", "csfc")]
    directions = [j.sections["grid"]["direction"] for j in cell_jobs(job, REGISTRY, cells)]
    assert directions == ["v", "both", "v", "both"]
