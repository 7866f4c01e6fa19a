"""Run the code blocks of the documentation as tests (sybil).

Every Markdown page under ``docs/`` except the generated references is a test
module; its blocks run in order, in a fresh temporary folder per page:

* ```` ```python ```` blocks run in one namespace per page (``>>>`` blocks are
  doctests); their ``assert`` lines are the checks.
* ```` ```console ```` blocks are shell sessions: each ``$ command`` runs in
  bash (``set -o pipefail``) and must exit with 0, with 2 when the
  expected output starts with ``error:``, or with 3 when it shows the line
  ``error: out of tolerance: ...`` of a failed verdict. Lines after a command are its
  expected output (stdout and stderr together), compared like a doctest with
  ``...`` as a wildcard and whitespace normalised; no lines: not compared.
* A fenced block with a ``title="path"`` (```` ```toml title="job.toml" ````)
  is a file: it is written to that path. When the path starts with the name
  of an example package in ``docs/examples/``, the block must equal that
  package's file, so the tutorial and the installed package cannot differ.
* ``<!-- skip: next -->`` skips the next block (shown, not run: installs and
  long runs).

``pip install PATH`` in a console block runs as ``python -m pip install
--no-deps -q PATH`` with this interpreter (the package needs csfc, which is
already installed); what a page installs is uninstalled when the page ends.
"""

from __future__ import annotations

import doctest
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

from sybil import Example, Sybil
from sybil.parsers.markdown import PythonCodeBlockParser, SkipParser
from sybil.parsers.markdown.lexers import RawFencedCodeBlockLexer

DOCS = Path(__file__).parent
EXAMPLES = DOCS / "examples"
#: Generated reference pages: they hold no runnable code.
GENERATED = ["job-file.md", "hooks.md", "cli.md", "plugin-reference.md", "api/*.md"]
#: Time limit of one console command (s); the tutorials are small jobs.
COMMAND_TIMEOUT = 300

collect_ignore = ["examples"]  # example plugin packages: installed and exercised by the tutorials


# ------------------------------------------------------------------ files
FILE_INFO = re.compile(r'(?P<language>[\w+-]+)\s+title="(?P<path>[^"]+)"[^\n]*$\n', re.MULTILINE)


def _check_example_file(path: str, text: str) -> None:
    package = path.split("/", 1)[0]
    if not (EXAMPLES / package).is_dir():
        return
    shipped = EXAMPLES / path
    assert shipped.is_file(), f"the tutorial shows {path}, which docs/examples/{package} lacks"
    assert shipped.read_text(encoding="utf-8") == text, f"the tutorial's {path} differs from docs/examples/{path}"


def parse_files(document):
    for region in RawFencedCodeBlockLexer(FILE_INFO)(document):
        path = region.lexemes["path"]
        region.parsed = (path, str(region.lexemes["source"]))
        region.evaluator = evaluate_file
        yield region


def evaluate_file(example: Example) -> None:
    path, text = example.parsed
    assert not Path(path).is_absolute() and ".." not in Path(path).parts, f"file block path {path!r} must be relative"
    _check_example_file(path, text)
    target = Path(example.namespace["workdir"]) / path
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")


# ---------------------------------------------------------------- console
CONSOLE_INFO = re.compile(r"(?P<language>console)$\n", re.MULTILINE)


def split_session(text: str) -> list[tuple[str, str]]:
    """``[(command, expected output), ...]`` of a console block (``\\`` continues a command)."""
    steps: list[tuple[str, list[str]]] = []
    continuing = False
    for line in text.splitlines():
        if continuing:
            steps[-1] = (steps[-1][0] + "\n" + line, steps[-1][1])
        elif line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps:
            steps[-1][1].append(line)
        elif line.strip():
            raise ValueError(f"console block must start with '$ ', got {line!r}")
        continuing = bool(steps) and line.endswith("\\") and not steps[-1][1]
    return [(cmd, "\n".join(out).strip("\n")) for cmd, out in steps]


def parse_console(document):
    for region in RawFencedCodeBlockLexer(CONSOLE_INFO)(document):
        region.parsed = split_session(str(region.lexemes["source"]))
        region.evaluator = evaluate_console
        yield region


PIP_INSTALL = re.compile(r"^pip install (?P<args>.+)$")


def _pip(command: str, namespace: dict) -> str:
    """``pip install X`` with this interpreter; remember the distribution to uninstall it."""
    match = PIP_INSTALL.match(command.strip())
    if not match:
        return command
    args = shlex.split(match.group("args"))
    for arg in args:
        project = Path(namespace["workdir"]) / arg / "pyproject.toml"
        if project.is_file():
            name = tomllib.loads(project.read_text(encoding="utf-8"))["project"]["name"]
            namespace["installed"].append(name)
    return shlex.join([sys.executable, "-m", "pip", "install", "--no-deps", "-q", *args])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.update(COLUMNS="120", NO_COLOR="1", TERM="dumb", PYTHONDONTWRITEBYTECODE="1")
    env.pop("PYTHONPATH", None)  # the page sees what is installed, as a user would
    return env


CHECKER = doctest.OutputChecker()
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def evaluate_console(example: Example) -> str | None:
    namespace = example.namespace
    for command, expected in example.parsed:
        script = _pip(command, namespace)
        proc = subprocess.run(
            ["bash", "-c", "set -o pipefail\n" + script],
            cwd=namespace["workdir"],
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=COMMAND_TIMEOUT,
        )
        want_code = 2 if expected.startswith("error:") else 3 if "error: out of tolerance:" in expected else 0
        if proc.returncode != want_code:
            return f"$ {command}\nexit code {proc.returncode} (expected {want_code}); output:\n{proc.stdout[-4000:]}"
        if expected and not CHECKER.check_output(expected + "\n", proc.stdout, FLAGS):
            return f"$ {command}\nexpected:\n{expected}\ngot:\n{proc.stdout[-4000:]}"
    return None


# ---------------------------------------------------------- page lifetime
def setup(namespace: dict) -> None:
    namespace["workdir"] = tempfile.mkdtemp(prefix="csfc-docs-")
    namespace["installed"] = []
    namespace["_cwd"], namespace["_path"] = os.getcwd(), os.environ.get("PATH", "")
    os.chdir(namespace["workdir"])  # python blocks see the files the page wrote
    os.environ["PATH"] = _env()["PATH"]  # and run `csfc` as in an activated environment


def teardown(namespace: dict) -> None:
    os.chdir(namespace["_cwd"])
    os.environ["PATH"] = namespace["_path"]
    for name in namespace["installed"]:
        subprocess.run([sys.executable, "-m", "pip", "uninstall", "-y", "-q", name], check=False, capture_output=True)
    shutil.rmtree(namespace["workdir"], ignore_errors=True)


pytest_collect_file = Sybil(
    parsers=[PythonCodeBlockParser(doctest_optionflags=FLAGS), SkipParser(), parse_files, parse_console],
    patterns=["*.md"],
    excludes=GENERATED,
    setup=setup,
    teardown=teardown,
).pytest()
