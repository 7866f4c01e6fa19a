"""Job files: malformed input gives exit 2, one error line naming the field, no files."""

from __future__ import annotations

import pytest

from _jobs import BASE_JOB

SQUARE = "[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]"


def replace(old: str, new: str) -> str:
    assert old in BASE_JOB
    return BASE_JOB.replace(old, new)


# (case id, job text, text the error must contain: the field path, and part of the reason)
CASES = [
    ("negative radius", replace("radius = 3.0", "radius = -3"), ["cutter.radius", "must be > 0, got -3"]),
    ("radius as string", replace("radius = 3.0", 'radius = "3"'), ["cutter.radius", "must be a number"]),
    ("no cutter", BASE_JOB.split("[cutter]")[0] + "[tolerance]\nscallop = 0.1\n", ["cutter", "required"]),
    ("no scallop", replace("scallop = 0.1", ""), ["tolerance.scallop", "is required"]),
    ("zero scallop", replace("scallop = 0.1", "scallop = 0"), ["tolerance.scallop", "must be > 0"]),
    ("nan scallop", replace("scallop = 0.1", "scallop = nan"), ["tolerance.scallop", "finite"]),
    ("negative chord", replace("scallop = 0.1", "scallop = 0.1\nchord = -0.01"), ["tolerance.chord", "> 0"]),
    ("unknown section", BASE_JOB + "\n[cuter]\nradius = 3\n", ["cuter", "did you mean 'cutter'"]),
    ("unknown key", replace("radius = 3.0", "radius = 3.0\nraduis = 3.0"), ["cutter.raduis", "did you mean 'radius'"]),
    ("unknown surface kind", replace('kind = "expression"', 'kind = "expresion"'), ["surface.kind", "did you mean 'expression'"]),
    ("unknown cutter kind", replace('kind = "flat"', 'kind = "lollipop"'), ["cutter.kind", "lollipop"]),
    ("unknown generator", BASE_JOB + '\n[grid]\ngenerator = "harmonik"\n', ["grid.generator", "harmonik"]),
    ("strategy not a string", BASE_JOB + "\n[path]\nstrategy = 5\n", ["path.strategy", "must be a string"]),
    ("section not a table", "orientation = 3\n" + BASE_JOB, ["orientation", "must be a table"]),
    ("lead out of range", BASE_JOB + "\n[orientation]\nlead = 95\n", ["orientation.lead", "[0, 90)"]),
    ("tilt not a number", BASE_JOB + '\n[orientation]\ntilt = "x"\n', ["orientation.tilt", "must be a number"]),
    ("grid shape too small", BASE_JOB + "\n[grid]\nshape = [1, 5]\n", ["grid.shape", ">= 2"]),
    ("grid shape wrong length", BASE_JOB + "\n[grid]\nshape = [5]\n", ["grid.shape", "2 items"]),
    ("negative feed", BASE_JOB + "\n[post]\nfeed = -1\n", ["post.feed", "> 0"]),
    ("formats not a list", BASE_JOB + '\n[post]\nformats = "linuxcnc"\n', ["post.formats", "list"]),
    ("outer with two points", BASE_JOB + "\n[region]\nouter = [[0, 0], [1, 1]]\n", ["region.outer", "at least 3"]),
    (
        "self-intersecting outer",
        BASE_JOB + "\n[region]\nouter = [[0, 0], [1, 1], [1, 0], [0, 1]]\n",
        ["region.outer", "intersects itself"],
    ),
    (
        "outer outside the domain",
        BASE_JOB + "\n[region]\nouter = [[0, 0], [1.5, 0], [1.5, 1], [0, 1]]\n",
        ["region.outer", "domain"],
    ),
    (
        "hole outside the outer loop",
        BASE_JOB + f"\n[region]\nouter = {SQUARE}\nholes = [[[0.9, 0.9], [1.0, 0.9], [1.0, 1.0]], [[0.2, 0.2], [0.3, 0.2], [0.3, 0.3]]]\n",
        ["region.holes[0]", "inside the outer loop"],
    ),
    (
        "hole crossing the outer loop",
        BASE_JOB + "\n[region]\nouter = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]\nholes = [[[0.85, 0.85], [0.95, 0.85], [0.95, 0.95]]]\n",
        ["region.holes[0]", "inside the outer loop"],
    ),
    (
        "crossing holes",
        BASE_JOB + f"\n[region]\nouter = {SQUARE}\nholes = [[[0.2, 0.2], [0.5, 0.2], [0.5, 0.5], [0.2, 0.5]], [[0.4, 0.4], [0.7, 0.4], [0.7, 0.7], [0.4, 0.7]]]\n",
        ["region.holes[1]", "region.holes[0]"],
    ),
    ("point not a pair", BASE_JOB + "\n[region]\nouter = [[0, 0, 0], [1, 0], [1, 1]]\n", ["region.outer", "2 items"]),
    ("dxf and outer", BASE_JOB + f'\n[region]\ndxf = "b.dxf"\nouter = {SQUARE}\n', ["region.dxf", "not both"]),
    ("dxf missing", BASE_JOB + '\n[region]\ndxf = "missing.dxf"\n', ["missing.dxf"]),
    ("injection in expression", replace('x = "100*u - 50"', "x = \"__import__('os').system('touch pwned')\""), ["surface.x"]),
    ("syntax error in expression", replace('z = "10*exp(-40*(2*u - 0.5 - v)**2) - 15"', 'z = "u +"'), ["surface.z"]),
    ("unknown name in expression", replace('y = "100*v - 50"', 'y = "100*w"'), ["surface.y", "w"]),
    ("reversed parameter range", replace("u = [0.0, 1.0]", "u = [1.0, 0.0]"), ["surface.u"]),
    ("invalid TOML", BASE_JOB + "\n[tolerance\n", ["job.toml", "invalid TOML"]),
    ("compare processes zero", BASE_JOB + "\n[compare]\nprocesses = 0\n", ["compare.processes", ">= 1"]),
]


