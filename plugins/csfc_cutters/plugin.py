"""Registers csfc's built-in cutters plugins."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_cutters(registry):
    """Nothing registered yet: the cutters plugins are being built."""
