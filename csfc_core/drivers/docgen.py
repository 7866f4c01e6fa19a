"""Generate the reference pages of the docs from the code itself.

``python -m csfc_core.drivers.docgen docs`` rewrites four pages of ``docs/``:

* ``job-file.md``: every job-file key, from :data:`csfc_core.contracts.job.CORE_SECTIONS`
  and the option schemas of csfc's built-in plugins;
* ``hooks.md``: every hook, from :mod:`csfc_core.contracts.hookspecs`;
* ``cli.md``: every command's help text, from the typer app of
  :mod:`csfc_core.drivers.cli` (rendered by click at a fixed width);
* ``plugin-reference.md``: every built-in plugin with its description,
  docstring and options.

Only plugins of the ``csfc`` distribution itself are documented, so a
third-party plugin installed in the same environment does not change the
pages. A test fails when a committed page differs from what the code
declares, so the reference cannot drift.

Examples
--------
>>> from csfc_core.contracts.schema import LOOPS
>>> type_name(LOOPS)
'list of lists of lists of 2 numbers'
>>> plain_rst("Builds a :class:`~csfc_core.contracts.geometry.Surface` from ``[surface]``.")
'Builds a `Surface` from `[surface]`.'
"""

from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path
from typing import Any

from csfc_core.contracts import hookspecs
from csfc_core.contracts.kinds import KINDS
from csfc_core.contracts.job import CORE_SECTIONS
from csfc_core.contracts.kind_registry import Registration
from csfc_core.contracts.registry import Registry, default_registry
from csfc_core.contracts.schema import REQUIRED, ListOf, Option, Schema, ValueType

#: The distribution whose plugins the reference documents.
BUILTIN_PACKAGE = "csfc"

#: Width the CLI help is rendered at (the terminal width does not matter).
HELP_WIDTH = 88

HEADER = """\
# Job file reference

A job is a TOML file with the sections below. Relative file names resolve
against the job file's folder. Unknown sections and keys are errors (with a
did-you-mean hint); every error names the file, the field and the reason.
Units are millimetres and degrees.

This page is generated from the code (`python -m csfc_core.drivers.docgen docs`).
"""


# ------------------------------------------------------------------ helpers
def type_name(value_type: ValueType) -> str:
    """Readable name of an option type, with nested lists spelled out."""
    if isinstance(value_type, ListOf):
        size = f"{value_type.length} " if value_type.length is not None else ""
        return f"list of {size}{_plural(type_name(value_type.item))}"
    return value_type.name


def _plural(name: str) -> str:
    if name.startswith("list of "):
        return "lists of " + name[len("list of ") :]
    return name + "s"


_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")


def plain_rst(text: str) -> str:
    """Docstring text with reST roles and double backquotes as Markdown code."""

    def role(match: re.Match[str]) -> str:
        target = match.group(1).strip()
        return f"`{target.rsplit('.', 1)[-1]}`" if "~" in match.group(0) else f"`{target}`"

    return _ROLE.sub(role, text).replace("``", "`")


