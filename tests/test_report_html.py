"""report.html: parses, embeds every PNG as a data URI, links to nothing, escapes report text."""

from __future__ import annotations

import base64
from html.parser import HTMLParser
from pathlib import Path

import pytest

from _jobs import BUMP_JOB
from csfc_core.output import report_html
from csfc_core.contracts.job import load_job_text
from csfc_core.drivers.pipeline import run_job
from csfc_core.contracts.registry import default_registry

JOB = BUMP_JOB

VOID = {"meta", "img", "br", "hr", "link", "input"}


class Page(HTMLParser):
    """Collects tags, attributes and text; checks that non-void tags nest properly."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str, str]] = []
        self.text: list[str] = []
        self.errors: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs += [(tag, k, v or "") for k, v in attrs]
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(f"unbalanced </{tag}>")

    def handle_data(self, data):
        self.text.append(data)


def parse(page: str) -> Page:
    parser = Page()
    parser.feed(page)
    parser.close()
    assert not parser.errors and not parser.stack, (parser.errors, parser.stack)
    return parser


def assert_self_contained(parser: Page) -> None:
    assert not {"script", "link", "iframe", "object", "embed", "base"} & set(parser.tags)
    for tag, key, value in parser.attrs:
        if key in ("src", "href", "action", "srcset", "poster", "data"):
            assert value.startswith(("data:", "#")), (tag, key, value[:60])
        assert not value.lower().startswith(("http:", "https:", "//")), (tag, key, value[:60])


@pytest.fixture(scope="module")
def run_result():
    job = load_job_text(JOB, source="small.toml", base_dir=Path("."), registry=default_registry(), name="small")
    return run_job(job, default_registry())


def test_run_writes_a_self_contained_report(run_result):
    files = run_result.outputs.files
    page = files["report.html"].decode("utf-8")
    parser = parse(page)
    assert_self_contained(parser)
    sources = [v for tag, k, v in parser.attrs if tag == "img" and k == "src"]
    embedded = [base64.b64decode(s.split(",", 1)[1]) for s in sources]
    pngs = [data for name, data in sorted(files.items()) if name.endswith(".png")]
    assert {"grid.png", "toolpath.png", "scallop.png"} <= {n for n in files if n.endswith(".png")}
    assert embedded == pngs and all(s.startswith("data:image/png;base64,") for s in sources)
    text = " ".join(parser.text)
    headings = ["what was asked", "verdict", "figures", "pictures", "grid", "path", "verification", "machining_time"]
    for heading in headings:
        assert heading in parser.text, heading
    # The reader's order: what was asked, the verdict, the figures, the pictures; diagnostics last, collapsed.
    order = [parser.text.index(h) for h in headings[:4]]
    assert order == sorted(order)
    assert page.index("<details>") > page.index("pictures") and page.index("<h3>grid</h3>") > page.index("<details>")
    report = run_result.report
    for label in ("surface", "region", "cutter", "tolerance", "lead and tilt", "machine", "csfc"):
        assert label in parser.text and report["asked"][label] in parser.text, label
    assert "scallop h = 0.2 mm" in report["asked"]["tolerance"] and "r = 3 mm" in report["asked"]["cutter"]
    assert report["verdict"]["status"] in parser.text
    length = report["path"]["cutting_length_mm"]
    assert f"{length:.1f} mm" in text and "CC cutting length" in text and "CL feed length" in text
    assert f"{report['cl_path']['cutting_length_mm']:.1f} mm" in text
    figcaptions = page.count("<figcaption>")
    assert figcaptions == len(sources) and "scallop height left by virtual machining" in page.lower()


def test_report_text_is_escaped():
    report = {"path": {"strategy": "<script>alert(1)</script>", "note": 'a "quoted" & <b>bold</b>'}}
    page = report_html.report_page('<img src="https://example.com/x.png">', report, {"x.png": b"\x89PNG fake"})
    parser = parse(page)
    assert_self_contained(parser)
    assert "<script>" not in page and "<b>bold</b>" not in page
    assert "<script>alert(1)</script>" in " ".join(parser.text)  # shown as text, not markup
    assert [t for t in parser.tags if t == "img"] == ["img"]  # only the embedded PNG


def test_table_page_for_compare_rows():
    rows = [
        {"grid": "iso", "strategy": "csfc", "path_length_mm": 123.456789, "status": "ok", "folder": "iso-csfc"},
        {"grid": "iso", "strategy": "zigzag", "status": "error: job.toml: path: no", "folder": "iso-zigzag"},
    ]
    page = report_html.table_page("compare", [("grid", "grid"), ("path_length_mm", "length"), ("status", "status")],
                                  rows, images=[("chart", b"PNGDATA")])
    parser = parse(page)
    assert_self_contained(parser)
    assert "123.457" in parser.text and "error: job.toml: path: no" in " ".join(parser.text)
    assert ("img", "src", "data:image/png;base64," + base64.b64encode(b"PNGDATA").decode()) in parser.attrs


def test_flatten_and_format():
    assert report_html.flatten({"b": {"y": 1, "x": [1.0, 2.5]}, "a": None}) == [("a", None), ("b.x", [1.0, 2.5]), ("b.y", 1)]
    assert report_html.fmt(1 / 3) == "0.333333" and report_html.fmt(list(range(20))) == "[20 items]"
    assert report_html.fmt(True) == "yes" and report_html.fmt(None) == ""