@pytest.mark.parametrize("text,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_job_is_a_clean_input_error(text, expected, write_job, tmp_path, cli):
    job = write_job(text)
    out = tmp_path / "out"
    result = cli("run", job, "--out", out)
    assert result.code == 2, result
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result
    assert "Traceback" not in result.err
    for fragment in expected:
        assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists() or not any(out.iterdir()), "a failed run left files behind"
    assert not (tmp_path / "pwned").exists()


def test_at_least_twenty_cases():
    assert len(CASES) >= 20


def test_error_names_the_file_as_given(write_job, tmp_path, cli, monkeypatch):
    write_job(replace("radius = 3.0", "radius = -3"))
    monkeypatch.chdir(tmp_path)
    result = cli("run", "job.toml", "--out", "out")
    assert result.err.strip() == "error: job.toml: cutter.radius: must be > 0, got -3"


def test_debug_shows_the_traceback(write_job, tmp_path):
    import subprocess
    import sys

    job = write_job(replace("radius = 3.0", "radius = -3"))
    proc = subprocess.run(
        [sys.executable, "-m", "csfc_core", "--debug", "run", str(job), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "cutter.radius" in proc.stderr


def test_relative_paths_resolve_against_the_job_folder(tmp_path):
    from csfc_core.contracts.job import load_job
    from csfc_core.contracts.registry import default_registry

    sub = tmp_path / "jobs"
    sub.mkdir()
    (sub / "job.toml").write_text(BASE_JOB + '\n[region]\ndxf = "boundary.dxf"\n')
    job = load_job(sub / "job.toml", default_registry())
    assert job["region"]["dxf"] == str((sub / "boundary.dxf").resolve())


def test_defaults_are_filled_in(write_job):
    from csfc_core.contracts.job import load_job
    from csfc_core.contracts.registry import default_registry

    job = load_job(write_job(BASE_JOB), default_registry())
    assert job["orientation"]["lead"] == 1.0 and job["orientation"]["tilt"] == 0.0
    assert job["orientation"]["fixed_lead"] is False and job["orientation"]["gouge_check"] is True
    assert job.gouge_tolerance == pytest.approx(0.005) and job.kinematic_tolerance == pytest.approx(0.025)
    assert job["grid"]["generator"] == "harmonic" and job["path"]["strategy"] == "csfc"
    assert job["post"]["formats"] == ["linuxcnc"]
    assert job.chord_tolerance == pytest.approx(0.005)
    assert job.name == "job"
