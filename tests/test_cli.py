"""The command line: exit codes, one-line errors, examples, plugin listing."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import csfc_core


def test_version(cli):
    result = cli("--version")
    assert result.code == 0 and result.out.strip() == f"csfc {csfc_core.__version__}"


def test_plugins_table_lists_kinds_and_packages(cli):
    result = cli("plugins")
    assert result.code == 0
    for kind in ("surface", "grid", "path", "post", "machine", "verifier"):
        assert f"{kind} plugins" in result.out
    assert "expression" in result.out and "csfc (csfc_surfaces.expression)" in result.out


def test_plugins_json_shape(cli):
    result = cli("plugins", "--json")
    listing = json.loads(result.out)
    for kind in ("surface", "grid", "path", "post", "machine", "verifier"):
        assert isinstance(listing[kind], list)
    expression = [item for item in listing["surface"] if item["name"] == "expression"]
    assert expression and expression[0]["module"] == "csfc_surfaces.expression"


def test_example_list_and_print(cli):
    listing = cli("example")
    assert listing.code == 0
    for name in ("unimodal", "pocket", "blade"):
        assert name in listing.out
    text = cli("example", "unimodal").out
    job = tomllib.loads(text)
    # The paper's Example 1, exactly.
    assert job["surface"] == {
        "kind": "expression", "x": "100*u - 50", "y": "100*v - 50",
        "z": "10*exp(-40*(2*u - 0.5 - v)**2) - 15", "u": [0.0, 1.0], "v": [0.0, 1.0],
    }
    assert job["cutter"] == {"kind": "flat", "radius": 3.0}
    assert job["tolerance"] == {"scallop": 0.1}


def test_examples_are_valid_jobs(tmp_path):
    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry

    registry = default_registry()
    for name in registry.names("example"):
        example = registry.load("example", name)
        job = load_job_text(example.text, source=f"{name}.toml", base_dir=tmp_path, registry=registry, name=name)
        assert job.scallop > 0


def test_example_out_writes_the_job(cli, tmp_path):
    result = cli("example", "pocket", "--out", tmp_path / "ex")
    assert result.code == 0
    assert tomllib.loads((tmp_path / "ex" / "pocket.toml").read_text())["cutter"]["kind"] == "flat"


def test_unknown_example(cli):
    result = cli("example", "teapot")
    assert result.code == 2 and result.err.startswith("error: ") and "teapot" in result.err


def test_usage_errors_are_one_line(cli):
    for args in (["run"], ["run", "job.toml"], ["frobnicate"], ["run", "j.toml", "--out", "o", "--until", "moon"]):
        result = cli(*args)
        assert result.code == 2, (args, result)
        lines = result.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, result)


def test_missing_job_file(cli, tmp_path):
    result = cli("run", tmp_path / "nope.toml", "--out", tmp_path / "o")
    assert result.code == 2 and "nope.toml: job file not found" in result.err
    assert not (tmp_path / "o").exists()


def test_installed_command_runs():
    proc = subprocess.run([sys.executable, "-m", "csfc_core", "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("csfc ")
