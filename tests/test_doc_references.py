"""References to documentation pages resolve: ``docs/<page>.md`` is a file, ``#anchor`` a heading on it.

Code comments, docstrings, tests, benchmarks and machine files point at the
site's pages in the form ``docs/algorithms.md#strip-width-of-a-flat-end``.
This scans them (and the Markdown pages under ``docs/``) for every such
reference and fails, naming the file and line, when the page does not exist
or the anchor is not a heading on it. Anchors are computed the way
Python-Markdown's ``toc`` extension (which mkdocs uses) makes them by default:
ASCII-folded, punctuation removed, lower case, runs of spaces and hyphens
turned into one hyphen, ``_1``, ``_2``, ... appended to repeated headings;
an explicit ``{#id}`` (attr_list) wins.

It also fails on an old-style reference to the algorithms notes by section
number (the page name followed by a section sign) that is not a
``docs/...`` reference.
"""

from __future__ import annotations

import html
import re
import unicodedata
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: Trees whose files may refer to documentation pages, and the suffixes scanned there.
SOURCES = {
    "csfc_core": (".py",),
    "plugins": (".py", ".toml"),
    "postprocessors": (".py",),
    "tests": (".py",),
    "benchmarks": (".py",),
    "docs": (".md",),
}
SKIP_PARTS = {"__pycache__", "build", "dist", ".git"}

#: ``docs/<page>.md`` with an optional ``#anchor``; not part of a longer path or URL.
REFERENCE = re.compile(r"(?<![\w/.-])docs/(?P<page>(?:[\w.-]+/)*[\w.-]+\.md)(?:#(?P<anchor>[\w-]+))?")
#: The page name and a section sign, without the ``docs/`` prefix.
BARE_SECTION = re.compile(r"(?<![\w/.-])(?<!docs/)algorithms\.md\s*\u00a7")

FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
ATX = re.compile(r"^\s{0,3}(#{1,6})[ \t]+(?P<text>.*?)(?:[ \t]+#+)?[ \t]*$")
SETEXT = re.compile(r"^\s{0,3}(=+|-+)\s*$")
EXPLICIT_ID = re.compile(r"\s*\{:?[^}]*#(?P<id>[\w-]+)[^}]*\}\s*$")


def slugify(text: str) -> str:
    """Python-Markdown's default ``toc`` slug of a heading's text."""
    value = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    value = re.sub(r"[^\w\s-]", "", value).strip().lower()
    return re.sub(r"[-\s]+", "-", value)


