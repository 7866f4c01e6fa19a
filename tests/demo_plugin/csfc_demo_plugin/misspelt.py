"""A plugin whose hook name is misspelt (csfc_register_path for csfc_register_paths)."""

from csfc_core import hookimpl

from .plugin import DemoStrategy


@hookimpl
def csfc_register_path(registry):  # noqa: D103 - the misspelling is the point
    registry.add(DemoStrategy)
