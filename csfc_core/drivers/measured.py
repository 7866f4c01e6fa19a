"""Docs from runs: ``docs/table1.md`` is written from a measured run, never by hand.

``python -m csfc_core.drivers.measured docs`` runs ``csfc compare unimodal``
(the paper's Example 1, every cell of the example's matrix, verified), keeps
the run's figures in ``docs/measured/table1.json`` (the *artefact*: the
cells' figures, the lower bound, the wall and per-cell times and the machine
they were measured on) and writes ``docs/table1.md`` from it. ``--from DIR``
takes an existing ``csfc compare unimodal --out DIR`` instead of running one;
``--render`` only rewrites the page from the committed artefact.

The other pages mark the measured figures they quote (:mod:`.figures`); the
same command rewrites them, from ``docs/measured/table1.json``, from
``docs/measured/grids.json`` (``benchmarks/grids.py``, also run by it;
``--only table1`` or ``--only grids`` measures one of the two) and from cheap
figures computed afresh.

Two tests keep the page honest (``tests/test_measured_docs.py``): the page
is what :func:`render` makes of the artefact, and a fresh run of one cell of
the same job (the one that ran fastest) gives the artefact's figures: the
outputs of a job are deterministic, so any change to csfc that moves a number
fails the test until the page is measured again. Times are never checked
(they are the machine's), only written with the machine that measured them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from csfc_core import __version__

#: The command the page says it measured (and :func:`measure` runs).
COMMAND = "csfc compare unimodal --out results"
#: The paper's four cells, in its order: (grid, strategy, how the paper names the path).
PAPER_CELLS = (
    ("iso-parametric", "zigzag", "vertical zigzag"),
    ("iso-parametric", "csfc", "SFC (csfc)"),
    ("harmonic", "zigzag", "vertical zigzag"),
    ("harmonic", "csfc", "CSFC"),
)
#: Figures of a cell kept in the artefact (the same keys as compare.json's rows).
CELL_KEYS = ("grid", "strategy", "folder", "status", "path_length_mm", "ratio_to_bound", "paper_mm", "ratio_to_paper",
             "cl_feed_length_mm", "turn_share", "machining_time_s", "max_scallop_mm", "p99_scallop_mm", "max_gouge_mm",
             "uncut_fraction", "grid_nodes", "turns", "retracts")


# ------------------------------------------------------------------ measuring
def table1_job(base_dir: Path):
    """The built-in ``unimodal`` example, as ``csfc compare unimodal`` reads it."""
    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry

    registry = default_registry()
    example = registry.load("example", "unimodal")
    return load_job_text(example.text, source="unimodal.toml", base_dir=base_dir, registry=registry, name="unimodal")


def machine() -> dict[str, Any]:
    """What the times were measured on: processor, cores this process could use, Python, OS,
    the load average when the run started (other work on the machine slows it) and the date."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count() or 1
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"processor": model, "cores": usable, "python": platform.python_version(),
            "system": f"{platform.system()} {platform.release()}", "load_average": load,
            "date": time.strftime("%Y-%m-%d", time.gmtime())}


def artefact_from(folder: Path, processes: int | None, measured_on: dict[str, Any]) -> dict[str, Any]:
    """The artefact of a finished ``csfc compare unimodal --out folder``."""
    compare = json.loads((folder / "compare.json").read_text())
    timing = json.loads((folder / "timing.json").read_text())
    cells = [{k: row.get(k) for k in CELL_KEYS} for row in compare["cells"]]
    seconds = {folder: t.get("compute_s") for folder, t in timing["cells"].items()}
    return {
        "command": COMMAND,
        "csfc": __version__,
        "asked": compare.get("asked"),
        "lower_bound": {k: compare["lower_bound"][k] for k in ("lower_bound_mm", "area_mm2")},
        "cells": cells,
        "times": {"wall_s": timing["wall_s"], "jobs": processes, "cells_s": seconds},
        "measured_on": measured_on,
    }


