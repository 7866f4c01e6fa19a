"""Registers csfc's built-in grid generators."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_grids(registry):
    """The iso-parametric, adaptive Winslow and scallop-adapted harmonic grids."""
    from .harmonic import HarmonicGrid
    from .iso import IsoParametricGrid
    from .winslow import WinslowGrid

    for cls in (IsoParametricGrid, WinslowGrid, HarmonicGrid):
        registry.add(cls)
