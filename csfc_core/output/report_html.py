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
.bad { color: #a00; }
"""

#: Report sections of a run, in the order the page shows them.
RUN_SECTIONS = ("verdict", "grid", "path", "orientation", "kinematics", "cl_path", "machining_time", "programs", "verification")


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


def image(png: bytes, caption: str) -> str:
    """A figure with the PNG embedded as a data URI."""
    data = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img alt="{esc(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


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


def _pngs(files: Mapping[str, bytes]) -> list[tuple[str, bytes]]:
    return [(name, data) for name, data in sorted(files.items()) if name.endswith(".png")]


# --------------------------------------------------------------------- pages
def summary_rows(report: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """The headline figures of a run report (whatever stages ran)."""
    rows: list[tuple[str, Any]] = []
    g, p, t, v = (report.get(k) or {} for k in ("grid", "path", "machining_time", "verification"))
    verdict = report.get("verdict")
    if verdict:
        reasons = "; ".join(verdict.get("reasons", []))
        rows.append(("verdict", verdict["status"] + (f": {reasons}" if reasons else "")))
    if g:
        rows += [("grid generator", g.get("generator")), ("grid nodes", g.get("nodes"))]
    if p:
        rows += [
            ("path strategy", p.get("strategy")),
            ("cutting length (mm)", p.get("cutting_length_mm")),
            ("turns", p.get("turns")),
            ("retracts", p.get("retracts")),
        ]
    if t:
        rows.append(("estimated machining time (s)", t.get("total_s")))
    if v.get("status") == "done":
        rows += [
            ("max scallop (mm)", v.get("max_scallop_mm")),
            ("p99 scallop (mm)", v.get("p99_scallop_mm")),
            ("scallop tolerance (mm)", v.get("scallop_tolerance_mm")),
            ("max gouge (mm)", v.get("max_gouge_mm")),
            ("uncut fraction", v.get("uncut_fraction")),
        ]
    elif v:
        rows.append(("verification", v.get("status")))
    return rows


def report_page(title: str, report: Mapping[str, Any], files: Mapping[str, bytes]) -> str:
    """A run's page from its report dict and its files (every ``*.png`` is embedded)."""
    parts = [section("summary", table(["", "value"], summary_rows(report)))]
    for key in RUN_SECTIONS:
        value = report.get(key)
        if not value:
            continue
        if isinstance(value, list) and all(isinstance(v, Mapping) for v in value):
            parts.append(section(key, records_table(value)))
        elif isinstance(value, Mapping):
            parts.append(section(key, dict_table(value)))
    pictures = [image(data, name) for name, data in _pngs(files)]
    if pictures:
        parts.append(section("plots", *pictures))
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
) -> str:
    """A page with one results table (``columns``: (key, heading)) and figures (caption, PNG)."""
    body = table([h for _, h in columns], [[r.get(k) for k, _ in columns] for r in rows])
    failed = [r for r in rows if str(r.get("status", "pass")).split(":")[0] not in ("pass", "unverified")]
    parts = [section("results", body)]
    if failed:
        notes = "".join(f"<li><b>{esc(r.get('folder', ''))}</b>: {esc(r.get('status'))}</li>" for r in failed)
        parts.append(section("failures", f'<ul class="bad">{notes}</ul>'))
    parts.extend(extra)
    if images:
        parts.append(section("plots", *(image(data, caption) for caption, data in images)))
    return html_page(title, parts, intro)
