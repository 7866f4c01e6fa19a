"""Registers csfc's built-in postprocessors."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_posts(registry):
    """Nothing registered yet: the postprocessors are being built."""
