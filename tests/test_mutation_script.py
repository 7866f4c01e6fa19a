"""benchmarks/mutation.py reads mutmut's cache into a score per module (docs/mutation.md)."""

from __future__ import annotations

import importlib.util
import sqlite3
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_script():
    spec = importlib.util.spec_from_file_location("mutation_script", ROOT / "benchmarks" / "mutation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_cache(path, rows):
    """mutmut 2's tables (the columns the script reads); ``rows``: (file, 0-based line, status)."""
    with sqlite3.connect(path) as db:
        db.executescript(
            "CREATE TABLE SourceFile (id INTEGER PRIMARY KEY, filename TEXT, hash TEXT);"
            "CREATE TABLE Line (id INTEGER PRIMARY KEY, sourcefile INTEGER, line TEXT, line_number INTEGER);"
            "CREATE TABLE Mutant (id INTEGER PRIMARY KEY, line INTEGER, 'index' INTEGER,"
            " tested_against_hash TEXT, status TEXT);"
        )
        files = {}
        for k, (name, line, status) in enumerate(rows, start=1):
            files.setdefault(name, len(files) + 1)
            db.execute("INSERT OR IGNORE INTO SourceFile VALUES (?, ?, '')", (files[name], name))
            db.execute("INSERT INTO Line VALUES (?, ?, '', ?)", (k, files[name], line))
            db.execute("INSERT INTO Mutant VALUES (?, ?, 0, '', ?)", (k, k, status))


def test_score_counts_slow_kills_and_lists_the_rest_with_their_lines(tmp_path):
    script = load_script()
    script.CACHE = tmp_path / ".mutmut-cache"
    module = "plugins/csfc_cutters/ball.py"
    fake_cache(script.CACHE, [
        (module, 9, "ok_killed"), (module, 9, "ok_killed"), (module, 20, "ok_suspicious"),
        (module, 71, "bad_survived"), (module, 80, "bad_timeout"), ("other.py", 1, "bad_survived"),
    ])
    r = script.results(module)
    assert (r["mutants"], r["killed"], r["suspicious"], r["survived"], r["timeout"]) == (5, 2, 1, 1, 1)
    assert r["score"] == 0.6  # killed, slowly or not: 3 of 5
    assert r["not_killed"] == [{"id": 4, "line": 72, "status": "survived"}, {"id": 5, "line": 81, "status": "timeout"}]


def test_every_configured_module_and_test_exists():
    script = load_script()
    for module, tests in script.MODULES.items():
        assert (ROOT / module).is_file(), module
        assert tests and all((ROOT / t.split("::")[0]).is_file() for t in tests), module
        assert script.runner(module).endswith(module)  # its doctests run too


def test_executed_lines_cover_whole_statements_but_not_unrun_bodies():
    script = load_script()
    source = (
        "def f(x):\n"            # 1: executed (the def runs on import)
        "    return g(\n"        # 2: executed
        "        x,\n"           # 3: part of line 2's statement
        "        1)\n"           # 4: likewise
        "\n"
        "def unused(y):\n"       # 6: executed (def)
        "    return y + 1\n"     # 7: never run
        "if f(2):\n"             # 8: executed header
        "    z = (1,\n"          # 9: never run
        "         2)\n"          # 10
    )
    assert script.statement_lines(source, {1, 2, 6, 8}) == {1, 2, 3, 4, 6, 8}


def test_mutants_on_unexecuted_lines_count_as_survivors(tmp_path):
    script = load_script()
    script.CACHE = tmp_path / ".mutmut-cache"
    module = "plugins/csfc_cutters/ball.py"
    fake_cache(script.CACHE, [(module, 9, "ok_killed"), (module, 10, "ok_killed"), (module, 11, "bad_survived")])
    r = script.results(module, skipped=[{"line": 40, "status": "unexecuted"}, {"line": 40, "status": "unexecuted"}])
    assert (r["mutants"], r["killed"], r["survived"], r["unexecuted"]) == (5, 2, 1, 2)
    assert r["score"] == 0.4 and r["unexecuted_lines"] == [40]


def test_a_mutant_that_breaks_an_import_counts_as_killed(tmp_path):
    # pytest exits with 2 on a collection error; mutmut 2.5 counts only exit code 1 as killed.
    import shlex
    import subprocess
    import sys

    script = load_script()
    broken = tmp_path / "test_broken.py"
    broken.write_text("import no_such_module_here\n\ndef test_x():\n    pass\n")
    command = shlex.split(script.PYTEST)
    command[0] = sys.executable
    done = subprocess.run([*command, "-q", "-p", "no:cacheprovider", str(broken)], capture_output=True, cwd=tmp_path)
    assert done.returncode == 1
