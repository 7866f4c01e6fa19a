"""``csfc compare``: every cell a verified run with its own folder; tables, plots, determinism, failures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _jobs import BUMP_JOB
from csfc_core.drivers.compare import cell_jobs, grid_key, matrix, read_csv, run_compare
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.stages.verdict import summary

#: A 20 x 20 mm gentle bump, coarse tolerance, iso-parametric grid: a cell runs in about a second.
JOB = BUMP_JOB + """\

[compare]
grids = ["iso-parametric"]
strategies = ["zigzag", "csfc", "spiral"]
"""

CELL_FILES = {"toolpath.cl", "report.json", "report.html", "grid.png", "toolpath.png", "scallop.png", "grid.npz", "small.ngc"}


def job_of(text: str = JOB, tmp: Path | None = None):
    return load_job_text(text, source="small.toml", base_dir=tmp or Path("."), registry=default_registry(), name="small")


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    rows = run_compare(job_of(), default_registry(), out, processes=2)  # two grid groups, two processes
    return out, rows


def test_every_cell_is_a_verified_run_with_its_own_files(compared):
    out, rows = compared
    assert {"compare.json", "compare.md", "compare.csv", "compare_lengths.png", "report.html", "timing.json"} <= {
        p.name for p in out.iterdir()
    }
    assert [r["folder"] for r in rows] == ["iso-parametric-zigzag", "iso-parametric-csfc", "iso-parametric-spiral"]
    for row in rows:
        folder = out / row["folder"]
        assert CELL_FILES <= {p.name for p in folder.iterdir()}, row["folder"]
        assert not (folder / "timing.json").exists()
        report = json.loads((folder / "report.json").read_text())
        assert report["verification"]["status"] == "done"
        assert report["path"]["strategy"] == row["strategy"]
        assert row["status"] == summary(report["verdict"]) and row["verified"]
        assert row["status"].split(":")[0] in ("pass", "fail")
        assert row["max_scallop_mm"] == report["verification"]["max_scallop_mm"]
        assert row["max_gouge_mm"] == report["verification"]["max_gouge_mm"]
        assert 0.0 <= row["uncut_fraction"] <= 1.0 and row["p99_scallop_mm"] <= row["max_scallop_mm"]
        length = report["path"]["cutting_length_mm"] + report["path"]["other_length_mm"]
        assert row["path_length_mm"] == pytest.approx(length)
        # Machining time: never faster than the cutting length at the full feed.
        assert row["machining_time_s"] >= 60.0 * report["path"]["cutting_length_mm"] / 1000.0


def test_table_files_agree(compared):
    out, rows = compared
    summary = json.loads((out / "compare.json").read_text())
    bound = summary["lower_bound"]["lower_bound_mm"]
    assert bound > 0
    for row in summary["cells"]:
        assert row["ratio_to_bound"] == pytest.approx(row["path_length_mm"] / bound)
        assert "compute_s" not in row
    text = (out / "compare.csv").read_text()
    table = read_csv(text)
    # What was asked and the verdict come first, as comment lines.
    assert text.startswith("# job: small\n# surface: expression") and "# cutter: flat end, r = 3 mm" in text
    assert f"# verdict: {summary['verdict']['passed']} of 3 passed" in text
    assert [t["folder"] for t in table] == [r["folder"] for r in rows]
    for t, r in zip(table, rows):
        assert float(t["path_length_mm"]) == pytest.approx(r["path_length_mm"], rel=1e-9)
        assert float(t["machining_time_s"]) == pytest.approx(r["machining_time_s"], rel=1e-9)
        assert int(t["turns"]) == r["turns"] and int(t["retracts"]) == r["retracts"]
    md = (out / "compare.md").read_text()
    assert md.count("\n| iso-parametric |") == 3 and "timing.json" in md
    # What was asked, then the verdict, then the table; the diagnostics collapsed at the end.
    order = [md.index(h) for h in ("## What was asked", "## Verdict", "## Results", "<details>")]
    assert order == sorted(order)
    for key in ("surface", "region", "cutter", "tolerance", "lead and tilt", "machine", "csfc"):
        assert f"- {key}: {summary['asked'][key]}" in md, key
    assert summary["asked"]["tolerance"].startswith("scallop h = 0.2 mm")
    assert summary["verdict"]["of"] == 3 and summary["verdict"]["passed"] == sum(r["status"] == "pass" for r in rows)
    for folder, status in summary["verdict"]["not_passed"].items():
        assert f"- {folder}: {status}" in md
    # The page's budget: 3 MB for Example 1's 15 cells, 200 kB a cell (every picture with a caption).
    page = (out / "report.html").read_text()
    assert len(page) <= 200_000 * len(rows) and page.count("<figcaption>") == page.count("<img ")
    timing = json.loads((out / "timing.json").read_text())
    assert set(timing["cells"]) == {r["folder"] for r in rows}
    assert all(t["compute_s"] > 0 for t in timing["cells"].values())


def test_cells_with_equal_grid_sections_share_one_grid(compared):
    out, _ = compared
    assert (out / "iso-parametric-csfc" / "grid.npz").read_bytes() == (out / "iso-parametric-spiral" / "grid.npz").read_bytes()
    # The zigzag cell asked for a one-direction grid: constrained across its tracks only, so fewer nodes.
    reports = {c: json.loads((out / c / "report.json").read_text())["grid"] for c in ("iso-parametric-zigzag", "iso-parametric-csfc")}
    assert reports["iso-parametric-zigzag"]["nodes"] != reports["iso-parametric-csfc"]["nodes"]
    jobs = cell_jobs(job_of(), default_registry(), matrix(job_of(), default_registry(), None, None))
    assert len({grid_key(j) for j in jobs}) == 2


def test_same_job_gives_identical_files_serial_or_parallel(compared, tmp_path):
    out, _ = compared
    again = tmp_path / "again"
    run_compare(job_of(), default_registry(), again, processes=1)
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for name in files:
        if name.name != "timing.json":
            assert (again / name).read_bytes() == (out / name).read_bytes(), name


def test_a_failing_cell_is_reported_in_its_row(tmp_path, monkeypatch):
    from csfc_core.contracts.errors import InputError as Bad
    from csfc_paths.spiral import SpiralStrategy
    from csfc_paths.zigzag import ZigzagStrategy

    def broken(self, request):
        raise RuntimeError("deliberately broken strategy")

    def refuses(self, request):
        raise Bad("cannot plan this region", field="path")

    monkeypatch.setattr(SpiralStrategy, "plan", broken)
    monkeypatch.setattr(ZigzagStrategy, "plan", refuses)
    rows = run_compare(job_of(), default_registry(), tmp_path, processes=1)
    by = {r["strategy"]: r for r in rows}
    assert by["csfc"]["status"].split(":")[0] in ("pass", "fail") and by["csfc"]["path_length_mm"] > 0
    assert by["spiral"]["status"] == "internal error: RuntimeError: deliberately broken strategy"
    assert "RuntimeError" in (tmp_path / "iso-parametric-spiral" / "error.txt").read_text()
    assert by["zigzag"]["status"] == "error: small.toml: path: cannot plan this region"
    assert "path_length_mm" not in by["zigzag"]
    table = (tmp_path / "compare.md").read_text()
    assert "deliberately broken strategy" in table and "cannot plan this region" in table
    page = (tmp_path / "report.html").read_text()
    assert "1 of 3 passed" in page or "0 of 3 passed" in page
    assert page.index("deliberately broken strategy") < page.index("<h2>results</h2>")  # in the verdict, before the table


def test_cell_options_are_checked_before_anything_runs(tmp_path):
    with_options = JOB + '\n[compare.grid_options]\n"iso-parametric-zigzag" = { direction = "v" }\n'
    bad_key = with_options + '"iso-parametric-zigzzag" = { direction = "v" }\n'
    with pytest.raises(InputError, match=r"compare\.grid_options\.iso-parametric-zigzzag: .*did you mean 'iso-parametric-zigzag'"):
        run_compare(job_of(bad_key), default_registry(), tmp_path / "a")
    bad_value = with_options.replace('{ direction = "v" }', '{ direction = "w" }')
    with pytest.raises(InputError, match=r"grid\.direction: .*in cell iso-parametric-zigzag"):
        run_compare(job_of(bad_value), default_registry(), tmp_path / "b")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_path_options_follow_the_strategy():
    text = JOB.replace('[grid]\ngenerator = "iso-parametric"', '[grid]\ngenerator = "iso-parametric"\n\n[path]\nstrategy = "spiral"\ninward = false')
    text += '\n[compare.path_options]\nzigzag = { direction = "u" }\n'
    job = job_of(text)
    cells = matrix(job, default_registry(), None, ["zigzag", "spiral", "csfc"])
    jobs = {c.strategy: j for c, j in zip(cells, cell_jobs(job, default_registry(), cells))}
    assert jobs["zigzag"]["path"]["direction"] == "u"
    assert jobs["zigzag"]["grid"]["direction"] == "u"  # the grid follows the tracks
    assert jobs["spiral"]["path"]["inward"] is False  # the job's own options for its own strategy
    assert "inward" not in jobs["csfc"]["path"]  # ...and not for another strategy


def test_cli_compare(cli, tmp_path):
    job = tmp_path / "small.toml"
    job.write_text(JOB)
    result = cli("compare", job, "--out", tmp_path / "out", "--strategies", "zigzag", "--processes", "1")
    assert result.code == 0, result  # the bump's zigzag passes its verdict
    assert "iso-parametric" in result.out and "1 cell folders" in result.out
    lines = result.out.splitlines()
    assert lines[0] == "[1/1] iso-parametric-zigzag: pass" + lines[0].split("pass", 1)[1]  # one line per finished cell
    assert lines[1] == "csfc compare: small" and "  cutter: flat end, r = 3 mm" in lines
    assert all(len(line) <= 80 for line in lines if not line.startswith(("wrote", "  surface")))
    assert "1 of 1 cells passed." in lines
    assert (tmp_path / "out" / "iso-parametric-zigzag" / "toolpath.cl").exists()
    coarse = tmp_path / "coarse.toml"
    coarse.write_text(JOB.replace('generator = "iso-parametric"', 'generator = "iso-parametric"\nshape = [3, 3]'))
    failed = cli("compare", coarse, "--out", tmp_path / "coarse", "--strategies", "zigzag", "--processes", "1")
    assert failed.code == 3, failed
    assert failed.err.startswith("error: out of tolerance: 1 of 1 cells failed (iso-parametric-zigzag)")
    assert "fail: max scallop" in (tmp_path / "coarse" / "compare.md").read_text()
    bad = cli("compare", job, "--out", tmp_path / "bad", "--grids", "isoparametric")
    assert bad.code == 2 and bad.err.startswith("error: ") and "isoparametric" in bad.err
