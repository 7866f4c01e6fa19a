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
    python benchmarks/mutation.py --every-line MODULE  # run the mutants of unexecuted lines too

Prints one JSON object: per module the mutants, killed, survived, timed out,
the score (killed, slowly or not, over all mutants) and the survivors' mutmut
ids (``mutmut show ID`` shows one).
The tests run with ``CI=true``, so hypothesis explores the same examples on
every run, and with this tree's folders first on ``PYTHONPATH``, so a copy of the
tree can be mutated while the checkout is in use.

A mutant on a line the module's tests never execute cannot be killed by them, so
by default the script first measures which lines the tests execute (coverage)
and has mutmut run only the mutants on those; the others are not exempt: they
are counted as survivors (status ``unexecuted``, with their line numbers).
"""

from __future__ import annotations

import ast
import json
import os
import sqlite3
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Run as a script, this folder is first on sys.path, and its coverage.py (a benchmark)
# would hide the coverage package.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
CACHE = ROOT / ".mutmut-cache"
COVERAGE = ROOT / ".coverage"  # where mutmut's --use-coverage reads the executed lines

STRIP_TESTS = ["tests/test_strip_flat.py", "tests/test_strip_ball_bull.py"]
#: The brute-force 3-D check of the bull nose (seconds each): last, so only survivors pay for it.
BULL_BRUTE_FORCE = [f"tests/test_strip_numeric.py::test_widths_match_brute_force_in_3d[bull-{case}]"
                    for case in ("5-0-plane-0.1", "10-15-concave-0.1", "3--20-convex-0.1", "20-30-convex-0.3")]
VERIFY_TESTS = ["tests/test_verify_nbuffer.py", "tests/test_verify_plugin.py", "tests/test_verify_solid.py"]
POST_TESTS = ["tests/test_post_common.py", "tests/test_post_linuxcnc.py", "tests/test_post_regressions.py",
              "tests/test_post_formats.py", "tests/test_program_blocks.py"]

#: Module -> the tests that check it (the module itself is added, for its doctests).
MODULES: dict[str, list[str]] = {
    # Strip models: a width too wide leaves scallops over the tolerance on every part.
    "plugins/csfc_cutters/ball.py": ["tests/test_strip_ball_bull.py"],
    "plugins/csfc_cutters/flat.py": STRIP_TESTS,
    "plugins/csfc_cutters/flat_kernel.py": STRIP_TESTS,
    "plugins/csfc_cutters/bull.py": ["tests/test_strip_ball_bull.py", *BULL_BRUTE_FORCE],
    "plugins/csfc_cutters/_common.py": [*STRIP_TESTS, *BULL_BRUTE_FORCE],
    # The swept strip narrows the spacing where the local model is too wide.
    "csfc_core/stages/swept_strip.py": ["tests/test_strip_swept.py"],
    "csfc_core/stages/lattice_lookup.py": ["tests/test_lattice_lookup.py", "tests/test_strip_swept.py",
                                           "tests/test_gouge_free_lead.py"],
    # The verifier: the last check before a program runs.
    "plugins/csfc_verify/verifier.py": VERIFY_TESTS,
    "plugins/csfc_verify/nbuffer.py": VERIFY_TESTS,
    "plugins/csfc_verify/pair_search.py": ["tests/test_verify_kernels.py", *VERIFY_TESTS],
    "plugins/csfc_verify/line_kernel.py": ["tests/test_verify_kernels.py", "tests/test_verify_motion.py", *VERIFY_TESTS],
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


#: mutmut 2.5 counts a mutant as killed only when the tests exit with 1, but pytest exits with 2
#: when a mutant breaks the import of a test module: every failure is made exit code 1.
PYTEST = "python -c 'import sys, pytest; sys.exit(1 if pytest.main(sys.argv[1:]) else 0)'"


def pytest_args(module: str) -> list[str]:
    """pytest's arguments for ``module``: stop at the first failure; its tests, then its doctests."""
    return ["-x", "-q", "-p", "no:cacheprovider", *MODULES[module], module]


def runner(module: str) -> str:
    """The test command mutmut runs for each mutant of ``module``."""
    return " ".join([PYTEST, *pytest_args(module)])


def environment() -> dict[str, str]:
    """The tests' environment: fixed hypothesis examples, and this tree's modules imported first."""
    paths = [str(ROOT), str(ROOT / "plugins"), str(ROOT / "postprocessors")]
    old = os.environ.get("PYTHONPATH")
    return {**os.environ, "CI": "true", "PYTHONPATH": os.pathsep.join([*paths, *([old] if old else [])])}


