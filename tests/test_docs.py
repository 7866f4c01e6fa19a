"""The documentation: generated pages are up to date, every hook and plugin is on them,
the site's navigation is complete, and the tutorials show the example packages whole.

The tutorials themselves run as tests through ``docs/conftest.py`` (sybil).
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

import pytest

from csfc_core.contracts import hookspecs
from csfc_core.drivers import docgen
from csfc_core.contracts.kinds import KINDS
from csfc_core.contracts.registry import Registry

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = DOCS / "examples"


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.from_entry_points()


@pytest.fixture(scope="module")
def pages(registry) -> dict[str, str]:
    return docgen.pages(registry)


def test_generated_pages_are_up_to_date(pages):
    for name, text in pages.items():
        committed = DOCS / name
        assert committed.is_file(), f"docs/{name} is missing: run python -m csfc_core.drivers.docgen docs"
        assert committed.read_text(encoding="utf-8") == text, (
            f"docs/{name} is out of date: run python -m csfc_core.drivers.docgen docs"
        )


def test_every_hook_is_on_the_hook_page(pages):
    text = pages["hooks.md"]
    for name in (kind.hook for kind in KINDS.values()):
        section = text.split(f"## `{name}(", 1)
        assert len(section) == 2, f"hook {name} is not in docs/hooks.md"
        body = section[1].split("\n## ", 1)[0]
        assert len(body.split("\n", 1)[1].strip()) > 60, f"hook {name} has no documentation"


def test_every_builtin_plugin_is_on_the_plugin_page(pages, registry):
    text = pages["plugin-reference.md"]
    for kind in KINDS:
        builtins = docgen.builtin(registry, kind)
        assert builtins, f"csfc registers no {kind} plugin"
        for reg in builtins:
            heading = f"### `{reg.name}`\n"
            assert heading in text, f"{kind} plugin {reg.name} is not in docs/plugin-reference.md"
            body = text.split(heading, 1)[1].split("\n### ", 1)[0]
            assert reg.description in body
            target = reg.load()
            for option in getattr(target, "options", docgen.Schema()).options:
                assert f"| `{option.name}` |" in body, f"{kind} {reg.name}: option {option.name} is not documented"


def test_every_command_is_on_the_cli_page(pages):
    import typer.main

    from csfc_core.drivers.cli import app

    command = typer.main.get_command(app)
    for name in command.commands:
        assert f"## `csfc {name}`" in pages["cli.md"]
        assert f"Usage: csfc {name} " in pages["cli.md"]


def test_third_party_plugins_stay_off_the_reference(registry):
    """A plugin installed beside csfc must not change the committed pages."""
    import types

    from csfc_core import hookimpl
    from csfc_core.contracts.interfaces import PathStrategy

    class Other(PathStrategy):
        """Someone else's strategy."""

        name = "someone-elses"
        description = "Not csfc's."

        def plan(self, request):  # pragma: no cover - never run
            raise NotImplementedError

    module = types.ModuleType("someone_elses_plugin")
    module.csfc_register_paths = hookimpl(lambda registry: registry.add(Other))
    with_other = Registry.from_entry_points(extra=[("other", module, "someone-else")])
    assert "someone-elses" in with_other.names("path")
    assert docgen.pages(with_other) == docgen.pages(registry)


def test_type_names_read_well():
    from csfc_core.contracts.schema import LOOP, POINT2, ListOf

    assert docgen.type_name(LOOP) == "list of lists of 2 numbers"
    assert docgen.type_name(ListOf(POINT2, length=4)) == "list of 4 lists of 2 numbers"


def _nav_pages(nav) -> list[str]:
    out = []
    for item in nav:
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, dict):
            for value in item.values():
                out.extend(_nav_pages(value) if isinstance(value, list) else [value])
    return out


def test_every_page_is_in_the_navigation():
    yaml = pytest.importorskip("yaml")

    class Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may use !!python/name tags (extensions); they are not pages.
    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)
    config = yaml.load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"), Loader=Loader)
    listed = set(_nav_pages(config["nav"]))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md") if "examples" not in p.parts}
    assert pages - listed == set(), "pages missing from mkdocs.yml nav"
    assert listed - pages == set(), "nav entries without a page"
    for name in docgen.pages(Registry()):
        assert name in listed


