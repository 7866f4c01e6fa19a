"""What a report says first: what was asked, the verdict, the figures with units.

Every table and report csfc writes (the terminal, ``report.json``,
``report.html``, ``compare.*``, ``sweep.*``) opens with the same three blocks,
built here from the job and the run report, so they cannot disagree:

1. :func:`asked` - the surface, region, cutter, tolerances, lead and tilt,
   machine, grid and strategy, feed and the csfc version;
2. the verdict (:mod:`csfc_core.stages.verdict`): pass or fail, and why;
3. :func:`figures` - lengths, machining time, scallop, gouge and uncut area,
   each with its unit and what it measures.

Everything else in a report (solver iterations, merge costs, ...) is an
internal diagnostic: pages show it in a collapsed "details" section.

Examples
--------
>>> [label for label, _, _ in figures({"path": {"cutting_length_mm": 12.0}})]
['CC cutting length']
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from csfc_core import __version__

#: Plugin option names whose values say what a surface is (file names, formulas).
_SURFACE_KEYS = ("file", "path", "face", "x", "y", "z")
_CUTTER_NAMES = {"flat": "flat end", "ball": "ball end", "bull": "bull nose"}


def _short(text: str, limit: int = 60) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _mm(value: float) -> str:
    return f"{value:.4g} mm"


def _surface(job) -> str:
    options = job.plugin_options("surface")
    parts = [f"{k} = {_short(options[k], 48)}" for k in _SURFACE_KEYS if isinstance(options.get(k), str)]
    return job.plugin_name("surface") + (": " + ", ".join(parts) if parts else "")


def _region(job, surface=None, region=None) -> str:
    section = job["region"]
    if section["dxf"] is not None:
        text = f"DXF {getattr(section['dxf'], 'name', section['dxf'])}"
    elif section["outer"] is not None or section["holes"]:
        text = ("inline outer loop" if section["outer"] is not None else "the whole domain") + (
            f", {len(section['holes'])} holes" if section["holes"] else ""
        )
    elif surface is not None and getattr(surface, "trim_region", None) is not None:
        text = "the CAD face's trimming loops"
    else:
        text = "the whole domain"
    if region is not None and region.holes:
        text += " (through holes)" if region.open_holes else " (holes kept out)"
    if surface is not None and region is not None:
        text += "; part " + extent_text(part_extent(surface, region))
    return text


def part_extent(surface, region, samples: int = 41) -> dict[str, list[float]]:
    """The part's x, y, z ranges (mm) over the region's (u, v) bounding box, sampled on a grid."""
    u0, v0, u1, v1 = region.bounds
    u, v = np.meshgrid(np.linspace(u0, u1, samples), np.linspace(v0, v1, samples), indexing="ij")
    inside = region.contains(u.ravel(), v.ravel())
    points = np.asarray(surface.point(u.ravel()[inside], v.ravel()[inside]), dtype=float).reshape(-1, 3)
    return {axis: [float(points[:, k].min()), float(points[:, k].max())] for k, axis in enumerate("xyz")}


def extent_text(extent: Mapping[str, list[float]]) -> str:
    """``x -50..50, y -50..50, z -15..-5 mm``."""
    return ", ".join(f"{a} {lo:.4g}..{hi:.4g}" for a, (lo, hi) in extent.items()) + " mm"


def _cutter(job) -> str:
    kind = job.plugin_name("cutter")
    options = job.plugin_options("cutter")
    text = f"{_CUTTER_NAMES.get(kind, kind)}, r = {options.get('radius', '?'):g} mm" if "radius" in options else kind
    if options.get("corner_radius") is not None:
        text += f", corner r = {options['corner_radius']:g} mm"
    return text


def _machine(job) -> str:
    options = job.plugin_options("machine")
    name = job.plugin_name("machine")
    file = options.get("file")
    return f"{name} ({getattr(file, 'name', file)})" if file is not None else name


def asked(job, surface=None, region=None) -> dict[str, str]:
    """What the job asks, as ``label: text`` in reading order (units in the text).

    ``surface`` and ``region``, when given, add the part's x, y, z extent.
    """
    o, post = job["orientation"], job["post"]
    lead = f"lead {o['lead']:g} deg" + (" (exactly)" if o["fixed_lead"] else " (at least; more where it would gouge)")
    return {
        "job": job.name,
        "surface": _surface(job),
        "region": _region(job, surface, region),
        "cutter": _cutter(job),
        "tolerance": f"scallop h = {job.scallop:g} mm, chord {job.chord_tolerance:g} mm, "
        f"kinematic {job.kinematic_tolerance:g} mm",
        "lead and tilt": f"{lead}, tilt {o['tilt']:g} deg",
        "machine": _machine(job),
        "grid and path": f"{job.plugin_name('grid')} grid, {job.plugin_name('path')} path",
        "feed": f"{post['feed']:g} mm/min ({post['plunge_feed']:g} plunge), programs: "
        + ", ".join(["apt-cl", *[f for f in post["formats"] if f != "apt-cl"]]),
        "csfc": __version__,
    }


#: (label, unit, what it measures) of every headline figure, by (report section, key).
FIGURES: tuple[tuple[str, str, str, str, str], ...] = (
    ("path", "cutting_length_mm", "CC cutting length", "mm",
     "the cutter-contact point's path on the surface over the cutting moves (the paper's path length)"),
    ("cl_path", "cutting_length_mm", "CL feed length", "mm",
     "the tool tip's path over the same cutting moves, as the program runs it: longer than the CC "
     "length where the tip swings round the contact point as the tool axis turns"),
    ("cl_path", "other_length_mm", "CL approach and retract length", "mm",
     "the tool tip's feed moves towards and away from the part"),
    ("cl_path", "rapid_length_mm", "CL rapid length", "mm", "the tool tip's rapid moves in the air"),
    ("machining_time", "total_s", "machining time", "min",
     "estimated: feed, acceleration and axis limits of the machine, rapids included"),
    ("verification", "max_scallop_mm", "max scallop", "mm", "highest scallop left, virtual machining"),
    ("verification", "p99_scallop_mm", "p99 scallop", "mm", "99 % of the surface is within this height"),
    ("verification", "max_gouge_mm", "max gouge", "mm", "deepest cut below the surface"),
    ("verification", "uncut_fraction", "uncut", "%", "share of the surface no cutting pose reached"),
)


def figures(report: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """The headline figures a report has: ``(label, value with unit, what it measures)``."""
    rows = []
    for section, key, label, unit, meaning in FIGURES:
        value = (report.get(section) or {}).get(key)
        if value is None or (section == "verification" and report["verification"].get("status") != "done"):
            continue
        if unit == "min":
            text = f"{value / 60.0:.2f} min ({value:.1f} s)"
        elif unit == "%":
            text = f"{100.0 * value:.2f} %"
        elif section in ("path", "cl_path"):
            text = f"{value:.1f} mm"
        else:
            text = f"{value:.4f} mm"
        rows.append((label, text, meaning))
    return rows


#: Report sections a reader looks at; everything else of a run report is a diagnostic.
HEADLINE = ("asked", "job", "verdict")