def statement_lines(source: str, executed: set[int]) -> set[int]:
    """Every line of the statements that start on an ``executed`` line.

    coverage records a statement on its first line only, but mutmut asks about the
    line each mutant is on: a call spread over five lines is executed on all five.
    A compound statement (``if``, ``def``, ...) contributes its header, not its body.
    """
    lines = set(executed)
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.stmt) or node.lineno not in executed:
            continue
        body = getattr(node, "body", None)
        end = body[0].lineno - 1 if isinstance(body, list) and body else node.end_lineno
        lines.update(range(node.lineno, max(end, node.lineno) + 1))
        for decorator in getattr(node, "decorator_list", []):
            lines.update(range(decorator.lineno, decorator.end_lineno + 1))
    return lines


def measure_executed(module: str) -> set[int]:
    """Run ``module``'s tests under coverage; write the lines they execute where mutmut reads them."""
    from coverage import CoverageData

    path = str((ROOT / module).resolve())
    measured = ROOT / ".coverage-measured"
    measured.unlink(missing_ok=True)
    command = [sys.executable, "-m", "coverage", "run", f"--data-file={measured}", f"--include={path}",
               "-m", "pytest", *pytest_args(module)]
    done = subprocess.run(command, cwd=ROOT, env=environment(), capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the tests of {module} fail unmutated:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    data = CoverageData(str(measured))
    data.read()
    lines = statement_lines((ROOT / module).read_text(), set(data.lines(path) or ()))
    measured.unlink()
    COVERAGE.unlink(missing_ok=True)
    out = CoverageData(str(COVERAGE))
    out.add_lines({path: sorted(lines)})
    out.write()
    return lines


def unexecuted(module: str, executed: set[int]) -> list[dict]:
    """The mutants mutmut would make on lines outside ``executed`` (1-based), by line."""
    import mutmut

    mutants = mutmut.list_mutations(mutmut.Context(source=(ROOT / module).read_text(), filename=module))
    return [{"line": m.line_number + 1, "status": "unexecuted"}
            for m in mutants if m.line_number + 1 not in executed]


def results(module: str, skipped: list[dict] | None = None) -> dict:
    """Counts by status and the survivors' ids for ``module``, from mutmut's cache.

    ``skipped``: the mutants not run because no test executes their line (survivors).
    """
    with sqlite3.connect(CACHE) as db:
        rows = db.execute(
            "SELECT Mutant.id, Mutant.status, Line.line_number FROM Mutant "
            "JOIN Line ON Mutant.line = Line.id JOIN SourceFile ON Line.sourcefile = SourceFile.id "
            "WHERE SourceFile.filename = ?",
            (module,),
        ).fetchall()
    counts = {name: 0 for name in STATUS.values()}
    counts["unexecuted"] = len(skipped or [])
    survivors = []
    for mutant_id, status, line in rows:
        counts[STATUS.get(status, status)] = counts.get(STATUS.get(status, status), 0) + 1
        if not status.startswith("ok_"):  # "suspicious": killed, but the tests took long
            survivors.append({"id": mutant_id, "line": line + 1, "status": STATUS.get(status, status)})
    total = len(rows) + counts["unexecuted"]
    killed = counts["killed"] + counts["suspicious"]
    return {"mutants": total, **counts, "score": round(killed / total, 4) if total else None,
            "not_killed": survivors, "unexecuted_lines": sorted({m["line"] for m in skipped or []})}


def run(module: str, every_line: bool = False) -> dict:
    """Mutate ``module`` afresh and check its mutants with its tests (all, or those on executed lines)."""
    CACHE.unlink(missing_ok=True)
    start = time.perf_counter()
    skipped = [] if every_line else unexecuted(module, measure_executed(module))
    command = ["mutmut", "run", "--paths-to-mutate", module, "--runner", runner(module),
               "--simple-output", "--no-progress", *([] if every_line else ["--use-coverage"])]
    done = subprocess.run(command, cwd=ROOT, env=environment(), capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode & 1:  # bit 0: a fatal error (the others say what survived)
        raise SystemExit(f"mutmut failed on {module}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return {"tests": MODULES[module], **results(module, skipped), "seconds": round(seconds, 1)}


def main(argv: list[str]) -> int:
    if not argv:
        json.dump({m: runner(m) for m in MODULES}, sys.stdout, indent=2)
        print()
        return 0
    every_line = "--every-line" in argv
    argv = [a for a in argv if a != "--every-line"]
    modules = list(MODULES) if argv == ["--all"] else argv
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        print(f"error: unknown module(s) {unknown}; known: {list(MODULES)}", file=sys.stderr)
        return 2
    report = {"date": date.today().isoformat(), "tool": "mutmut", "modules": {}}
    for module in modules:
        report["modules"][module] = run(module, every_line)
        print(json.dumps({module: report["modules"][module]}), file=sys.stderr, flush=True)  # progress
    json.dump(report, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
