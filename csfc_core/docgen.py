"""Generate reference pages of the docs from the code itself.

``python -m csfc_core.docgen docs`` rewrites ``docs/job-file.md`` (from the
job schemas and the installed plugins' option schemas) and ``docs/hooks.md``
(from :mod:`csfc_core.hookspecs`). A test fails when a committed page differs
from what the code declares, so the reference cannot drift.
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

from . import hookspecs

from .job import CORE_SECTIONS
from .registry import Registry, default_registry
from .schema import REQUIRED, Option, Schema

HEADER = """\
# Job file reference

A job is a TOML file with the sections below. Relative file names resolve
against the job file's folder. Unknown sections and keys are errors (with a
did-you-mean hint); every error names the file, the field and the reason.
Units are millimetres and degrees.

This page is generated from the code (`python -m csfc_core.docgen`).
"""


def _default(option: Option) -> str:
    if option.default is REQUIRED:
        return "**required**"
    if option.default is None:
        return "—"
    if isinstance(option.default, bool):
        return "`true`" if option.default else "`false`"
    if isinstance(option.default, str):
        return f'`"{option.default}"`'
    return f"`{option.default}`"


def _bounds(option: Option) -> str:
    parts = []
    for attr, sym in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
        value = getattr(option, attr)
        if value is not None:
            parts.append(f"{sym} {value:g}")
    if option.choices:
        parts.append("one of " + ", ".join(f"`{c}`" for c in option.choices))
    return "; ".join(parts)


def schema_table(schema: Schema) -> str:
    rows = ["| key | type | default | unit | constraints | meaning |", "|---|---|---|---|---|---|"]
    for o in schema.options:
        doc = " ".join(o.doc.split()).replace("|", "\\|")
        rows.append(f"| `{o.name}` | {o.type.name} | {_default(o)} | {o.unit} | {_bounds(o)} | {doc} |")
    return "\n".join(rows)


def job_reference(registry: Registry) -> str:
    out = [HEADER]
    for section in CORE_SECTIONS.values():
        out.append(f"## `[{section.name}]`\n")
        out.append(section.doc + (" This section is required." if section.required else "") + "\n")
        out.append(schema_table(section.schema) + "\n")
        if section.plugin_kind:
            for reg in registry.registrations(section.plugin_kind):
                cls = reg.load()
                if not cls.options.options:
                    continue
                out.append(f"### `{section.plugin_key} = \"{reg.name}\"`\n")
                out.append(f"{reg.description} (from `{reg.module}`)\n")
                out.append(schema_table(cls.options) + "\n")
    return "\n".join(out)


def hook_reference() -> str:
    out = [
        "# Hook reference\n",
        "Every hook csfc calls, generated from `csfc_core/hookspecs.py`. Implement a hook with",
        "`@csfc_core.hookimpl` in the module your `csfc.plugins` entry point names.\n",
    ]
    for name, kind in hookspecs.HOOK_KINDS.items():
        func = getattr(hookspecs, name)
        out.append(f"## `{name}{inspect.signature(func)}`\n")
        out.append(f"Registers **{kind}** plugins.\n")
        out.append(inspect.cleandoc(func.__doc__ or "") + "\n")
    return "\n".join(out)


def pages(registry: Registry) -> dict[str, str]:
    """File name (inside docs/) -> generated text."""
    return {"job-file.md": job_reference(registry), "hooks.md": hook_reference()}


if __name__ == "__main__":  # pragma: no cover
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "docs")
    for name, text in pages(default_registry()).items():
        (folder / name).write_text(text)
        print(f"wrote {folder / name}")
