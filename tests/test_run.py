"""``csfc run`` end to end: files, reproducibility, atomicity, G-code accepted by rs274."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from _gcode import require_rs274
from _jobs import SMALL_JOB, TIGHT_ZIGZAG_JOB


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    from csfc_core.drivers.cli import main

    folder = tmp_path_factory.mktemp("run")
    (folder / "small.toml").write_text(SMALL_JOB)
    assert main(["run", str(folder / "small.toml"), "--out", str(folder / "out")]) == 0
    return folder


EXPECTED = {"grid.npz", "grid.png", "toolpath.csv", "toolpath.png", "toolpath.cl", "small.ngc",
            "report.json", "report.html", "timing.json", "scallop.png"}


def test_run_writes_every_stage(small_run):
    out = small_run / "out"
    assert EXPECTED <= {p.name for p in out.iterdir()}
    report = json.loads((out / "report.json").read_text())
    assert report["grid"]["violating_pairs"] == 0
    assert report["path"]["cutting_length_mm"] > 0
    assert report["kinematics"]["segments_over_tolerance"] == 0
    assert report["verification"]["status"] == "done"
    # The scallop-driven grid and path finish every sample 0.5 mm or more inside the region
    # within the tolerance (+10 % for sampling), with no gouge deeper than the chord tolerance.
    judged = report["verification"]["judged"]
    assert judged["uncut_samples"] == 0 and judged["max_scallop_mm"] <= 1.1 * 0.2
    assert report["verification"]["max_gouge_mm"] <= 0.2 / 20
    assert report["verdict"]["status"] == "pass" and report["verdict"]["reasons"] == []


def test_tracks_a_strip_width_apart_keep_the_scallop_within_tolerance():
    """End to end, the largest verified scallop is within h (1 + scallop_slack) and near h.

    The grid is the coarsest whose neighbouring tracks are at most a strip width
    apart, so the scallop reaches close to h where the strip is narrowest: a
    strip model that overstates the width puts tracks too far apart there (the
    flat-end scallop grows with the square of the spacing), one that
    understates it leaves the scallop well under h everywhere.
    """
    from pathlib import Path

    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers.pipeline import run_job

    registry = default_registry()
    # The local strip model is the one under test: the swept strip never lets tracks be wider
    # apart than the tool swept over the surface allows, so it would hide a local model that
    # overstates the width wherever it measures.
    text = TIGHT_ZIGZAG_JOB.replace("scallop = 0.1", 'scallop = 0.1\nstrip = "local"')
    job = load_job_text(text, source="tight.toml", base_dir=Path("."), registry=registry)
    report = run_job(job, registry, plots=False).report
    verification, h = report["verification"], 0.1
    slack = verification["scallop_slack"]
    assert slack <= 0.1  # the documented allowance for the verifier's sampling
    judged = verification["judged"]
    assert judged["uncut_samples"] == 0 and verification["max_gouge_mm"] <= h / 20
    assert 0.8 * h <= judged["max_scallop_mm"] <= (1 + slack) * h
    assert verification["zones"]["inner"]["max_scallop_mm"] <= (1 + slack) * h
    assert report["verdict"]["status"] == "pass"


def test_csfc_on_the_small_job_passes_its_verdict(tmp_path, cli):
    (tmp_path / "small.toml").write_text(SMALL_JOB.replace('strategy = "zigzag"', 'strategy = "csfc"'))
    result = cli("run", tmp_path / "small.toml", "--out", tmp_path / "out")
    assert result.code == 0, result.err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["verdict"]["status"] == "pass"
    assert report["verification"]["judged"]["max_scallop_mm"] <= 1.1 * 0.2


def _csfc_path_report(strip: str) -> dict:
    from pathlib import Path

    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers.pipeline import run_job

    registry = default_registry()
    text = SMALL_JOB.replace('strategy = "zigzag"', 'strategy = "csfc"').replace(
        "scallop = 0.2", f'scallop = 0.2\nstrip = "{strip}"')
    job = load_job_text(text, source="small.toml", base_dir=Path("."), registry=registry)
    return run_job(job, registry, until="path", plots=False).report


def test_csfc_reports_the_centre_pairs_its_grid_did_not_check():
    # With the local strip model the grid is feasible between its nodes, not between the cell
    # centres CSFC runs through (the centre pair astride the bump's top is 1.016 T; the nodes at
    # most 0.954 T), and the path report says so. The swept strip, narrower across the bump's top,
    # leaves no such pair.
    local = _csfc_path_report("local")
    assert local["grid"]["violating_pairs"] == 0 and local["grid"]["worst_ratio"] < 1
    assert local["path"]["cc_violating_pairs"] > 0 and local["path"]["cc_worst_ratio"] > 1
    swept = _csfc_path_report("swept")
    assert swept["path"]["cc_violating_pairs"] == 0 and swept["path"]["cc_worst_ratio"] <= 1


def test_same_job_gives_identical_files(small_run, tmp_path):
    from csfc_core.drivers.cli import main

    assert main(["run", str(small_run / "small.toml"), "--out", str(tmp_path / "again")]) == 0
    for name in EXPECTED - {"timing.json"}:
        assert (tmp_path / "again" / name).read_bytes() == (small_run / "out" / name).read_bytes(), name


def test_toolpath_csv_matches_report(small_run):
    rows = np.genfromtxt(small_run / "out" / "toolpath.csv", delimiter=",", names=True)
    feed = rows["kind"][1:] == 2
    xyz = np.column_stack([rows["x"], rows["y"], rows["z"]])
    length = np.linalg.norm(np.diff(xyz, axis=0), axis=1)[feed].sum()
    report = json.loads((small_run / "out" / "report.json").read_text())
    assert length == pytest.approx(report["path"]["cutting_length_mm"], rel=1e-5)


def test_linuxcnc_program_is_accepted_by_rs274(small_run, tmp_path):
    require_rs274()
    env = dict(os.environ, HOME=str(tmp_path))
    proc = subprocess.run(["rs274", "-g", str(small_run / "out" / "small.ngc"), str(tmp_path / "out.canon")],
                          capture_output=True, text=True, env=env, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    canon = (tmp_path / "out.canon").read_text()
    assert "STRAIGHT_FEED" in canon and "error" not in proc.stderr.lower().replace("executing", "")


def test_failed_run_keeps_the_previous_good_files(small_run, tmp_path, cli):
    out = tmp_path / "keep"
    shutil.copytree(small_run / "out", out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = tmp_path / "small.toml"
    bad.write_text(SMALL_JOB.replace("radius = 3.0", "radius = 3.0\ncorner_radius = 1.0"))
    result = cli("run", bad, "--out", out)
    assert result.code == 2 and result.err.startswith("error: ")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_until_grid_stops_there(small_run, tmp_path, cli):
    result = cli("run", small_run / "small.toml", "--out", tmp_path / "g", "--until", "grid")
    assert result.code == 0, result
    assert {p.name for p in (tmp_path / "g").iterdir()} == {"grid.npz", "grid.png", "report.json", "report.html", "timing.json"}


def test_grid_command(small_run, tmp_path, cli):
    result = cli("grid", small_run / "small.toml", "--out", tmp_path / "g2")
    assert result.code == 0, result
    assert (tmp_path / "g2" / "grid.npz").exists()


def test_verify_command_reads_the_cl_file_back(small_run, tmp_path, cli):
    report = json.loads((small_run / "out" / "report.json").read_text())["verification"]
    result = cli("verify", small_run / "small.toml", small_run / "out" / "toolpath.cl", "--out", tmp_path / "v")
    assert result.code == 0, result
    again = json.loads((tmp_path / "v" / "verify.json").read_text())
    # CLDATA keeps 4 decimals: the same path, verified again, gives the same figures.
    assert again["max_scallop_mm"] == pytest.approx(report["max_scallop_mm"], rel=0.02, abs=1e-3)
    assert again["max_gouge_mm"] == pytest.approx(report["max_gouge_mm"], abs=2e-3)
    assert (tmp_path / "v" / "scallop.png").exists()


def test_verify_catches_a_lowered_tool(small_run, tmp_path, cli):
    import re

    text = (small_run / "out" / "toolpath.cl").read_text()

    def lower(match):
        x, y, z, rest = match.group(1), match.group(2), float(match.group(3)), match.group(4)
        return f"GOTO/{x}, {y}, {z - 0.2:.4f}, {rest}"

    lowered = re.sub(r"GOTO/([-\d.]+), ([-\d.]+), ([-\d.]+), (.*)", lower, text)
    (tmp_path / "low.cl").write_text(lowered)
    result = cli("verify", small_run / "small.toml", tmp_path / "low.cl", "--out", tmp_path / "v")
    assert result.code == 3, result
    assert result.err.startswith("error: out of tolerance: ") and "deeper than the chord tolerance 0.01 mm" in result.err
    verified = json.loads((tmp_path / "v" / "verify.json").read_text())
    assert verified["max_gouge_mm"] == pytest.approx(0.2, abs=0.03)
    assert verified["verdict"]["status"] == "fail"


def test_verify_rejects_a_missing_cl_file(small_run, tmp_path, cli):
    result = cli("verify", small_run / "small.toml", tmp_path / "none.cl")
    assert result.code == 2 and "none.cl: cannot read CL file" in result.err