def _one_line(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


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
    """A Markdown table of a schema's options: key, type, default, unit, constraints, meaning."""
    rows = ["| key | type | default | unit | constraints | meaning |", "|---|---|---|---|---|---|"]
    for o in schema.options:
        rows.append(
            f"| `{o.name}` | {type_name(o.type)} | {_default(o)} | {o.unit} | {_bounds(o)} | {_one_line(o.doc)} |"
        )
    return "\n".join(rows)


def builtin(registry: Registry, kind: str) -> list[Registration]:
    """csfc's own registrations of a kind, by name."""
    return [r for r in registry.registrations(kind) if r.package == BUILTIN_PACKAGE]


# ------------------------------------------------------------------ job file
def job_reference(registry: Registry) -> str:
    out = [HEADER]
    for section in CORE_SECTIONS.values():
        out.append(f"## `[{section.name}]`\n")
        out.append(section.doc + (" This section is required." if section.required else "") + "\n")
        out.append(schema_table(section.schema) + "\n")
        if section.plugin_kind:
            for reg in builtin(registry, section.plugin_kind):
                cls = reg.load()
                if not cls.options.options:
                    continue
                out.append(f"### `{section.plugin_key} = \"{reg.name}\"`\n")
                out.append(f"{reg.description} (from `{reg.module}`)\n")
                out.append(schema_table(cls.options) + "\n")
    return "\n".join(out)


# --------------------------------------------------------------------- hooks
def hook_reference() -> str:
    out = [
        "# Hook reference\n",
        "Every hook csfc calls, generated from `csfc_core/contracts/hookspecs.py`. Implement a hook with",
        "`@csfc_core.hookimpl` in the module your `csfc.plugins` entry point names; the",
        "[plugin guide](plugins.md) shows a whole package.\n",
    ]
    for kind, spec in KINDS.items():
        name = spec.hook
        func = getattr(hookspecs, name)
        signature = str(inspect.signature(func)).replace("'", "").replace('"', "")
        out.append(f"## `{name}{signature}`\n")
        out.append(f"Registers **{kind}** plugins (base class `{KINDS[kind].base.__name__}`).\n")
        out.append(plain_rst(inspect.cleandoc(func.__doc__ or "")) + "\n")
    return "\n".join(out)


# ----------------------------------------------------------------------- CLI
def cli_reference() -> str:
    """Every command's ``--help``, rendered by click exactly as the terminal shows it."""
    import typer.main

    from csfc_core.drivers.cli import app

    command = typer.main.get_command(app)
    # typer 0.29 vendors click (typer._click); older versions use click itself.
    click = sys.modules[type(command).__mro__[1].__module__]
    root = click.Context(command, info_name="csfc", terminal_width=HELP_WIDTH, max_content_width=HELP_WIDTH)
    out = [
        "# CLI reference\n",
        "Every command of `csfc` with its `--help` text, generated from the typer app in",
        "`csfc_core/drivers/cli.py`. Any command also takes `--debug` (a traceback instead of the",
        "one-line `error:` message). Exit codes: 0 success, 2 invalid input, 3 out of tolerance (every file "
        "written), 1 internal error (a bug: please report it).\n",
        "```text\n" + command.get_help(root).rstrip() + "\n```\n",
    ]
    for name in command.list_commands(root):
        sub = command.get_command(root, name)
        ctx = click.Context(sub, info_name=name, parent=root, terminal_width=HELP_WIDTH, max_content_width=HELP_WIDTH)
        out.append(f"## `csfc {name}`\n")
        out.append("```text\n" + sub.get_help(ctx).rstrip() + "\n```\n")
    return "\n".join(out)


# ------------------------------------------------------------------- plugins
def _docstring(target: Any) -> str:
    doc = inspect.getdoc(target) if isinstance(target, type) else None
    return plain_rst(doc) if doc else ""


def plugin_reference(registry: Registry) -> str:
    out = [
        "# Built-in plugins\n",
        "Every plugin that csfc itself registers, generated from the registry",
        "(`python -m csfc_core.drivers.docgen docs`). `csfc plugins` lists what is installed,",
        "third-party plugins included. The keys each plugin reads are also in the",
        "[job file reference](job-file.md).\n",
    ]
    for kind in KINDS:
        spec = KINDS[kind]
        out.append(f"## {spec.title}\n")
        out.append(f"Selected by {spec.selected_by}; base class `{spec.base.__name__}`.\n")
        for reg in builtin(registry, kind):
            target = reg.load()
            out.append(f"### `{reg.name}`\n")
            facts = [f"module `{reg.module}`"]
            extension = getattr(target, "extension", None)
            if isinstance(extension, str):
                facts.append(f"writes `*{extension}`")
            out.append(f"{reg.description} ({', '.join(facts)})\n")
            doc = _docstring(target)
            if doc and doc.strip().rstrip(".") != reg.description.strip().rstrip("."):
                out.append(doc + "\n")
            options = getattr(target, "options", None)
            if isinstance(options, Schema) and options.options:
                out.append(schema_table(options) + "\n")
    return "\n".join(out)


def pipeline_reference() -> str:
    """The stage table of :mod:`csfc_core.drivers.pipeline` as a page."""
    from csfc_core.drivers.pipeline import RUN_FILES, STAGES

    out = [
        "# The pipeline\n",
        "A run goes through these stages in this order, generated from the stage table",
        "`STAGES` in `csfc_core/drivers/pipeline.py`. `csfc run --until STAGE` stops after a stage",
        "(and so does the `until` key of a sweep file); `csfc grid` is `--until grid`. Where a plugin",
        "does a stage's work, the job-file key in the third column selects it and `csfc plugins`",
        f"lists the installed ones. Every run also writes {', '.join(f'`{name}`' for name in RUN_FILES)}.\n",
        "| # | stage | plugin kind (selected by) | what it does | report.json | files |",
        "|---|---|---|---|---|---|",
    ]
    for number, row in enumerate(STAGES, 1):
        kind = f"{row.kind} (`{row.selector}`)" if row.kind else f"- (`[{row.selector}]`)"
        report = ", ".join(f"`{key}`" for key in row.report) or "-"
        writes = ", ".join(f"`{name}`" for name in row.writes) or "-"
        note = " Skipped with `--no-verify` or `[verify] enabled = false`." if row.wanted is not None else ""
        out.append(f"| {number} | `{row.name}` | {kind} | {row.summary}{note} | {report} | {writes} |")
    return "\n".join(out) + "\n"


def pages(registry: Registry) -> dict[str, str]:
    """File name (inside docs/) -> generated text."""
    return {
        "pipeline.md": pipeline_reference(),
        "job-file.md": job_reference(registry),
        "hooks.md": hook_reference(),
        "cli.md": cli_reference(),
        "plugin-reference.md": plugin_reference(registry),
    }


def main(argv: list[str] | None = None) -> int:
    """Write the generated pages into the folder given (default ``docs``)."""
    args = sys.argv[1:] if argv is None else argv
    folder = Path(args[0] if args else "docs")
    for name, text in pages(default_registry()).items():
        (folder / name).write_text(text, encoding="utf-8")
        print(f"wrote {folder / name}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
