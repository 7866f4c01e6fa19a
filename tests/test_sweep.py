"""``csfc sweep``: cartesian product of parameter lists, local pool or Dask, one table."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from _jobs import BUMP_JOB
from csfc_core.contracts.errors import InputError, NotAvailableError
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.sweep import load_sweep, run_sweep

#: Tiny and unverified: a point takes a fraction of a second.
JOB = BUMP_JOB + """\

[path]
strategy = "spiral"
inward = false

[verify]
enabled = false
"""

SWEEP = """\
[sweep]
job = "job.toml"
processes = 2
scallop = [0.2, 0.4]
strategy = ["zigzag", "spiral"]
cutter.radius = [3.0, 4.0]
"""


def write(folder: Path, sweep: str = SWEEP, job: str = JOB) -> Path:
    (folder / "job.toml").write_text(job)
    (folder / "sweep.toml").write_text(sweep)
    return folder / "sweep.toml"


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    spec = load_sweep(write(folder), default_registry())
    rows = run_sweep(spec, folder / "out")
    return folder, rows


def test_points_are_the_cartesian_product_in_file_order(local):
    _, rows = local
    assert len(rows) == 8
    assert [(r["scallop"], r["strategy"], r["cutter.radius"]) for r in rows][:3] == [
        (0.2, "zigzag", 3.0), (0.2, "zigzag", 4.0), (0.2, "spiral", 3.0)]
    assert [r["folder"] for r in rows] == [f"{i:03d}" for i in range(8)]
    # The job turns verification off: its points ran, unverified.
    assert all(r["status"] == "unverified: verification skipped (--no-verify or [verify] enabled = false)" for r in rows)


def test_each_point_runs_its_own_job(local):
    folder, rows = local
    for r in rows:
        report = json.loads((folder / "out" / r["folder"] / "report.json").read_text())
        assert report["path"]["strategy"] == r["strategy"]
        assert report["verification"]["status"] == "skipped"
        assert r["path_length_mm"] == pytest.approx(report["path"]["cutting_length_mm"] + report["path"]["other_length_mm"])
        assert r["ratio_to_bound"] == pytest.approx(r["path_length_mm"] / r["lower_bound_mm"])
        assert (folder / "out" / r["folder"] / "toolpath.cl").exists()
    # A coarser tolerance never needs a longer path (same strategy and cutter). A bigger flat end
    # may: it needs a larger lead on the bump's concave foot, which narrows its strip (the
    # spiral's iso-parametric grid: 171.8 mm at r = 4 against 161.7 mm at r = 3).
    by = {(r["scallop"], r["strategy"], r["cutter.radius"]): r["path_length_mm"] for r in rows}
    for strategy in ("zigzag", "spiral"):
        for radius in (3.0, 4.0):
            assert by[(0.4, strategy, radius)] <= by[(0.2, strategy, radius)]


def test_table_files_and_plot(local):
    folder, rows = local
    out = folder / "out"
    assert {"sweep.json", "sweep.md", "sweep.csv", "sweep.png", "report.html", "timing.json"} <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["parameters"]["cutter.radius"] == {"key": "cutter.radius", "values": [3.0, 4.0]}
    assert summary["parameters"]["scallop"]["key"] == "tolerance.scallop"
    assert [r["path_length_mm"] for r in summary["rows"]] == [r["path_length_mm"] for r in rows]
    from csfc_core.drivers.compare import read_csv

    text = (out / "sweep.csv").read_text()
    table = read_csv(text)
    assert text.startswith("# job: ") and "# swept: tolerance.scallop = " in text
    assert [float(t["scallop"]) for t in table] == [r["scallop"] for r in rows]
    assert all("compute" not in key for key in table[0])
    assert (out / "sweep.png").read_bytes().startswith(b"\x89PNG")
    assert set(json.loads((out / "timing.json").read_text())["points"]) == {r["folder"] for r in rows}


def _same_results(a: Path, b: Path) -> None:
    for name in ("sweep.json", "sweep.md", "sweep.csv", "sweep.png", "report.html", "003/report.json", "003/toolpath.cl"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_serial_run_gives_the_same_files(local, tmp_path):
    folder, _ = local
    spec = load_sweep(folder / "sweep.toml", default_registry())
    run_sweep(spec, tmp_path / "serial", processes=1)
    _same_results(folder / "out", tmp_path / "serial")


def test_dask_local_cluster_gives_the_same_table(local, tmp_path):
    distributed = pytest.importorskip("distributed")
    folder, _ = local
    spec = load_sweep(folder / "sweep.toml", default_registry())
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_sweep(spec, tmp_path / "dask", dask=cluster.scheduler_address)
    _same_results(folder / "out", tmp_path / "dask")


def test_dask_without_the_extra_is_one_clear_error(tmp_path, monkeypatch, cli):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if not installed
    spec = load_sweep(write(tmp_path), default_registry())
    with pytest.raises(NotAvailableError, match=r"'dask' extra"):
        run_sweep(spec, tmp_path / "out", dask="tcp://127.0.0.1:8786")
    result = cli("sweep", tmp_path / "sweep.toml", "--out", tmp_path / "out", "--dask", "tcp://127.0.0.1:8786")
    assert result.code == 2 and result.err.count("\n") == 1 and "csfc[dask]" in result.err
    assert not (tmp_path / "out").exists()


def test_plugin_change_drops_the_old_plugins_options(tmp_path):
    spec = load_sweep(write(tmp_path, '[sweep]\njob = "job.toml"\nstrategy = ["spiral", "csfc"]\n'), default_registry())
    spiral, sfc = spec.points
    assert spiral["path"]["inward"] is False
    assert sfc.plugin_name("path") == "csfc" and "inward" not in sfc["path"]


@pytest.mark.parametrize(
    "sweep, message",
    [
        ('[sweep]\njob = "job.toml"\nscalop = [0.1]\n', r"sweep\.toml: sweep\.scalop: .*did you mean 'scallop'"),
        ('[sweep]\njob = "job.toml"\nscallop = 0.1\n', r"sweep\.toml: sweep\.scallop: must be a non-empty list"),
        ('[sweep]\njob = "job.toml"\nscallop = []\n', r"sweep\.scallop: must be a non-empty list"),
        ('[sweep]\njob = "job.toml"\ncutter.radius = [3.0, -3.0]\n', r"sweep\.toml: sweep\.cutter\.radius: must be > 0, got -3"),
        ('[sweep]\njob = "job.toml"\ncutter.radios = [3.0]\n', r"sweep\.toml: sweep\.cutter\.radios: unknown key"),
        ('[sweep]\njob = "job.toml"\nstrategy = ["zigzag", "cfsc"]\n', r"sweep\.strategy: no path plugin named 'cfsc'"),
        ('[sweep]\njob = "job.toml"\ncompare.processes = [1]\n', r"sweep\.compare: is not a job section that can be swept"),
        ('[sweep]\njob = "job.toml"\nscallop = [0.1]\ntolerance.scallop = [0.2]\n', r"sweeps tolerance\.scallop twice"),
        ('[sweep]\njob = "job.toml"\n', r"sweep\.toml: sweep: names no parameter"),
        ('[sweep]\nscallop = [0.1]\n', r"sweep\.toml: sweep\.job: is required"),
        ('[sweep]\njob = "nope.toml"\nscallop = [0.1]\n', r"sweep\.job: no job file 'nope\.toml'"),
        ('[sweep]\njob = "job.toml"\nprocesses = 0\nscallop = [0.1]\n', r"sweep\.processes: must be >= 1"),
        ('[sweep]\njob = "job.toml"\nx = "radius"\nscallop = [0.1]\n', r"sweep\.x: is not one of the swept parameters"),
        ('[sweeps]\njob = "job.toml"\n', r"sweep\.toml: sweeps: unknown section \(did you mean 'sweep'\?\)"),
        ('[sweep\n', r"sweep\.toml: invalid TOML"),
    ],
)
def test_bad_sweep_files_name_file_field_and_reason(tmp_path, monkeypatch, sweep, message):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, sweep)
    with pytest.raises(InputError, match=message):
        load_sweep("sweep.toml", default_registry())


def test_example_as_base_job(tmp_path):
    (tmp_path / "s.toml").write_text('[sweep]\njob = "unimodal"\nscallop = [0.1, 0.2]\nlead = [1.0]\n')
    spec = load_sweep(tmp_path / "s.toml", default_registry())
    assert spec.job.name == "unimodal" and [p.scallop for p in spec.points] == [0.1, 0.2]
    assert all(p["orientation"]["lead"] == 1.0 for p in spec.points)


def test_cli_sweep(cli, tmp_path):
    sweep = write(tmp_path, '[sweep]\njob = "job.toml"\nprocesses = 1\nbound = false\nstrategy = ["zigzag", "spiral"]\n')
    result = cli("sweep", sweep, "--out", tmp_path / "out")
    assert result.code == 0, result
    assert "zigzag" in result.out and "2 point folders" in result.out
    lines = result.out.splitlines()
    # Piped: one line per finished point, then what was asked, the table (80 columns), the verdicts.
    assert [line.split(":")[0] for line in lines[:2]] == ["[1/2] 000", "[2/2] 001"]
    assert lines[2].startswith("csfc sweep: ") and any(line.startswith("  swept: path.strategy = zigzag, spiral") for line in lines)
    assert all(len(line) <= 80 for line in lines if not line.startswith(("wrote", "  surface")))
    assert any(line.endswith("of 2 points passed.") for line in lines)
    rows = json.loads((tmp_path / "out" / "sweep.json").read_text())["rows"]
    assert [r["strategy"] for r in rows] == ["zigzag", "spiral"] and "ratio_to_bound" not in rows[0]