def measure(processes: int | None = None) -> dict[str, Any]:
    """Run the Table 1 job (minutes) and return its artefact."""
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers.compare import run_compare

    on = machine()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "results"
        run_compare(table1_job(Path(tmp)), default_registry(), out, processes=processes)
        return artefact_from(out, processes, on)


def check_cell(artefact: dict[str, Any]) -> dict[str, Any]:
    """The cell a test runs afresh: the one that ran fastest (among those that ran)."""
    ran = [c for c in artefact["cells"] if c.get("path_length_mm")]
    return min(ran, key=lambda c: artefact["times"]["cells_s"].get(c["folder"]) or float("inf"))


# ------------------------------------------------------------------ the page
def _cells(artefact: dict[str, Any]) -> dict[tuple[str, str], dict[str, Any]]:
    return {(c["grid"], c["strategy"]): c for c in artefact["cells"]}


def _n(value: Any, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _verdict(cell: dict[str, Any]) -> str:
    return str(cell.get("status", "")).split(":")[0]


def _measured_line(a: dict[str, Any]) -> str:
    on, t = a["measured_on"], a["times"]
    load = f"; load average {on['load_average']:.1f} when the run started" if on.get("load_average") is not None else ""
    jobs = f"--jobs {t['jobs']}" if t.get("jobs") else "one process per core"
    return (f"Measured on {on['date']} with `{a['command']}` (csfc {a['csfc']}, λ0 = 1°, ω = 0): "
            f"{len(a['cells'])} cells in {t['wall_s'] / 60:.1f} min wall time ({jobs}) on {on['processor']}, "
            f"{on['cores']} cores (shared with other work{load}), Python {on['python']}, {on['system']}.")


def _paper_table(a: dict[str, Any]) -> list[str]:
    cells = _cells(a)
    lines = ["| grid | path | paper (mm) | csfc CC length (mm) | csfc / paper | csfc / bound | verdict "
             "| verified max / p99 scallop (mm) | max gouge (mm) | uncut (%) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for g, s, name in PAPER_CELLS:
        c = cells[(g, s)]
        grid = "harmonic (curvilinear)" if g == "harmonic" else g
        lines.append(
            f"| {grid} | {name} | {c['paper_mm']:.2f} | {_n(c['path_length_mm'])} | {_n(c['ratio_to_paper'], 2)} "
            f"| {_n(c['ratio_to_bound'], 2)} | {_verdict(c)} | {_n(c['max_scallop_mm'], 3)} / "
            f"{_n(c['p99_scallop_mm'], 3)} | {_n(c['max_gouge_mm'], 4)} | {_n(100 * (c['uncut_fraction'] or 0), 2)} |")
    return lines


def _all_table(a: dict[str, Any]) -> list[str]:
    lines = ["| cell | verdict | CC length (mm) | CL feed length (mm) | turns in CL (%) | machining time (min) "
             "| max / p99 scallop (mm) | max gouge (mm) | run time (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for c in a["cells"]:
        t = c.get("machining_time_s")
        run = a["times"]["cells_s"].get(c["folder"])
        share = c.get("turn_share")
        lines.append(f"| {c['folder']} | {_verdict(c)} | {_n(c['path_length_mm'])} | {_n(c['cl_feed_length_mm'])} "
                     f"| {_n(None if share is None else 100 * share, 1)} | {_n(None if t is None else t / 60, 1)} | {_n(c['max_scallop_mm'], 3)} / "
                     f"{_n(c['p99_scallop_mm'], 3)} | {_n(c['max_gouge_mm'], 4)} | {_n(run, 0)} |")
    return lines


def _ordering(a: dict[str, Any]) -> str:
    c = _cells(a)

    def cut(g0, g1, s):
        x, y = c[(g0, s)], c[(g1, s)]
        return 1 - y["path_length_mm"] / x["path_length_mm"], 1 - y["paper_mm"] / x["paper_mm"]

    zig, sfc = cut("iso-parametric", "harmonic", "zigzag"), cut("iso-parametric", "harmonic", "csfc")
    holds = zig[0] > 0 and sfc[0] > 0
    return (f"The ordering the paper reports {'holds' if holds else 'does not hold'}: the adapted grid shortens the "
            f"zigzag by {100 * zig[0]:.0f} % here ({100 * zig[1]:.0f} % in the paper) and the SFC by "
            f"{100 * sfc[0]:.0f} % ({100 * sfc[1]:.0f} % in the paper).")


def _goals(a: dict[str, Any], h: float) -> list[str]:
    c = _cells(a)
    paper = [c[(g, s)] for g, s, _ in PAPER_CELLS]
    below = [p["folder"] for p in paper if p["path_length_mm"] and p["path_length_mm"] <= p["paper_mm"]]
    closest = min(paper, key=lambda p: p["ratio_to_paper"] or float("inf"))
    scallop_ok = [p["folder"] for p in paper if p["max_scallop_mm"] is not None and p["max_scallop_mm"] <= 1.1 * h]
    passed = [x["folder"] for x in a["cells"] if _verdict(x) == "pass"]
    gouge4 = max(p["max_gouge_mm"] or 0 for p in paper)
    gouge_all = max(x["max_gouge_mm"] or 0 for x in a["cells"])
    hc = c[("harmonic", "csfc")]
    return [
        f"* Lengths: {len(below)} of the 4 cells at or below the paper's ({', '.join(below) or 'none'}); the closest "
        f"is {closest['folder']} ({closest['ratio_to_paper']:.2f}×).",
        f"* Scallops: max scallop ≤ 1.1 h = {1.1 * h:.2f} mm in {len(scallop_ok)} of the 4 cells "
        f"({', '.join(scallop_ok) or 'none'}); {len(passed)} of all {len(a['cells'])} cells pass their verdict "
        f"({', '.join(passed) or 'none'}).",
        f"* Gouges: at most {gouge4:.4f} mm in the four cells ({gouge_all:.4f} mm over all {len(a['cells'])}); "
        f"the chord tolerance is h / 20 = {h / 20:g} mm.",
        f"* CSFC on the harmonic grid is at {hc['ratio_to_bound']:.2f}× the lower bound (goal: 1.15×).",
        _csfc_against_zigzag(c[("harmonic", "csfc")], c[("harmonic", "zigzag")]),
        _shortest(a),
    ]


def _csfc_against_zigzag(csfc: dict[str, Any], zigzag: dict[str, Any]) -> str:
    """The paper's claim on the adapted grid, in what the machine travels and takes."""
    lengths = [x.get("cl_feed_length_mm") for x in (csfc, zigzag)]
    if not all(lengths):
        return "* Harmonic CSFC against harmonic zigzag: not both measured."
    ratio = lengths[0] / lengths[1]
    word = "shorter" if ratio < 1 else "longer"
    line = (f"* Harmonic CSFC against harmonic zigzag (the paper has CSFC shorter): CL feed length "
            f"{lengths[0]:.1f} mm against {lengths[1]:.1f} mm, {abs(ratio - 1) * 100:.1f} % {word}")
    times = [x.get("machining_time_s") for x in (csfc, zigzag)]
    if all(times):
        line += f"; machining time {times[0] / 60:.2f} against {times[1] / 60:.2f} min"
    return line + "."


def _shortest(a: dict[str, Any]) -> str:
    """Which passing cell travels least (CL feed length), and where the best CSFC stands against it."""
    passed = [x for x in a["cells"] if _verdict(x) == "pass" and x.get("cl_feed_length_mm")]
    if not passed:
        return "* No cell passes its verdict: no length is worth comparing."
    best = min(passed, key=lambda x: x["cl_feed_length_mm"])
    csfc = [x for x in passed if x["strategy"] == "csfc"]
    line = (f"* The shortest verified path the tool tip travels is {best['folder']}'s: CL feed length "
            f"{best['cl_feed_length_mm']:.1f} mm (CC {best['path_length_mm']:.1f} mm).")
    if csfc and best["strategy"] != "csfc":
        top = min(csfc, key=lambda x: x["cl_feed_length_mm"])
        line += (f" The best CSFC ({top['folder']}, CL {top['cl_feed_length_mm']:.1f} mm) is "
                 f"{top['cl_feed_length_mm'] / best['cl_feed_length_mm']:.2f}× as long: CSFC does not win here.")
    return line


def render(a: dict[str, Any]) -> str:
    """``docs/table1.md`` from the artefact: every number on it comes from the measured run."""
    h = 0.1
    c = _cells(a)
    bound = a["lower_bound"]
    iso_zig, hc = c[("iso-parametric", "zigzag")], c[("harmonic", "csfc")]
    text = [
        "# Table 1 of the paper, reproduced", "",
        "Makhanov (2009), Example 1: `x = 100u − 50`, `y = 100v − 50`,",
        "`z = 10 exp(−40 (2u − 0.5 − v)²) − 15`, flat-end cutter r = 3 mm, scallop tolerance",
        "h = 0.1 mm. The paper's zigzag is \"vertical\": tracks run along v (y). The built-in example",
        "`unimodal` is this job; one command runs the paper's matrix and more, and verifies every cell",
        "by virtual machining:", "", "```bash",
        "csfc compare --out results          # same as: csfc compare unimodal --out results", "```", "",
        "This page is written from a measured run (`python -m csfc_core.drivers.measured docs`, which keeps",
        "the run's figures in `docs/measured/table1.json`); a test runs one of its cells again and fails",
        "when csfc no longer gives these numbers.", "",
        "## Our numbers beside the paper's", "",
        _measured_line(a), "",
        f"Lower bound ∫ dA / w_max = **{bound['lower_bound_mm']:.1f} mm** (surface area "
        f"{bound['area_mm2']:.1f} mm²). The lengths are the cutter-contact (CC) path's, as the paper's; gouges are "
        "depths below the design surface, and straight moves over convex parts may cut up to the chord "
        f"tolerance (h / 20 = {h / 20:g} mm) by design.", "",
        *_paper_table(a), "",
        *[f"* {g}-{s}: {c[(g, s)]['status']}" for g, s, _ in PAPER_CELLS if _verdict(c[(g, s)]) != "pass"], "",
        _ordering(a), "",
        "Every cell of the same run (the CL feed length is the tool tip's path over the same cuts):", "",
        *_all_table(a), "",
        "## Why the numbers differ", "",
        "* **The paper leaves constants unstated**: the default lead λ0, how T is evaluated, λ±, α_rel,",
        "  budgets. We use λ0 = 1° (a small non-zero lead, as the paper recommends), ω = 0, and the",
        "  defaults documented in the [job file reference](job-file.md).",
        "* **Strip widths are arc lengths on the surface.** The paper's |Y| measure (the projected ellipse)",
        "  overstates the spacing on convex sections.",
        f"* **Iso-parametric zigzag ({iso_zig['ratio_to_paper']:.2f}× the paper).** We take the coarsest uniform "
        "spacing for which",
        "  W ≤ T holds *everywhere*. On the concave flanks the gouge-free lead narrows the strip, and a",
        "  uniform spacing that small over the whole part is what we get. The paper's length corresponds",
        "  to a wider spacing, which cannot satisfy the scallop tolerance on those flanks with this strip",
        "  model; the paper does not report verified scallops.",
        f"* **CSFC on the adapted grid ({hc['ratio_to_paper']:.2f}× the paper).** A space-filling curve feeds "
        "along both grid",
        "  families, so our CSFC grid satisfies W ≤ T across both families (the paper's Eqs. 2 and 3 both",
        f"  applied); the cell-centre path then runs through every cell. Our harmonic grid has {hc['grid_nodes']} nodes.",
        "* **Our cover-and-merge pays for turns**: a turn costs what the tool tip travels on it (see",
        "  [turn cost](algorithms.md#turn-cost); `kinematic_weight = 0` is the paper's pure length cost).",
        "  The machine travels the tool tip's path, and a flat end turns about its contact point: each",
        "  turn of the paper's far more winding tree is a quarter circle of the tip while the CC point",
        "  stands still.",
        "* **The harmonic generator needed two changes to converge** on this surface (see",
        "  `plugins/csfc_grids/harmonic.py`): the artificial gradient p is aligned with the direction of",
        "  the narrowest strip (the literal (f_u, f_v) compresses along the diagonal and diverges here),",
        "  and a Brackbill–Saltzman volume term is added (Eq. 1 alone is conformally invariant). Both can",
        "  be switched back to the paper's form with options.", "",
        "## Against our goals", "",
        "The goals were: every Table 1 cell at or below the paper's length, verified max scallop",
        "≤ 1.1 h, no gouge; CSFC within 1.15× the lower bound. Where the run stands:", "",
        *_goals(a, h),
    ]
    return "\n".join(text) + "\n"


# ------------------------------------------------------------ grid benchmark
#: The sections of ``benchmarks/grids.py`` the docs quote.
GRID_SECTIONS = "methods,examples"


def measure_grids(repository: Path) -> dict[str, Any]:
    """Run ``benchmarks/grids.py`` (minutes) and return its output, each row labelled for the
    docs' figures (:mod:`.figures`) and the machine it was measured on."""
    import subprocess

    on = machine()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "grids.json"
        subprocess.run([sys.executable, "benchmarks/grids.py", "--sections", GRID_SECTIONS, "--out", str(out)],
                       cwd=repository, check=True, stdout=subprocess.DEVNULL)
        return grids_artefact(json.loads(out.read_text(encoding="utf-8")), on)


def grids_artefact(result: dict[str, Any], measured_on: dict[str, Any]) -> dict[str, Any]:
    """The artefact of a ``benchmarks/grids.py`` output: rows labelled for the figures
    (``variant``: the generator and its options; ``size``: nodes per side) and the machine."""
    for row in result.get("examples", []):
        row["variant"] = " ".join([row["generator"], *(f"{k}={v}" for k, v in sorted(row["options"].items()))])
    for row in result.get("methods", []):
        row["size"] = row["nodes"][0]
    return {"command": f"python benchmarks/grids.py --sections {GRID_SECTIONS}", "csfc": __version__,
            **result, "measured_on": measured_on}


# ------------------------------------------------------------------ command
ARTEFACT = Path("measured") / "table1.json"
PAGE = Path("table1.md")


def _table1(args: argparse.Namespace) -> None:
    path = args.docs / ARTEFACT
    if args.render:
        artefact = json.loads(path.read_text(encoding="utf-8"))
    elif args.source is not None:  # the load when that run started is not known here
        artefact = artefact_from(args.source, args.jobs, {**machine(), "load_average": None})
    else:
        artefact = measure(args.jobs)
    _write_json(path, artefact)
    (args.docs / PAGE).write_text(render(artefact), encoding="utf-8")
    print(f"wrote {path} and {args.docs / PAGE}")


def _write_json(path: Path, artefact: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(artefact, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    from csfc_core.drivers import figures

    parser = argparse.ArgumentParser(prog="python -m csfc_core.drivers.measured", description=__doc__.splitlines()[0])
    parser.add_argument("docs", type=Path, nargs="?", default=Path("docs"), help="the docs folder")
    parser.add_argument("--jobs", type=int, help="worker processes (default: one per core)")
    parser.add_argument("--from", dest="source", type=Path, help="an existing `csfc compare unimodal --out DIR`")
    parser.add_argument("--render", action="store_true", help="only rewrite the pages from the committed artefacts")
    parser.add_argument("--only", choices=("table1", "grids"), help="measure only this artefact (default: both)")
    args = parser.parse_args(argv)
    if args.only != "grids":
        _table1(args)
    if args.only != "table1" and not args.render:
        path = args.docs / figures.ARTEFACTS["grids"]
        _write_json(path, measure_grids(args.docs.resolve().parent))
        print(f"wrote {path}")
    for page in figures.render_pages(args.docs):
        print(f"rewrote the figures of {page}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