def heading_text(markdown: str) -> str:
    """The text a heading renders to: links to their labels, no code or emphasis markers, no tags."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", markdown)
    text = re.sub(r"<[^>]+>", "", text)
    text = text.replace("`", "").replace("*", "")
    return html.unescape(text)


def headings(markdown: str) -> list[str]:
    """Heading texts of a page in order, outside fenced code blocks (ATX and setext)."""
    out: list[str] = []
    fence: str | None = None
    previous = ""
    for line in markdown.splitlines():
        match = FENCE.match(line)
        if fence is not None:
            if match and match.group(1)[0] == fence[0] and len(match.group(1)) >= len(fence):
                fence = None
            previous = ""
            continue
        if match:
            fence = match.group(1)
            previous = ""
            continue
        atx = ATX.match(line)
        if atx:
            out.append(atx.group("text"))
            previous = ""
            continue
        if SETEXT.match(line) and previous.strip() and not previous.lstrip().startswith(("|", "-", "*", ">")):
            out.append(previous.strip())
            previous = ""
            continue
        previous = line
    return out


def anchors(markdown: str) -> list[str]:
    """The ids mkdocs gives the headings of a page, in order."""
    seen: set[str] = set()
    out = []
    for raw in headings(markdown):
        explicit = EXPLICIT_ID.search(raw)
        if explicit:
            slug = explicit.group("id")
        else:
            slug = slugify(heading_text(raw))
            if slug in seen:  # toc's unique(): slug_1, slug_2, ...
                n = 1
                while f"{slug}_{n}" in seen:
                    n += 1
                slug = f"{slug}_{n}"
        seen.add(slug)
        out.append(slug)
    return out


@lru_cache(maxsize=None)
def page_anchors(page: str) -> frozenset[str] | None:
    """Anchors of ``docs/<page>``, or None when there is no such page."""
    path = DOCS / page
    if not path.is_file():
        return None
    return frozenset(anchors(path.read_text(encoding="utf-8")))


def scanned_files() -> list[Path]:
    files = []
    for tree, suffixes in SOURCES.items():
        for path in sorted((ROOT / tree).rglob("*")):
            parts = set(path.relative_to(ROOT).parts)
            if path.is_file() and path.suffix in suffixes and not parts & SKIP_PARTS:
                if not any(part.endswith(".egg-info") for part in parts):
                    files.append(path)
    return files


def _name(path: Path) -> str:
    try:
        return path.relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def broken_references(files: list[Path]) -> list[str]:
    """``file:line: reference: what is wrong`` for every reference that does not resolve."""
    problems = []
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for match in REFERENCE.finditer(line):
                page, anchor = match.group("page"), match.group("anchor")
                where = f"{_name(path)}:{number}: {match.group(0)}"
                found = page_anchors(page)
                if found is None:
                    problems.append(f"{where}: docs/{page} is not a file in the repository")
                elif anchor is not None and anchor not in found:
                    problems.append(f"{where}: no heading on docs/{page} has the anchor #{anchor}")
    return problems


def test_the_scan_covers_the_sources():
    files = scanned_files()
    names = {p.relative_to(ROOT).as_posix() for p in files}
    assert "docs/algorithms.md" in names
    assert "plugins/csfc_cutters/flat.py" in names
    assert "plugins/csfc_machines/machines/maho600e.toml" in names
    references = sum(len(REFERENCE.findall(p.read_text(encoding="utf-8"))) for p in files)
    assert references >= 25, "the code refers to the algorithms page in many places; the pattern finds too few"


def test_every_docs_reference_resolves():
    problems = broken_references(scanned_files())
    assert not problems, "references to missing pages or headings:\n" + "\n".join(problems)


def test_no_bare_section_references_remain():
    problems = []
    for path in scanned_files():
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if BARE_SECTION.search(line):
                problems.append(f"{path.relative_to(ROOT).as_posix()}:{number}: {line.strip()}")
    message = "section references without docs/ (point at a heading of the page in docs/):\n"
    assert not problems, message + "\n".join(problems)


def test_the_checks_catch_a_broken_reference(tmp_path):
    docs = "docs" + "/"  # spelled apart so that this file holds no broken reference itself
    good = tmp_path / "good.py"
    good.write_text(f"# see {docs}algorithms.md#strip-width-of-a-flat-end and {docs}concepts.md\n", encoding="utf-8")
    bad = tmp_path / "bad.py"
    bad.write_text(f"x = 1\n# see {docs}algorithms.md#no-such-heading, {docs}no-such-page.md\n", encoding="utf-8")
    assert broken_references([good]) == []
    problems = broken_references([bad])
    assert problems == [
        f"{bad.as_posix()}:2: {docs}algorithms.md#no-such-heading: no heading on {docs}algorithms.md has the anchor "
        "#no-such-heading",
        f"{bad.as_posix()}:2: {docs}no-such-page.md: {docs}no-such-page.md is not a file in the repository",
    ]
    old = "see algorithms" + ".md \u00a73.1"
    assert BARE_SECTION.search(old)
    assert not BARE_SECTION.search("see " + docs + old[4:])


@pytest.mark.parametrize(
    ("heading", "anchor"),
    [
        ("Strip width of a flat end", "strip-width-of-a-flat-end"),
        ("The harmonic functional, Eq. 1", "the-harmonic-functional-eq-1"),
        ("Track insertion, Eqs. 2 and 3", "track-insertion-eqs-2-and-3"),
        ("Brackbill–Saltzman `volume` term", "brackbillsaltzman-volume-term"),
        ("Größe & [Link](x.md)", "groe-link"),
    ],
)
def test_slugs_follow_the_toc_extension(heading, anchor):
    assert slugify(heading_text(heading)) == anchor


def test_anchors_match_python_markdown():
    """The computed anchors of every page are the ids Python-Markdown's toc gives its headings."""
    markdown = pytest.importorskip("markdown")
    pytest.importorskip("pymdownx")
    for path in sorted(DOCS.rglob("*.md")):
        if "examples" in path.parts:
            continue
        text = path.read_text(encoding="utf-8")
        rendered = markdown.markdown(
            text, extensions=["toc", "attr_list", "tables", "admonition", "def_list", "pymdownx.superfences"]
        )
        ids = re.findall(r"<h[1-6][^>]*\bid=\"([^\"]+)\"", rendered)
        assert anchors(text) == ids, path.relative_to(ROOT).as_posix()
