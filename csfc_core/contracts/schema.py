"""Typed option schemas for job-file sections and plugin options.

One small mechanism validates every table of a job file: the core sections and
the options each plugin declares. Because the schema is data, the job-file
reference in the docs is generated from it and cannot drift from the code.

Examples
--------
>>> s = Schema([Option("radius", NUMBER, "Cutter radius.", unit="mm", gt=0)])
>>> s.validate({"radius": 3}, source="job.toml", section="cutter")
{'radius': 3.0}
>>> s.validate({"radius": -3}, source="job.toml", section="cutter")
Traceback (most recent call last):
...
csfc_core.contracts.errors.InputError: job.toml: cutter.radius: must be > 0, got -3
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from csfc_core.contracts.errors import InputError

REQUIRED: Any = object()
"""Marker default: the option must be given."""


class ValueType:
    """A converter from TOML values to Python values with a readable name."""

    name = "value"

    def convert(self, value: Any) -> Any:  # pragma: no cover - interface
        raise NotImplementedError

    def __repr__(self) -> str:
        return self.name


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Number(ValueType):
    name = "number"

    def convert(self, value):
        if not _is_number(value):
            raise ValueError(f"must be a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"must be finite, got {value}")
        return value


class _Integer(ValueType):
    name = "integer"

    def convert(self, value):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"must be an integer, got {_describe(value)}")
        return int(value)


class _String(ValueType):
    name = "string"

    def convert(self, value):
        if not isinstance(value, str):
            raise ValueError(f"must be a string, got {_describe(value)}")
        return value


class _Boolean(ValueType):
    name = "boolean"

    def convert(self, value):
        if not isinstance(value, bool):
            raise ValueError(f"must be true or false, got {_describe(value)}")
        return value


class _Table(ValueType):
    name = "table"

    def convert(self, value):
        if not isinstance(value, dict):
            raise ValueError(f"must be a table, got {_describe(value)}")
        return value


@dataclass(frozen=True)
class ListOf(ValueType):
    """A list whose items all have type ``item``; ``length`` fixes its size."""

    item: ValueType
    length: int | None = None
    min_length: int = 0

    @property
    def name(self) -> str:  # type: ignore[override]
        size = f"{self.length} " if self.length is not None else ""
        item = self.item.name
        plural = "lists" + item[4:] if item.startswith("list ") else item + "s"
        return f"list of {size}{plural}"

    def convert(self, value):
        if not isinstance(value, list):
            raise ValueError(f"must be a {self.name}, got {_describe(value)}")
        if self.length is not None and len(value) != self.length:
            raise ValueError(f"must have {self.length} items, got {len(value)}")
        if len(value) < self.min_length:
            raise ValueError(f"must have at least {self.min_length} items, got {len(value)}")
        out = []
        for i, item in enumerate(value):
            try:
                out.append(self.item.convert(item))
            except ValueError as exc:
                raise ValueError(f"item {i}: {exc}") from None
        return out


class _FilePath(ValueType):
    """A file name; relative names are resolved against the job file's folder."""

    name = "path"

    def convert(self, value):
        if not isinstance(value, str) or not value:
            raise ValueError(f"must be a file name, got {_describe(value)}")
        return value


NUMBER = _Number()
INTEGER = _Integer()
STRING = _String()
BOOLEAN = _Boolean()
TABLE = _Table()
PATH = _FilePath()
POINT2 = ListOf(NUMBER, length=2)
LOOP = ListOf(POINT2, min_length=3)
LOOPS = ListOf(LOOP)


