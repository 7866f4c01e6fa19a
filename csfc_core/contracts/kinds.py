"""The plugin kinds: one table of what each kind registers, its base class and its hook.

The order is the order of ``csfc plugins``. :mod:`csfc_core.contracts.hookspecs`
declares one hook per row; a test checks that the two agree.

Examples
--------
>>> KINDS["path"].hook
'csfc_register_paths'
>>> KINDS["path"].base.__name__
'PathStrategy'
"""

from __future__ import annotations

from dataclasses import dataclass

from csfc_core.contracts.interfaces import (
    CutterModel,
    ExampleJob,
    GridGenerator,
    MachineModel,
    PathStrategy,
    Postprocessor,
    SurfaceLoader,
    Verifier,
)


@dataclass(frozen=True)
class PluginKind:
    """One kind of plugin."""

    name: str
    #: Registered objects are subclasses of this (or, for ``instances``, instances of it).
    base: type
    #: The hook (in :mod:`csfc_core.contracts.hookspecs`) that registers them.
    hook: str
    #: True when the hook registers instances rather than classes (example jobs).
    instances: bool = False

    def accepts(self, target: object) -> bool:
        """Whether ``target`` may be registered as this kind."""
        if self.instances:
            return isinstance(target, self.base)
        return isinstance(target, type) and issubclass(target, self.base)


KINDS: dict[str, PluginKind] = {
    kind.name: kind
    for kind in (
        PluginKind("surface", SurfaceLoader, "csfc_register_surfaces"),
        PluginKind("cutter", CutterModel, "csfc_register_cutters"),
        PluginKind("grid", GridGenerator, "csfc_register_grids"),
        PluginKind("path", PathStrategy, "csfc_register_paths"),
        PluginKind("machine", MachineModel, "csfc_register_machines"),
        PluginKind("post", Postprocessor, "csfc_register_posts"),
        PluginKind("verifier", Verifier, "csfc_register_verifiers"),
        PluginKind("example", ExampleJob, "csfc_register_examples", instances=True),
    )
}
