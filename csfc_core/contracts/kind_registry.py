"""What a registration hook is handed: a typed registry for one plugin kind.

Examples
--------
>>> from csfc_core.contracts.interfaces import ExampleJob
>>> r = KindRegistry("example", package="demo")
>>> r.add(ExampleJob("tiny", "A tiny job.", "[surface]\\n"))
>>> [e.name for e in r.registrations]
['tiny']
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from csfc_core.contracts.errors import NotAvailableError
from csfc_core.contracts.kinds import KINDS


@dataclass
class Registration:
    """One registered object: what ``csfc plugins`` lists about it."""

    kind: str
    name: str
    description: str
    module: str
    package: str
    _target: Any = field(repr=False, default=None)
    _lazy: str | None = field(repr=False, default=None)

    def load(self) -> Any:
        """The registered class or object (importing a lazy reference now)."""
        if self._target is None and self._lazy is not None:
            module_name, _, attr = self._lazy.partition(":")
            try:
                module = importlib.import_module(module_name)
                self._target = getattr(module, attr)
            except ImportError as exc:
                raise NotAvailableError(
                    f"{self.kind} plugin {self.name!r} from {self.package} cannot be loaded: {exc}"
                ) from exc
            _check_type(self.kind, self._target, self.package)
        return self._target

    def as_json(self) -> dict[str, str]:
        return {"name": self.name, "description": self.description, "module": self.module}


def _check_type(kind: str, target: Any, package: str) -> None:
    if not KINDS[kind].accepts(target):
        raise TypeError(f"{package}: {target!r} registered as a {kind} plugin is not a {KINDS[kind].base.__name__}")


class KindRegistry:
    """The typed registry a hook receives: add plugins of one kind."""

    def __init__(self, kind: str, package: str, module: str = ""):
        if kind not in KINDS:
            raise ValueError(f"unknown plugin kind {kind!r}")
        self.kind = kind
        self.package = package
        self.module = module  # the registering plugin module, reported for instances
        self.registrations: list[Registration] = []

    def add(self, plugin: Any) -> None:
        """Register a plugin class (or, for examples, an ExampleJob)."""
        _check_type(self.kind, plugin, self.package)
        module = plugin.__module__ if isinstance(plugin, type) else self.module or type(plugin).__module__
        self.registrations.append(
            Registration(self.kind, plugin.name, plugin.description, module, self.package, _target=plugin)
        )

    def add_lazy(self, name: str, description: str, reference: str) -> None:
        """Register ``"module:attribute"`` without importing it until it is used."""
        module, sep, attr = reference.partition(":")
        if not sep or not module or not attr:
            raise ValueError(f"lazy reference must be 'module:attribute', got {reference!r}")
        self.registrations.append(Registration(self.kind, name, description, module, self.package, _lazy=reference))