@dataclass(frozen=True)
class Option:
    """One key of a section: its type, documentation, default, unit and bounds.

    Parameters
    ----------
    name : str
        The key as written in the job file.
    type : ValueType
        How to convert and type-check the value.
    doc : str
        One or two sentences for the reference documentation.
    default : Any
        Used when the key is absent; :data:`REQUIRED` makes the key mandatory
        and ``None`` means "not set" (the consumer decides).
    unit : str
        Unit at the interface (``"mm"``, ``"deg"``, ``"mm/min"``...), or empty.
    gt, ge, lt, le : float, optional
        Bounds for numbers (and for every item of a list of numbers).
    choices : sequence of str, optional
        Allowed values of a string.
    """

    name: str
    type: ValueType
    doc: str
    default: Any = None
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: Sequence[str] | None = None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def convert(self, value: Any) -> Any:
        value = self.type.convert(value)
        for number in _numbers_in(value):
            self._check_bounds(number)
        if self.choices is not None and value not in self.choices:
            allowed = ", ".join(repr(c) for c in self.choices)
            hint = _did_you_mean(value, self.choices)
            raise ValueError(f"must be one of {allowed}, got {value!r}{hint}")
        return value

    def _check_bounds(self, x: float) -> None:
        def fmt(v: float) -> str:
            return f"{v:g}"

        if self.gt is not None and not x > self.gt:
            raise ValueError(f"must be > {fmt(self.gt)}, got {fmt(x)}")
        if self.ge is not None and not x >= self.ge:
            raise ValueError(f"must be >= {fmt(self.ge)}, got {fmt(x)}")
        if self.lt is not None and not x < self.lt:
            raise ValueError(f"must be < {fmt(self.lt)}, got {fmt(x)}")
        if self.le is not None and not x <= self.le:
            raise ValueError(f"must be <= {fmt(self.le)}, got {fmt(x)}")


def _numbers_in(value: Any) -> Iterable[float]:
    if _is_number(value):
        yield value
    elif isinstance(value, list):
        for item in value:
            yield from _numbers_in(item)


def _did_you_mean(word: Any, candidates: Iterable[str]) -> str:
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


@dataclass(frozen=True)
class Schema:
    """An ordered set of options, validated together.

    ``check`` runs after the per-key validation with the converted table and may
    raise :class:`InputError` (field relative to the section) for rules that
    involve several keys.
    """

    options: Sequence[Option] = ()
    check: Callable[[dict[str, Any]], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        names = [o.name for o in self.options]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate option names in schema: {names}")

    def names(self) -> list[str]:
        return [o.name for o in self.options]

    def defaults(self) -> dict[str, Any]:
        """The default of every option that has one (the one place defaults are written)."""
        return {o.name: o.default for o in self.options if not o.required}

    def __add__(self, other: "Schema") -> "Schema":
        checks = [c for c in (self.check, other.check) if c is not None]

        def both(table: dict[str, Any]) -> None:
            for c in checks:
                c(table)

        return Schema([*self.options, *other.options], check=both if checks else None)

    def validate(
        self,
        table: Mapping[str, Any],
        *,
        source: str | None,
        section: str,
        base_dir: Path | None = None,
    ) -> dict[str, Any]:
        """Convert ``table``; unknown keys, missing keys and bad values raise.

        Relative :data:`PATH` values are resolved against ``base_dir``.
        """
        known = {o.name: o for o in self.options}

        def where(key: str) -> str:
            return f"{section}.{key}" if section else key

        for key in table:
            if key not in known:
                hint = _did_you_mean(key, known)
                raise InputError(f"unknown key{hint}", source=source, field=where(key))
        out: dict[str, Any] = {}
        for option in self.options:
            if option.name not in table:
                if option.required:
                    raise InputError("is required", source=source, field=where(option.name))
                out[option.name] = option.default
                continue
            try:
                value = option.convert(table[option.name])
            except ValueError as exc:
                raise InputError(str(exc), source=source, field=where(option.name)) from None
            if option.type is PATH and base_dir is not None:
                value = str((base_dir / value).resolve()) if not Path(value).is_absolute() else value
            out[option.name] = value
        if self.check is not None:
            try:
                self.check(out)
            except InputError as exc:
                raise InputError(
                    exc.reason,
                    source=source,
                    field=where(exc.field) if exc.field else section or None,
                ) from None
        return out
