"""The plugin registry: pluggy over the ``csfc.plugins`` entry-point group.

There is no special case for csfc's own plugins: they are entry points of the
``csfc`` distribution, loaded and checked exactly like a third party's.
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable

import pluggy

from csfc_core.contracts import hookspecs
from csfc_core.contracts.errors import NotAvailableError, PluginConflictError
from csfc_core.contracts.interfaces import KINDS

ENTRY_POINT_GROUP = "csfc.plugins"


class PluginLoadWarning(UserWarning):
    """A plugin module could not be imported or registered; it was skipped."""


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
    base = KINDS[kind]
    ok = isinstance(target, base) if kind == "example" else isinstance(target, type) and issubclass(target, base)
    if not ok:
        raise TypeError(f"{package}: {target!r} registered as a {kind} plugin is not a {base.__name__}")


class KindRegistry:
    """The typed registry a hook receives: add plugins of one kind.

    Examples
    --------
    >>> from csfc_core.contracts.interfaces import ExampleJob
    >>> r = KindRegistry("example", package="demo")
    >>> r.add(ExampleJob("tiny", "A tiny job.", "[surface]\\n"))
    >>> [e.name for e in r.registrations]
    ['tiny']
    """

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


class Registry:
    """All registered plugins, by kind and name."""

    def __init__(self) -> None:
        self._by_kind: dict[str, dict[str, Registration]] = {kind: {} for kind in KINDS}
        self.skipped: list[str] = []

    # -- building ------------------------------------------------------
    @classmethod
    def from_entry_points(cls, extra: Iterable[tuple[str, Any, str]] = ()) -> "Registry":
        """Load every ``csfc.plugins`` entry point (plus ``extra`` as
        ``(name, module_object, package)``, used by tests)."""
        manager = pluggy.PluginManager(hookspecs.PROJECT)
        manager.add_hookspecs(hookspecs)
        registry = cls()
        sources: dict[str, str] = {}
        for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: (e.value, e.name)):
            package = ep.dist.name if ep.dist is not None else ep.value
            try:
                module = ep.load()
                manager.register(module, name=f"{package}:{ep.name}")
            except Exception as exc:  # a broken third-party plugin must not break csfc
                registry._skip(f"{package}:{ep.name}", exc)
                continue
            sources[f"{package}:{ep.name}"] = package
        for name, module, package in extra:
            manager.register(module, name=f"{package}:{name}")
            sources[f"{package}:{name}"] = package
        for hook_name, kind in hookspecs.HOOK_KINDS.items():
            caller = getattr(manager.hook, hook_name)
            for impl in caller.get_hookimpls():
                package = sources[impl.plugin_name]
                kind_registry = KindRegistry(kind, package, getattr(impl.plugin, "__name__", ""))
                try:
                    impl.function(registry=kind_registry)
                except Exception as exc:
                    registry._skip(impl.plugin_name, exc)
                    continue
                for registration in kind_registry.registrations:
                    registry._add(registration)
        return registry

    def _skip(self, plugin: str, exc: BaseException) -> None:
        message = f"plugin {plugin} skipped: {type(exc).__name__}: {exc}"
        self.skipped.append(message)
        warnings.warn(message, PluginLoadWarning, stacklevel=3)

    def _add(self, registration: Registration) -> None:
        table = self._by_kind[registration.kind]
        other = table.get(registration.name)
        if other is not None:
            raise PluginConflictError(
                f"two {registration.kind} plugins are named {registration.name!r}: "
                f"one from {other.package} ({other.module}), one from {registration.package} ({registration.module})"
            )
        table[registration.name] = registration

    # -- queries -------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        return sorted(self._by_kind[kind])

    def registrations(self, kind: str) -> list[Registration]:
        return [self._by_kind[kind][n] for n in self.names(kind)]

    def get(self, kind: str, name: str) -> Registration:
        try:
            return self._by_kind[kind][name]
        except KeyError:
            available = ", ".join(self.names(kind)) or "none installed"
            raise NotAvailableError(f"no {kind} plugin named {name!r} (available: {available})") from None

    def load(self, kind: str, name: str) -> Any:
        """The class (or object) registered as ``kind``/``name``."""
        return self.get(kind, name).load()

    def as_json(self) -> dict[str, list[dict[str, str]]]:
        return {kind: [r.as_json() for r in self.registrations(kind)] for kind in KINDS}


_default: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry built from the installed entry points."""
    global _default
    if _default is None:
        _default = Registry.from_entry_points()
    return _default
