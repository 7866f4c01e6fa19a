"""The plugin registry: pluggy over the ``csfc.plugins`` entry-point group.

There is no special case for csfc's own plugins: they are entry points of the
``csfc`` distribution, loaded and checked exactly like a third party's.

The registry is strict about what a plugin declares: a function whose name
starts with ``csfc_`` and that is marked as a hook implementation (or is named
like a registration hook, ``csfc_register_*``) must be one of the hooks of
:mod:`csfc_core.contracts.hookspecs`; a misspelt one is a
:class:`~csfc_core.contracts.errors.PluginError` naming the plugin and the hook,
never silently ignored. A plugin that fails to import is skipped with a
warning, so that one broken package does not break csfc.

``CSFC_LOAD_PLUGINS`` limits which distributions load, as datasette's
``DATASETTE_LOAD_PLUGINS`` does: a comma-separated list of distribution names
(``CSFC_LOAD_PLUGINS=csfc-demo-plugin``); an empty value loads no third-party
plugin. csfc's own plugins always load: they are its built-in features.
"""

from __future__ import annotations

import difflib
import importlib.metadata as metadata
import os
import warnings
from typing import Any, Iterable

import pluggy

from csfc_core.contracts import hookspecs
from csfc_core.contracts.errors import NotAvailableError, PluginConflictError, PluginError
from csfc_core.contracts.kind_registry import KindRegistry, Registration
from csfc_core.contracts.kinds import KINDS

ENTRY_POINT_GROUP = "csfc.plugins"
#: The distribution whose entry points are csfc's built-in plugins.
BUILTIN_DISTRIBUTION = "csfc"
#: Environment variable: comma-separated distributions whose plugins load (besides csfc's own).
LOAD_PLUGINS_VARIABLE = "CSFC_LOAD_PLUGINS"
#: Prefix of every csfc hook; functions of a plugin module named so must be hooks.
HOOK_PREFIX = "csfc_"


class PluginLoadWarning(UserWarning):
    """A plugin module could not be imported or registered; it was skipped."""


class _StrictManager(pluggy.PluginManager):
    """A plugin manager that also takes unmarked ``csfc_register_*`` functions as hook
    implementations (as pytest does with its prefix), so that a misspelt name is caught
    by :meth:`check_pending` whether it carries ``@hookimpl`` or not."""

    def parse_hookimpl_opts(self, plugin: Any, name: str):
        opts = super().parse_hookimpl_opts(plugin, name)
        if opts is None and name.startswith(HOOK_PREFIX + "register") and callable(getattr(plugin, name, None)):
            opts = {}
        return opts


def _allowed_distributions() -> set[str] | None:
    """The distributions ``CSFC_LOAD_PLUGINS`` allows, or None when it is not set."""
    value = os.environ.get(LOAD_PLUGINS_VARIABLE)
    if value is None:
        return None
    return {name.strip().lower() for name in value.split(",") if name.strip()} | {BUILTIN_DISTRIBUTION}


def _check_hooks(manager: pluggy.PluginManager) -> None:
    """Every hook implementation must match a hookspec: name the plugin and the hook if not."""
    try:
        manager.check_pending()
    except pluggy.PluginValidationError as exc:
        plugin_name = manager.get_name(exc.plugin) or getattr(exc.plugin, "__name__", repr(exc.plugin))
        unknown = [
            name for name in dir(manager.hook) if not name.startswith("_")
            and getattr(manager.hook, name).spec is None and getattr(manager.hook, name).get_hookimpls()
        ]
        hooks = ", ".join(unknown) or "?"
        known = [kind.hook for kind in KINDS.values()]
        hint = difflib.get_close_matches(unknown[0], known, n=1) if unknown else []
        suggestion = f" (did you mean {hint[0]}?)" if hint else ""
        raise PluginError(
            f"plugin {plugin_name} implements unknown hook {hooks}{suggestion}; csfc's hooks are: {', '.join(known)}"
        ) from None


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
        manager = _StrictManager(hookspecs.PROJECT)
        manager.add_hookspecs(hookspecs)
        registry = cls()
        sources: dict[str, str] = {}
        allowed = _allowed_distributions()
        for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: (e.value, e.name)):
            package = ep.dist.name if ep.dist is not None else ep.value
            if allowed is not None and package.lower() not in allowed:
                continue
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
        _check_hooks(manager)
        for kind, spec in KINDS.items():
            caller = getattr(manager.hook, spec.hook)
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
