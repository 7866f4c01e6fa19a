"""Job size: an estimate before the heavy stages, [limits] that refuse a job at once, Ctrl-C leaves nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from _jobs import BASE_JOB, SMALL_JOB

HUGE = [
    (BASE_JOB.replace("scallop = 0.1", "scallop = 1e-9"), "tolerance.scallop", "grid nodes"),
    (BASE_JOB.replace("radius = 3.0", "radius = 1e-9"), "cutter.radius", "grid nodes"),
    (BASE_JOB + '\n[grid]\ngenerator = "harmonic"\nshape = [200000, 200000]\n', "grid.shape", "4e+10 grid nodes"),
]


def csfc(*args: str, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "csfc_core", *args], capture_output=True, text=True,
                          timeout=timeout, **kwargs)


@pytest.mark.parametrize("text, field, needs", HUGE, ids=["scallop-1e-9", "radius-1e-9", "shape-200000"])
def test_a_unit_typo_is_refused_before_any_heavy_work(tmp_path, text, field, needs):
    (tmp_path / "job.toml").write_text(text)
    proc = csfc("run", str(tmp_path / "job.toml"), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {tmp_path / 'job.toml'}: {field}: this job needs about ")
    assert needs in lines[0] and "raise limits.max_" in lines[0]
    assert not (tmp_path / "out").exists()


def test_the_estimate_is_in_the_report_and_under_debug(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    proc = csfc("--debug", "run", str(tmp_path / "small.toml"), "--out", str(tmp_path / "out"), "--until", "strip")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("estimate: ") and " grid nodes, " in proc.stderr
    estimate = json.loads((tmp_path / "out" / "report.json").read_text())["estimate"]
    # A 30 x 30 mm bump: the area is a little over 900 mm2; a 6 mm flat end's strips are at most 6 mm
    # wide (measured along the curved surface: up to 1 % more).
    assert 900.0 < estimate["area_mm2"] < 960.0
    assert 0 < estimate["strip_width_mm"][0] <= estimate["strip_width_mm"][1] <= 6.0 * 1.01
    assert estimate["area_mm2"] / 36.0 < estimate["nodes"] < estimate["poses"]


def test_a_job_just_under_a_limit_runs_and_just_over_is_refused(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    assert csfc("run", str(tmp_path / "small.toml"), "--out", str(tmp_path / "e"), "--until", "strip").returncode == 0
    nodes = json.loads((tmp_path / "e" / "report.json").read_text())["estimate"]["nodes"]
    for factor, code in ((1.01, 0), (0.99, 2)):
        text = SMALL_JOB + f"\n[limits]\nmax_nodes = {nodes * factor!r}\n"
        (tmp_path / f"{factor}.toml").write_text(text)
        proc = csfc("run", str(tmp_path / f"{factor}.toml"), "--out", str(tmp_path / f"o{factor}"), "--until", "grid")
        assert proc.returncode == code, proc.stderr
    assert "tolerance.scallop: this job needs about" in proc.stderr


def test_ctrl_c_exits_130_and_writes_nothing(tmp_path):
    (tmp_path / "job.toml").write_text(BASE_JOB)  # Example 1 kind: tens of seconds
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "csfc_core", "run", str(tmp_path / "job.toml"), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(4.0)  # well into the grid stage
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "error: interrupted; no file was written"
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("kind, radius", [("flat", 10.0), ("flat", 40.0), ("ball", 15.0)])
def test_a_cutter_too_big_for_the_surface_is_input_not_an_internal_error(tmp_path, kind, radius):
    # Example 1's ridge is concave with radii down to about 9 mm: no inclination avoids gouging.
    text = BASE_JOB.replace('kind = "flat"', f'kind = "{kind}"').replace("radius = 3.0", f"radius = {radius}")
    (tmp_path / "job.toml").write_text(text)
    proc = csfc("run", str(tmp_path / "job.toml"), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert line.startswith(f"error: {tmp_path / 'job.toml'}: cutter.radius: the cutter gouges at ") and "internal" not in line
    tightest = float(line.rsplit("use a tool radius below ", 1)[1].split()[0])
    assert 8.0 < tightest < radius


def test_a_grid_pair_without_a_strip_names_the_gouge():
    """Where no gouge-free pose exists the strip width is NaN: the grid asks the strip model why."""
    import numpy as np

    from csfc_core.contracts.errors import InputError
    from csfc_grids.control import evaluate_pairs

    class NoStripHere:
        def chord(self, a, b):
            return np.linalg.norm(b - a, axis=-1)

        def spacing_limit(self, a, b):
            return np.where(a[:, 0] > 0.5, np.nan, 1.0)

        def check_gouge_free(self, u, v):
            raise InputError(f"the cutter gouges at (u, v) = ({u[0]:g}, {v[0]:g})", field="cutter.radius")

    a = np.array([[[0.0, 0.0]], [[0.6, 0.0]]])
    b = a + [0.1, 0.0]
    with pytest.raises(InputError, match=r"cutter.radius: the cutter gouges at \(u, v\) = \(0.65, 0\)"):
        evaluate_pairs(a, b, np.ones((2, 1), bool), NoStripHere())
