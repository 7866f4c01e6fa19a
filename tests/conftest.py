"""Shared fixtures: run the CLI in-process, write job files."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

import os

from hypothesis import settings

from csfc_core.drivers.cli import main
from _jobs import BASE_JOB  # noqa: F401  (re-exported for tests)

# The demo plugin package is installed into a temporary site folder by the
# registry tests; it is not a test module (one of its modules fails on import).
collect_ignore = ["demo_plugin"]

# CI explores the same examples on every run (a red CI must be reproducible);
# locally hypothesis keeps searching new ones.
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

class CliResult:
    def __init__(self, code: int, out: str, err: str):
        self.code, self.out, self.err = code, out, err

    def __repr__(self) -> str:  # shown by pytest on failure
        return f"CliResult(code={self.code}, out={self.out[-2000:]!r}, err={self.err[-2000:]!r})"


@pytest.fixture
def cli(capsys):
    """``cli("run", "job.toml", ...)`` -> CliResult with exit code, stdout, stderr."""

    def run(*args: str) -> CliResult:
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


@pytest.fixture
def write_job(tmp_path):
    """``write_job(text, name="job.toml")`` writes a job file into tmp_path."""

    def write(text: str, name: str = "job.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write
