"""Mutation testing of the modules whose bugs would scrap parts (docs/mutation.md).

mutmut (the ``dev`` extra) changes one thing at a time in a module -- an
operator, a number, a comparison, a keyword argument -- and runs a fast
selection of the tests aimed at that module; a mutant the tests do not fail on
*survives*. The score is the share of mutants killed. mutmut edits the module in
place and restores it after each mutant, so do not run anything else in the same
checkout meanwhile.

Usage::

    python benchmarks/mutation.py                 # list the modules and their tests
    python benchmarks/mutation.py plugins/csfc_cutters/ball.py [...]
    python benchmarks/mutation.py --all           # every module (hours on two cores)

Prints one JSON object: per module the mutants, killed, survived, timed out,
the score (killed, slowly or not, over all mutants) and the survivors' mutmut
ids (``mutmut show ID`` shows one).
The tests run with ``CI=true``, so hypothesis explores the same examples on
every run.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / ".mutmut-cache"

STRIP_TESTS = ["tests/test_strip_ball_bull.py", "tests/test_strip_flat.py"]
VERIFY_TESTS = ["tests/test_verify_nbuffer.py", "tests/test_verify_plugin.py", "tests/test_verify_solid.py"]
POST_TESTS = ["tests/test_post_linuxcnc.py", "tests/test_post_regressions.py", "tests/test_post_formats.py",
              "tests/test_program_blocks.py"]

#: Module -> the tests that check it (the module itself is added, for its doctests).
MODULES: dict[str, list[str]] = {
    # Strip models: a width too wide leaves scallops over the tolerance on every part.
    "plugins/csfc_cutters/ball.py": ["tests/test_strip_ball_bull.py"],
    "plugins/csfc_cutters/flat.py": STRIP_TESTS,
    "plugins/csfc_cutters/bull.py": ["tests/test_strip_ball_bull.py", "tests/test_strip_numeric.py"],
    "plugins/csfc_cutters/_common.py": [*STRIP_TESTS, "tests/test_strip_numeric.py"],
    # The swept strip narrows the spacing where the local model is too wide.
    "csfc_core/stages/swept_strip.py": ["tests/test_strip_swept.py"],
    # The verifier: the last check before a program runs.
    "plugins/csfc_verify/verifier.py": VERIFY_TESTS,
    "plugins/csfc_verify/nbuffer.py": VERIFY_TESTS,
    "csfc_core/stages/tool_solid.py": ["tests/test_verify_solid.py", "tests/test_verify_nbuffer.py",
                                       "tests/test_strip_swept.py"],
    # Cover-and-merge: a vertex left out is an area left uncut.
    "plugins/csfc_paths/cover_merge.py": ["tests/test_paths_cover_merge.py"],
    # Orientation: the gouge check.
    "plugins/csfc_orient/gouge_free.py": ["tests/test_orient.py", "tests/test_orientation.py"],
    # Kinematics: joint values the machine runs.
    "plugins/csfc_machines/kinematics.py": ["tests/test_kinematics.py", "tests/test_axis_limits.py"],
    "csfc_core/stages/kinematic_error.py": ["tests/test_kinematic_refinement.py", "tests/test_kinematics.py",
                                            "tests/test_singularity.py"],
    # Posts: the words the controller reads.
    "postprocessors/csfc_post/gcode.py": POST_TESTS,
    "postprocessors/csfc_post/_common.py": POST_TESTS,
}

STATUS = {"ok_killed": "killed", "bad_survived": "survived", "bad_timeout": "timeout",
          "ok_suspicious": "suspicious", "skipped": "skipped", "untested": "untested"}


def runner(module: str) -> str:
    """The test command mutmut runs for each mutant of ``module``: stop at the first failure."""
    return " ".join(["python -m pytest -x -q -p no:cacheprovider", *MODULES[module], module])


def results(module: str) -> dict:
    """Counts by status and the survivors' ids for ``module``, from mutmut's cache."""
    with sqlite3.connect(CACHE) as db:
        rows = db.execute(
            "SELECT Mutant.id, Mutant.status, Line.line_number FROM Mutant "
            "JOIN Line ON Mutant.line = Line.id JOIN SourceFile ON Line.sourcefile = SourceFile.id "
            "WHERE SourceFile.filename = ?",
            (module,),
        ).fetchall()
    counts = {name: 0 for name in STATUS.values()}
    survivors = []
    for mutant_id, status, line in rows:
        counts[STATUS.get(status, status)] = counts.get(STATUS.get(status, status), 0) + 1
        if not status.startswith("ok_"):  # "suspicious": killed, but the tests took long
            survivors.append({"id": mutant_id, "line": line + 1, "status": STATUS.get(status, status)})
    total = len(rows)
    killed = counts["killed"] + counts["suspicious"]
    return {"mutants": total, **counts, "score": round(killed / total, 4) if total else None,
            "not_killed": survivors}


def run(module: str) -> dict:
    """Mutate ``module`` afresh and check every mutant with its tests."""
    CACHE.unlink(missing_ok=True)
    command = ["mutmut", "run", "--paths-to-mutate", module, "--runner", runner(module),
               "--simple-output", "--no-progress"]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, env={**os.environ, "CI": "true"}, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode & 1:  # bit 0: a fatal error (the others say what survived)
        raise SystemExit(f"mutmut failed on {module}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return {"tests": MODULES[module], **results(module), "seconds": round(seconds, 1)}


def main(argv: list[str]) -> int:
    if not argv:
        json.dump({m: runner(m) for m in MODULES}, sys.stdout, indent=2)
        print()
        return 0
    modules = list(MODULES) if argv == ["--all"] else argv
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        print(f"error: unknown module(s) {unknown}; known: {list(MODULES)}", file=sys.stderr)
        return 2
    report = {"date": date.today().isoformat(), "tool": "mutmut", "modules": {}}
    for module in modules:
        report["modules"][module] = run(module)
        print(json.dumps({module: report["modules"][module]}), file=sys.stderr, flush=True)  # progress
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
