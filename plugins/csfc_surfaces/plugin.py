"""Registers csfc's built-in surface loaders."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_surfaces(registry):
    from .expression import ExpressionSurfaceLoader

    registry.add(ExpressionSurfaceLoader)
