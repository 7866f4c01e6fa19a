"""Figures in the docs' prose, written from measured runs: ``<!-- fig PATH -->TEXT<!-- /fig -->``.

A page that quotes a measured figure marks it, and ``python -m
csfc_core.drivers.measured docs`` (with ``--render`` too) rewrites every marked
TEXT from its source; ``tests/test_measured_figures.py`` fails when a page's
TEXT is not what its source gives. ``PATH`` is ``source/key/.../key[:format]``:

* the sources are the artefacts of measured runs in ``docs/measured/``
  (``table1``: ``csfc compare`` of Example 1, see :mod:`.measured`; ``grids``:
  ``benchmarks/grids.py``), each with the machine its times were measured on,
  and the cheap figures computed afresh every time (``estimate``: the size
  estimate of Example 1; ``bound``: its lower bound at the leads 0, 1, 2 and
  5 degrees; ``ridge``: strip widths across its ridge, local and swept;
  ``turns``: the turns of a CSFC without and with a turn cost),
  which the test therefore checks against a fresh run;
* a key picks a table's entry; ``k=v`` (``;`` between several) picks the row of
  a list whose ``k`` reads ``v``;
* ``format`` is a Python format spec; a ``,`` in it groups thousands with a
  narrow space.

Examples
--------
>>> render_text("bound <!-- fig a/b=2/c:.1f -->?<!-- /fig --> mm", {"a": [{"b": 2, "c": 1839.54}]})
'bound <!-- fig a/b=2/c:.1f -->1839.5<!-- /fig --> mm'
"""

from __future__ import annotations

import json
import re
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

MARK = re.compile(r"<!-- fig (?P<path>[^>]+?) -->(?P<text>.*?)<!-- /fig -->", re.DOTALL)
#: The leads (degrees) the ``bound`` source measures Example 1's lower bound at.
BOUND_LEADS = (0.0, 1.0, 2.0, 5.0)
#: Artefacts of measured runs, by source name (paths in the docs folder).
ARTEFACTS = {"table1": Path("measured") / "table1.json", "grids": Path("measured") / "grids.json"}
#: The figures' sources: artefacts of measured runs, then the cheap figures computed afresh.
SOURCES = ("table1", "grids", "estimate", "bound", "ridge", "turns")
#: Pages whose every figure comes from the docs generators or another script: not scanned.
GENERATED = ("job-file.md", "hooks.md", "cli.md", "plugin-reference.md", "pipeline.md", "table1.md")


def lookup(tree: Any, path: str) -> Any:
    """The value at ``path`` (keys and ``k=v`` row selectors, ``/`` between them) in ``tree``."""
    value = tree
    for step in path.split("/"):
        if isinstance(value, list):
            wanted = dict(part.split("=", 1) for part in step.split(";"))
            rows = [row for row in value if all(str(row.get(k)) == v for k, v in wanted.items())]
            if len(rows) != 1:
                raise KeyError(f"{path}: {len(rows)} rows match {step!r}")
            value = rows[0]
        else:
            if step not in value:
                raise KeyError(f"{path}: no {step!r} (there are {', '.join(map(str, value)) or 'none'})")
            value = value[step]
    return value


def figure(sources: Mapping[str, Any], path: str) -> str:
    """The text of the figure ``path`` (``source/keys[:format]``)."""
    where, _, spec = path.partition(":")
    value = lookup(sources, where)
    text = format(value, spec)
    return text.replace(",", "\u202f") if "," in spec else text


def render_text(text: str, sources: Mapping[str, Any]) -> str:
    """``text`` with every marked figure rewritten from ``sources``."""
    return MARK.sub(lambda m: f"<!-- fig {m['path']} -->{figure(sources, m['path'])}<!-- /fig -->", text)


def figures_in(text: str) -> list[tuple[str, str]]:
    """The ``(path, text)`` of every marked figure in ``text``."""
    return [(m["path"], m["text"]) for m in MARK.finditer(text)]


def pages(docs: Path) -> list[Path]:
    """The pages whose prose may quote figures: every page under ``docs`` but the generated
    ones, and the repository's README beside it."""
    found = [p for p in sorted(docs.rglob("*.md")) if p.relative_to(docs).as_posix() not in GENERATED
             and "api" not in p.relative_to(docs).parts and "examples" not in p.relative_to(docs).parts]
    readme = docs.parent / "README.md"
    return found + ([readme] if readme.is_file() else [])


