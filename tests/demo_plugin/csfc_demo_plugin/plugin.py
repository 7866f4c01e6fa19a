"""Registers one path strategy and one example, as a third party would."""

from csfc_core import hookimpl
from csfc_core.contracts.interfaces import ExampleJob, PathStrategy
from csfc_core.contracts.schema import NUMBER, Option, Schema


class DemoStrategy(PathStrategy):
    name = "demo-order"
    description = "Visits grid nodes in storage order (registry test plugin)."
    options = Schema([Option("speed", NUMBER, "Unused demo option.", 1.0, gt=0)])

    def plan(self, request):  # pragma: no cover - never run by the tests
        raise NotImplementedError


@hookimpl
def csfc_register_paths(registry):
    registry.add(DemoStrategy)


@hookimpl
def csfc_register_examples(registry):
    registry.add(ExampleJob("demo-job", "A demo example from a third party.", "[surface]\nkind = 'expression'\n"))
