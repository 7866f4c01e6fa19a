"""Input that csfc cannot use is one ``error: file: field: reason`` line and exit 2, never an internal error."""

from __future__ import annotations

from _jobs import SMALL_JOB


def test_an_unwritable_output_folder_is_named(tmp_path, cli):
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    blocked = tmp_path / "file"
    blocked.write_text("a file where the output folder should go")
    result = cli("run", tmp_path / "small.toml", "--out", blocked / "out", "--until", "strip")
    assert result.code == 2, result
    assert result.err.strip() == f"error: {blocked / 'out'}: cannot write the results into this folder: Not a directory"


def test_an_unknown_post_format_is_refused_when_the_job_is_read(tmp_path, cli):
    (tmp_path / "small.toml").write_text(SMALL_JOB + '\n[post]\nformats = ["linuxcnc", "linuxcnx"]\n')
    result = cli("run", tmp_path / "small.toml", "--out", tmp_path / "out")
    assert result.code == 2, result
    line = result.err.strip()
    assert line.startswith(f"error: {tmp_path / 'small.toml'}: post.formats[1]: no postprocessor named 'linuxcnx'")
    assert "did you mean 'linuxcnc'" in line and not (tmp_path / "out").exists()


def test_an_unwritable_output_folder_is_refused_before_any_cell_runs(tmp_path, cli):
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    blocked = tmp_path / "file"
    blocked.write_text("a file where the output folder should go")
    result = cli("compare", tmp_path / "small.toml", "--out", blocked, "--grids", "iso-parametric",
                 "--strategies", "zigzag", "--jobs", "1")
    assert result.code == 2, result
    assert result.err.strip() == f"error: {blocked}: cannot write the results into this folder: File exists"
    assert result.out == ""  # refused before the matrix ran: no progress line, no table
