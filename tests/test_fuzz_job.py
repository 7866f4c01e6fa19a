"""Fuzzing the job schema: a job with mutated values or types never ends in an internal error.

Each example takes a small valid job, changes up to three of its values (to a
number of any sign and size, NaN, infinity, a string, a boolean, a list or a
table), drops a key or adds an unknown one, and runs it to the grid stage. The
run may succeed (exit 0) or refuse the input (exit 2, one ``error:`` line
naming the file); it must never be a bug (exit 1, "internal error").
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
import tomllib
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from _jobs import SMALL_JOB
from csfc_core.contracts.job import CORE_SECTIONS
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.cli import main

#: The sections the stages up to the grid read (the later ones have their own tests).
#: The base jobs: the small job with each of these cutters and grid generators.
CUTTERS = ["flat", "ball", "bull"]
GRIDS = ["iso-parametric", "harmonic", "winslow"]
SECTIONS = ("surface", "region", "cutter", "tolerance", "orientation", "grid", "path", "post", "output")


def _keys() -> list[tuple[str, str]]:
    """(section, key) pairs: the small job's, every core key of these sections, and the options of
    the plugins the small job selects (so a mutation reaches plugin code, not only the core schema)."""
    base = tomllib.loads(SMALL_JOB)
    keys = {(s, k) for s, table in base.items() for k in table}
    for s in SECTIONS:
        keys |= {(s, k) for k in CORE_SECTIONS[s].schema.names()}
    registry = default_registry()
    for s, names in (("surface", ["expression"]), ("cutter", CUTTERS), ("grid", GRIDS), ("path", ["zigzag"])):
        kind = CORE_SECTIONS[s].plugin_kind
        for name in names:
            keys |= {(s, k) for k in registry.load(kind, name).options.names()}
    return sorted(keys)


KEYS = _keys()

numbers = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-12, 1e300, -0.0, 0.5, 2, 400]),
)
texts = st.one_of(
    st.text(alphabet="uv0123456789.+-*/()e ", max_size=12),
    st.sampled_from(["", "flat", "ball", "harmonic", "zigzag", "u/0", "log(u-1)", "sqrt(-1)", "1e400", "nosuch"]),
)
scalars = st.one_of(numbers, texts, st.booleans())
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=4),
    st.lists(st.lists(numbers, min_size=2, max_size=2), max_size=5),
    st.dictionaries(st.sampled_from(["a", "radius", "kind"]), scalars, max_size=2),
)
mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(KEYS), values),
    # Near a valid value: scaled, sign-flipped or zeroed (reaches the stages, past the schema).
    st.tuples(st.just("scale"), st.sampled_from(KEYS), st.sampled_from([-1.0, 0.0, 1e-3, 0.3, 3.0, 30.0, 1e3])),
    st.tuples(st.just("drop"), st.sampled_from(KEYS), st.none()),
    st.tuples(st.just("add"), st.sampled_from(SECTIONS), st.sampled_from(["radiuss", "extra", "Kind"])),
)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"


def _toml(job: dict) -> str:
    lines = []
    for section, table in job.items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


def _mutated(cutter: str, grid: str, mutations) -> dict:
    job = tomllib.loads(SMALL_JOB)
    job["output"] = {"plots": False}
    job["cutter"] = {"kind": cutter, "radius": 3.0, **({"corner_radius": 1.0} if cutter == "bull" else {})}
    job["grid"]["generator"] = grid
    for op, where, value in mutations:
        if op == "add":
            job.setdefault(where, {})[value] = 1
            continue
        section, key = where
        if op == "drop":
            job.get(section, {}).pop(key, None)
        elif op == "scale":
            old = job.get(section, {}).get(key)
            if isinstance(old, (int, float)) and not isinstance(old, bool):
                job[section][key] = type(old)(old * value)
        else:
            job.setdefault(section, {})[key] = value
    # Kept out of reach: a valid job may be as large as the machine allows, and a fuzz run must stay quick.
    job["limits"] = {"max_nodes": 2000.0, "max_poses": 2e5, "max_memory_mb": 500.0}
    return job


@settings(max_examples=40, deadline=None)
@given(cutter=st.sampled_from(CUTTERS), grid=st.sampled_from(GRIDS), mutations=st.lists(mutation, min_size=1, max_size=3))
def test_a_mutated_job_is_run_or_refused_never_an_internal_error(cutter, grid, mutations):
    with tempfile.TemporaryDirectory() as tmp:
        _check(Path(tmp), _toml(_mutated(cutter, grid, mutations)))


def _check(tmp_path: Path, text: str) -> None:
    job = tmp_path / "fuzz.toml"
    job.write_text(text)
    out = tmp_path / "out"
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["run", str(job), "--out", str(out), "--until", "grid"])
    message = err.getvalue()
    assert "internal error" not in message, f"{message}\n--- job ---\n{text}"
    assert code in (0, 2, 3), f"exit {code}: {message}\n--- job ---\n{text}"
    if code == 2:
        lines = [line for line in message.splitlines() if line.startswith("error:")]
        assert len(lines) == 1 and lines[0].startswith(f"error: {job}"), f"{message}\n--- job ---\n{text}"
        assert not out.exists(), "a refused job wrote files"
