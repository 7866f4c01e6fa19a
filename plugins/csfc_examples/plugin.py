"""Registers csfc's built-in example jobs (the paper's examples)."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_examples(registry):
    from .catalogue import EXAMPLES

    for example in EXAMPLES:
        registry.add(example)
