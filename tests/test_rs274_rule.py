"""The rule for tests that need LinuxCNC's rs274: skip on a developer's machine, fail under CI.

CI installs linuxcnc-uspace (.ci/run) and runs with CI=true, so a G-code check that
would be skipped there means the install step broke: it must fail, not pass silently.
"""

from __future__ import annotations

import shutil

import pytest

from _gcode import require_rs274


@pytest.fixture
def no_rs274(monkeypatch, tmp_path):
    """A PATH on which no rs274 is found (an empty folder)."""
    monkeypatch.setenv("PATH", str(tmp_path))
    assert shutil.which("rs274") is None


def test_missing_rs274_skips_outside_ci(no_rs274, monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="rs274 interpreter is not installed"):
        require_rs274()


@pytest.mark.parametrize("value", ["true", "1"])
def test_missing_rs274_fails_under_ci(no_rs274, monkeypatch, value):
    monkeypatch.setenv("CI", value)
    with pytest.raises(pytest.fail.Exception, match="CI must run the G-code checks"):
        require_rs274()


def test_present_rs274_neither_skips_nor_fails(monkeypatch, tmp_path):
    fake = tmp_path / "rs274"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    for ci in ("true", None):
        if ci is None:
            monkeypatch.delenv("CI", raising=False)
        else:
            monkeypatch.setenv("CI", ci)
        require_rs274()  # returns: the caller goes on to run it


def test_every_test_that_runs_rs274_goes_through_the_rule():
    """No test module starts rs274 or skips on its absence by itself (only through require_rs274)."""
    from pathlib import Path

    here = Path(__file__).parent
    for path in sorted(here.rglob("*.py")):
        if path.name in ("_gcode.py", Path(__file__).name):
            continue
        text = path.read_text()
        if '["rs274"' in text:
            assert "require_rs274()" in text, f"{path.name} runs rs274 without require_rs274()"
        for line in text.splitlines():
            if "rs274" in line:
                assert "pytest.skip" not in line and "skipif" not in line, f"{path.name}: {line.strip()}"
