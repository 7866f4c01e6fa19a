"""Registers csfc's built-in verifiers."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_verifiers(registry):
    from .verifier import NBufferVerifier

    registry.add(NBufferVerifier)
