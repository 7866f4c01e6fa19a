"""Registers csfc's built-in paths plugins."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_paths(registry):
    """Nothing registered yet: the paths plugins are being built."""
