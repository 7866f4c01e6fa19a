"""A plugin that registers a surface named like the built-in one."""

from csfc_core import hookimpl
from csfc_core.contracts.interfaces import SurfaceLoader


class ClashingSurface(SurfaceLoader):
    name = "expression"
    description = "Same name as the built-in expression surface."

    def load(self, options, context):  # pragma: no cover
        raise NotImplementedError


@hookimpl
def csfc_register_surfaces(registry):
    registry.add(ClashingSurface)
