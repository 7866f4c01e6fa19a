"""csfc: five-axis finishing tool paths on scallop-adapted curvilinear grids.

The core defines the data model and the plugin interfaces (``contracts``), the
stage logic every plugin combination shares (``stages``), output files
(``output``) and the pipeline, compare, sweep and command line (``drivers``);
every concrete surface, cutter, grid generator, path strategy, orientation
policy, machine, postprocessor and verifier is a plugin registered through the
``csfc.plugins`` entry points.
"""

from importlib.metadata import PackageNotFoundError, version

from csfc_core.contracts.hookspecs import hookimpl

try:
    __version__ = version("csfc")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = ["hookimpl", "__version__"]
