"""A plugin that forgot ``@hookimpl`` and misspelt the hook: still caught by its csfc_register prefix."""

from .plugin import DemoStrategy


def csfc_register_grid(registry):
    registry.add(DemoStrategy)