def _file_blocks(page: Path) -> dict[str, str]:
    text = page.read_text(encoding="utf-8")
    return dict(re.findall(r'^```[\w+-]+ title="([^"]+)"[^\n]*\n(.*?)^```', text, flags=re.MULTILINE | re.DOTALL))


@pytest.mark.parametrize(
    ("package", "tutorial"),
    [("csfc_diagonal_path", "path-plugin.md"), ("csfc_acme_post", "post-plugin.md")],
)
def test_tutorial_shows_the_whole_example_package(package, tutorial):
    shown = _file_blocks(DOCS / "tutorials" / tutorial)
    shipped = {
        p.relative_to(EXAMPLES).as_posix(): p.read_text(encoding="utf-8")
        for p in (EXAMPLES / package).rglob("*")
        if p.is_file() and not any(part in ("build", "__pycache__") or part.endswith(".egg-info") for part in p.parts)
    }
    assert shipped, f"docs/examples/{package} is empty"
    for path, text in shipped.items():
        assert shown.get(path) == text, f"{tutorial} does not show docs/examples/{path} as it is"


@pytest.mark.parametrize("package", ["csfc_diagonal_path", "csfc_acme_post"])
def test_example_package_declares_its_entry_point(package):
    project = tomllib.loads((EXAMPLES / package / "pyproject.toml").read_text(encoding="utf-8"))
    entry_points = project["project"]["entry-points"]["csfc.plugins"]
    assert list(entry_points.values()) == [f"{package}.plugin"]
    assert (EXAMPLES / package / package / "plugin.py").is_file()


def test_example_plugins_register_documented_classes(monkeypatch):
    """The example packages are plugins like any other: registered, with docstrings and option docs."""
    for package in ("csfc_diagonal_path", "csfc_acme_post"):
        monkeypatch.syspath_prepend(str(EXAMPLES / package))
    import importlib

    from csfc_core.contracts.kind_registry import KindRegistry

    try:
        for package, kind, hook, name in [
            ("csfc_diagonal_path", "path", "csfc_register_paths", "diagonal"),
            ("csfc_acme_post", "post", "csfc_register_posts", "acme"),
        ]:
            module = importlib.import_module(f"{package}.plugin")
            kind_registry = KindRegistry(kind, package=package)
            getattr(module, hook)(registry=kind_registry)
            (reg,) = kind_registry.registrations
            assert reg.name == name and reg.description
            cls = reg.load()
            assert (cls.__doc__ or "").strip()
            assert all(o.doc.strip() for o in cls.options.options)
    finally:
        for name in [m for m in sys.modules if m.startswith(("csfc_diagonal_path", "csfc_acme_post"))]:
            del sys.modules[name]


@pytest.mark.parametrize("shape", [(2, 2), (3, 7), (8, 5), (6, 6)])
def test_diagonal_example_visits_every_node_once_in_grid_steps(monkeypatch, shape):
    monkeypatch.syspath_prepend(str(EXAMPLES / "csfc_diagonal_path"))
    import importlib

    import numpy as np

    try:
        plugin = importlib.import_module("csfc_diagonal_path.plugin")
        order = plugin.diagonal_order(*shape)
        assert sorted(map(tuple, order.tolist())) == [(i, j) for i in range(shape[0]) for j in range(shape[1])]
        steps = np.abs(np.diff(order, axis=0))
        assert steps.max() == 1 and steps.sum(axis=1).min() >= 1  # one grid step: an edge or a cell diagonal
        ok = plugin.steps_on_surface(np.ones((shape[0] - 1, shape[1] - 1), bool), order[:-1], order[1:])
        assert ok.all()  # a full grid is one piece
    finally:
        for name in [m for m in sys.modules if m.startswith("csfc_diagonal_path")]:
            del sys.modules[name]
