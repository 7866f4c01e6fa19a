"""Self-contained ``report.html`` for ``csfc run``, ``csfc compare`` and ``csfc sweep``.

One file with the tables of the report and the PNG plots embedded as base64
``data:`` URIs: no scripts, no style sheets or fonts from elsewhere, no links
to follow, so it opens from disk in any browser without a server. Every text
taken from a report is escaped. The page holds no wall-clock times or dates,
so the same job gives the same bytes.

Examples
--------
>>> page = html_page("demo", [section("numbers", table(["a", "b"], [[1, 2.5]]))])
>>> page.startswith("<!DOCTYPE html>") and ">2.5</td>" in page and "http" not in page
True
"""

from __future__ import annotations

import base64
import html
import json
from typing import Any, Iterable, Mapping, Sequence

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 80em; padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figcaption { font-size: 0.9em; color: #555; }
img { max-width: 100%; height: auto; border: 1px solid #ddd; }
.bad { color: #a00; } .good { color: #070; }
details { margin-top: 2em; } summary { cursor: pointer; font-weight: bold; }
"""

#: Captions of the pictures a run writes (file name -> what it shows).
CAPTIONS = {
    "grid.png": "The grid: cutter-contact nodes on the part's x, y (mm), z as contours.",
    "grid.svg": "The grid: cutter-contact nodes on the part's x, y (mm), z as contours.",
    "toolpath.png": "The tool path on the part's x, y (mm), z as contours; a 3-D view with tool-axis vectors "
    "at intervals and the approach, retract and linking moves.",
    "toolpath.svg": "The tool path on the part's x, y (mm), z as contours; a 3-D view with tool-axis vectors "
    "at intervals and the approach, retract and linking moves.",
    "scallop.png": "Scallop height left by virtual machining on the part's x, y (mm); the colour scale covers "
    "the measured range with the tolerance marked, the maximum is marked.",
    "scallop.svg": "Scallop height left by virtual machining on the part's x, y (mm); the colour scale covers "
    "the measured range with the tolerance marked, the maximum is marked.",
}

#: Report sections of a run, in the order the page shows them.
RUN_SECTIONS = ("verdict", "estimate", "grid", "path", "orientation", "kinematics", "cl_path", "machining_time", "programs", "verification")


def esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def fmt(value: Any) -> str:
    """A value as table text: floats to 6 significant digits, lists compact."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        if len(value) > 12:
            return f"[{len(value)} items]"
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True, default=str)
    return str(value)


def _cell(value: Any) -> str:
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    return f'<td class="num">{esc(fmt(value))}</td>' if numeric else f"<td>{esc(fmt(value))}</td>"


def table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """An HTML table; cells are formatted with :func:`fmt` and escaped."""
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def flatten(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Nested dicts as ``(dotted key, value)`` pairs, in key order."""
    pairs: list[tuple[str, Any]] = []
    for key in sorted(data):
        value = data[key]
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            pairs.extend(flatten(value, name + "."))
        else:
            pairs.append((name, value))
    return pairs


def dict_table(data: Mapping[str, Any]) -> str:
    return table(["key", "value"], flatten(data))


def records_table(records: Sequence[Mapping[str, Any]]) -> str:
    """A list of dicts as one table, columns in first-seen order."""
    keys = list(dict.fromkeys(k for r in records for k in r))
    return table(keys, [[r.get(k) for k in keys] for r in records])


def is_svg(data: bytes) -> bool:
    head = data[:200].lstrip()
    return head.startswith(b"<svg") or (head.startswith(b"<?xml") and b"<svg" in data[:1000])


def image(picture: bytes, caption: str) -> str:
    """A figure with the picture (PNG or SVG) embedded as a data URI and its caption under it."""
    data = base64.b64encode(picture).decode("ascii")
    mime = "image/svg+xml" if is_svg(picture) else "image/png"
    return (
        f'<figure><img alt="{esc(caption)}" src="data:{mime};base64,{data}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def details(title: str, *parts: str) -> str:
    """A collapsed section (internal diagnostics): closed until the reader opens it."""
    return f"<details><summary>{esc(title)}</summary>{''.join(parts)}</details>"


def asked_section(asked: Mapping[str, Any]) -> str:
    """What was asked: the job's parameters, one row each."""
    return section("what was asked", table(["", ""], list(asked.items())))


def verdict_section(verdict: Mapping[str, Any] | None) -> str:
    """The verdict in words: pass, fail or unverified, and every reason."""
    if not verdict:
        return section("verdict", "<p>no verdict: the run did not get that far</p>")
    status = verdict["status"]
    style = "good" if status == "pass" else "bad" if status == "fail" else ""
    reasons = "".join(f"<li>{esc(r)}</li>" for r in verdict.get("reasons", []))
    return section("verdict", f'<p class="{style}"><b>{esc(status)}</b></p>' + (f"<ul>{reasons}</ul>" if reasons else ""))


def section(title: str, *parts: str) -> str:
    return f"<section><h2>{esc(title)}</h2>{''.join(parts)}</section>"


def html_page(title: str, parts: Sequence[str], intro: str = "") -> str:
    """The whole document: inline style, the title, then the parts."""
    lead = f"<p>{esc(intro)}</p>" if intro else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{_STYLE}</style></head>"
        f"<body><h1>{esc(title)}</h1>{lead}{''.join(parts)}</body></html>\n"
    )


def _pictures(files: Mapping[str, bytes]) -> list[tuple[str, bytes]]:
    return [(name, data) for name, data in sorted(files.items()) if name.endswith((".png", ".svg"))]


# --------------------------------------------------------------------- pages
def report_page(title: str, report: Mapping[str, Any], files: Mapping[str, bytes]) -> str:
    """A run's page: what was asked, the verdict, the figures with units, the pictures with captions,
    then every report section in a collapsed "details" section."""
    from csfc_core.output.summary import figures

    parts = []
    if report.get("asked"):
        parts.append(asked_section(report["asked"]))
    parts.append(verdict_section(report.get("verdict")))
    rows = figures(report)
    if rows:
        parts.append(section("figures", table(["figure", "value", "what it measures"], rows)))
    pictures = [image(data, f"{CAPTIONS.get(name, name)} ({name})") for name, data in _pictures(files)]
    if pictures:
        parts.append(section("pictures", *pictures))
    diagnostics = []
    for key in RUN_SECTIONS:
        value = report.get(key)
        if not value or key == "verdict":
            continue
        if isinstance(value, list) and all(isinstance(v, Mapping) for v in value):
            diagnostics.append(f"<h3>{esc(key)}</h3>" + records_table(value))
        elif isinstance(value, Mapping):
            diagnostics.append(f"<h3>{esc(key)}</h3>" + dict_table(value))
    if diagnostics:
        parts.append(details("details: every figure of report.json (internal diagnostics included)", *diagnostics))
    return html_page(title, parts)


def run_report(job_name: str, report: Mapping[str, Any], files: Mapping[str, bytes]) -> str:
    """``report.html`` of ``csfc run``: the report's tables and the run's PNGs."""
    return report_page(f"csfc run: {job_name}", report, files)


def table_page(
    title: str,
    columns: Sequence[tuple[str, str]],
    rows: Sequence[Mapping[str, Any]],
    *,
    intro: str = "",
    images: Sequence[tuple[str, bytes]] = (),
    extra: Sequence[str] = (),
    asked: Mapping[str, Any] | None = None,
    notes: Sequence[str] = (),
    diagnostics: Sequence[tuple[str, str]] = (),
) -> str:
    """A page of many runs: what was asked, the verdicts (how many passed, and why the others
    failed), one results table (``columns``: (key, heading)), notes on its figures, pictures
    (caption, PNG or SVG) and the diagnostics (``(key, heading)`` columns) collapsed."""
    parts = [asked_section(asked)] if asked else []
    failed = [r for r in rows if str(r.get("status", "pass")).split(":")[0] not in ("pass", "unverified")]
    passed = sum(1 for r in rows if str(r.get("status", "")).split(":")[0] == "pass")
    verdict = f'<p class="{"bad" if failed else "good"}"><b>{passed} of {len(rows)} passed</b></p>'
    if failed:
        verdict += '<ul class="bad">' + "".join(
            f"<li><b>{esc(r.get('folder', ''))}</b>: {esc(r.get('status'))}</li>" for r in failed) + "</ul>"
    parts.append(section("verdict", verdict))
    body = table([h for _, h in columns], [[r.get(k) for k, _ in columns] for r in rows])
    parts.append(section("results", body, *(f"<p>{esc(n)}</p>" for n in notes)))
    parts.extend(extra)
    if images:
        parts.append(section("pictures", *(image(data, caption) for caption, data in images)))
    if diagnostics:
        keys = [("folder", "folder"), *diagnostics]
        parts.append(details("details: internal diagnostics",
                             table([h for _, h in keys], [[r.get(k) for k, _ in keys] for r in rows])))
    return html_page(title, parts, intro)
