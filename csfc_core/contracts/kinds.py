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
    OrientationPolicy,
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
    #: Heading of the kind in the docs.
    title: str
    #: Where a user selects one, as the docs say it.
    selected_by: str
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
        PluginKind("surface", SurfaceLoader, "csfc_register_surfaces", "Surfaces", "`[surface] kind`"),
        PluginKind("cutter", CutterModel, "csfc_register_cutters", "Cutters", "`[cutter] kind`"),
        PluginKind("grid", GridGenerator, "csfc_register_grids", "Grid generators", "`[grid] generator`"),
        PluginKind("path", PathStrategy, "csfc_register_paths", "Path strategies", "`[path] strategy`"),
        PluginKind(
            "orientation", OrientationPolicy, "csfc_register_orientations", "Orientation policies",
            "`[orientation] policy`",
        ),
        PluginKind("machine", MachineModel, "csfc_register_machines", "Machines", "`[machine] model`"),
        PluginKind("post", Postprocessor, "csfc_register_posts", "Postprocessors", "`[post] formats`"),
        PluginKind("verifier", Verifier, "csfc_register_verifiers", "Verifiers", "`[verify] verifier`"),
        PluginKind(
            "example", ExampleJob, "csfc_register_examples", "Example jobs",
            "`csfc example NAME`, `csfc run NAME`", instances=True,
        ),
    )
}
