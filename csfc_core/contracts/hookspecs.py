"""Every csfc hook, in one module (the pytest ``hookspec.py`` model).

A plugin is a module named by an entry point in the ``csfc.plugins`` group::

    [project.entry-points."csfc.plugins"]
    my_paths = "my_package.plugin"

and implements any of the hooks below with :data:`hookimpl`. Each hook is
handed a typed :class:`~csfc_core.contracts.kind_registry.KindRegistry` and adds objects to
it, either the class itself or a lazy ``"module:attribute"`` reference (so
``csfc plugins`` never imports heavy dependencies)::

    from csfc_core import hookimpl

    @hookimpl
    def csfc_register_paths(registry):
        registry.add(MyStrategy)                       # a PathStrategy subclass
        registry.add_lazy("heavy", "Needs Dask.", "my_package.heavy:Heavy")

The built-in plugins of csfc are registered exactly like this, from the
project's own ``pyproject.toml``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.kind_registry import KindRegistry

PROJECT = "csfc"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def csfc_register_surfaces(registry: "KindRegistry") -> None:
    """Register surface loaders (:class:`~csfc_core.contracts.interfaces.SurfaceLoader`).

    A surface loader turns the ``[surface]`` section of a job (selected by its
    ``kind`` key) into a :class:`~csfc_core.contracts.geometry.Surface`.
    """


@hookspec
def csfc_register_cutters(registry: "KindRegistry") -> None:
    """Register cutter models (:class:`~csfc_core.contracts.interfaces.CutterModel`).

    A cutter model (selected by ``[cutter] kind``) gives the machining-strip
    width, the gouge-free inclination and the CL point for its tool shape.
    """


@hookspec
def csfc_register_grids(registry: "KindRegistry") -> None:
    """Register grid generators (:class:`~csfc_core.contracts.interfaces.GridGenerator`).

    Selected by ``[grid] generator``; makes the curvilinear grid of CC points.
    """


@hookspec
def csfc_register_paths(registry: "KindRegistry") -> None:
    """Register path strategies (:class:`~csfc_core.contracts.interfaces.PathStrategy`).

    Selected by ``[path] strategy``; orders a grid's CC points into a tool path.
    """


@hookspec
def csfc_register_orientations(registry: "KindRegistry") -> None:
    """Register orientation policies (:class:`~csfc_core.contracts.interfaces.OrientationPolicy`).

    Selected by ``[orientation] policy``; turns the CC path into a CL path (tool
    tip and axis per point) between the path and the post, like a CAM dressup.
    """


@hookspec
def csfc_register_machines(registry: "KindRegistry") -> None:
    """Register machine models (:class:`~csfc_core.contracts.interfaces.MachineModel`).

    Selected by ``[machine] model``; provides inverse and forward kinematics.
    """


@hookspec
def csfc_register_posts(registry: "KindRegistry") -> None:
    """Register postprocessors (:class:`~csfc_core.contracts.interfaces.Postprocessor`).

    Selected by the names in ``[post] formats``; writes one program each.
    """


@hookspec
def csfc_register_verifiers(registry: "KindRegistry") -> None:
    """Register verifiers (:class:`~csfc_core.contracts.interfaces.Verifier`).

    Verifiers machine the CL path virtually and report scallops and gouges.
    """


@hookspec
def csfc_register_examples(registry: "KindRegistry") -> None:
    """Register example jobs (:class:`~csfc_core.contracts.interfaces.ExampleJob` instances).

    Listed by ``csfc example`` and used by ``csfc compare`` without a job.
    """
