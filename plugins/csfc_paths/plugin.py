"""Registers csfc's built-in path strategies."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_paths(registry):
    """zigzag, spiral, hilbert, adaptive-sfc, csfc and iso-scallop."""
    from .adaptive_sfc import AdaptiveSfcStrategy
    from .csfc import CsfcStrategy
    from .hilbert import HilbertStrategy
    from .iso_scallop import IsoScallopStrategy
    from .spiral import SpiralStrategy
    from .zigzag import ZigzagStrategy

    for strategy in (CsfcStrategy, AdaptiveSfcStrategy, ZigzagStrategy, SpiralStrategy, HilbertStrategy, IsoScallopStrategy):
        registry.add(strategy)
