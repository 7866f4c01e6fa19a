"""Registers csfc's built-in machine models."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_machines(registry):
    """Nothing registered yet: the machine models are being built."""