class Sources(Mapping[str, Any]):
    """The figures' sources: the committed artefacts and, only when a page asks, the fresh figures."""

    def __init__(self, docs: Path):
        self.docs = docs

    def _artefact(self, name: str) -> dict[str, Any]:
        return json.loads((self.docs / ARTEFACTS[name]).read_text(encoding="utf-8"))

    @cached_property
    def table1(self) -> dict[str, Any]:
        a = self._artefact("table1")
        bound = a["lower_bound"]["lower_bound_mm"]
        for cell in a["cells"]:
            if cell.get("paper_mm"):
                cell["paper_to_bound"] = cell["paper_mm"] / bound
        a["times"]["wall_min"] = a["times"]["wall_s"] / 60.0
        a["machine"] = machine_text(a["measured_on"])
        return a

    @cached_property
    def grids(self) -> dict[str, Any]:
        a = self._artefact("grids")
        a["machine"] = machine_text(a["measured_on"])
        return a

    @cached_property
    def _example1(self):
        from csfc_core.contracts.job import load_job_text
        from csfc_core.contracts.registry import default_registry

        registry = default_registry()
        text = registry.load("example", "unimodal").text  # the job csfc compare unimodal runs
        return load_job_text(text, source="unimodal.toml", base_dir=self.docs, registry=registry, name="unimodal"), registry

    @cached_property
    def estimate(self) -> dict[str, Any]:
        from csfc_core.drivers.pipeline import run_job

        job, registry = self._example1
        return run_job(job, registry, until="strip", plots=False).report["estimate"]

    @cached_property
    def bound(self) -> list[dict[str, Any]]:
        from csfc_core.drivers.steps import prepare
        from csfc_core.stages.bound import lower_bound

        job, registry = self._example1
        rows = []
        for lead in BOUND_LEADS:
            setup = prepare(job.with_overrides(registry, orientation={"lead": lead}), registry)
            rows.append({"lead": lead, **lower_bound(setup.strip, setup.region)})
        return rows

    @cached_property
    def ridge(self) -> dict[str, Any]:
        """Strip widths crossing Example 1's ridge along u at its crest, (u, v) = (0.5, 0.5):
        the local model's, and the swept tool's on either side for a feed each way."""
        import numpy as np

        from csfc_core.drivers.steps import prepare
        from csfc_core.stages.swept_strip import swept_halfwidths

        job, registry = self._example1
        strip = prepare(job.with_overrides(registry, tolerance={"strip": "local"}), registry).strip
        at = np.array([0.5, 0.5])
        left, right = swept_halfwidths(strip, at, at, np.array([0.0, np.pi]))
        local = float(strip.width_uv(at[:1], at[:1], 1.0, 0.0)[0])
        facing = float(min(left[0], right[1]) + min(right[0], left[1]))
        return {"local_mm": local, "local_half_mm": local / 2, "swept_left_mm": float(left[0]),
                "swept_right_mm": float(right[0]), "facing_mm": facing, "local_to_facing": local / facing}

    @cached_property
    def turns(self) -> list[dict[str, Any]]:
        """The CSFC on Example 1's iso-parametric 60 x 60 grid without and with a turn cost
        (``kinematic_weight`` 0 and 1): its turns and length."""
        from csfc_core.drivers.pipeline import run_job

        job, registry = self._example1
        rows = []
        for weight in (0.0, 1.0):
            cell = job.with_overrides(registry, grid={"generator": "iso-parametric", "shape": [60, 60]},
                                      path={"strategy": "csfc", "kinematic_weight": weight})
            path = run_job(cell, registry, until="path", plots=False).report["path"]
            rows.append({"kinematic_weight": weight, "turns": path["turns"], "length_mm": path["cc_path_length_mm"]})
        return rows

    def __getitem__(self, name: str) -> Any:
        if name not in SOURCES:
            raise KeyError(f"no figure source {name!r} (sources: {', '.join(SOURCES)})")
        return getattr(self, name)

    def __contains__(self, name: object) -> bool:
        return name in SOURCES

    def __iter__(self):
        return iter(SOURCES)

    def __len__(self) -> int:
        return len(SOURCES)


def machine_text(on: Mapping[str, Any]) -> str:
    """Where and when times were measured, e.g. ``AMD EPYC, 2 cores, 2026-12-17``."""
    return f"{on['processor']}, {on['cores']} cores, {on['date']}"


def render_pages(docs: Path, sources: Mapping[str, Any] | None = None) -> list[Path]:
    """Rewrite the marked figures of every page; return the pages that changed."""
    sources = Sources(docs) if sources is None else sources
    changed = []
    for page in pages(docs):
        text = page.read_text(encoding="utf-8")
        new = render_text(text, sources)
        if new != text:
            page.write_text(new, encoding="utf-8")
            changed.append(page)
    return changed
