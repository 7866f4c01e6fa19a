"""Generate the job-file reference (docs/job-file.md) from the schemas in the code.

``python -m csfc_core.docgen > docs/job-file.md`` rewrites it; a test fails
when the committed page differs from what the code declares, so the reference
cannot drift.
"""

from __future__ import annotations

import sys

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


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(job_reference(default_registry()))
