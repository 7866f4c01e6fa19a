"""Registers csfc's built-in surface loaders."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_surfaces(registry):
    from .bspline import BSplineSurfaceLoader
    from .composite import CompositeSurfaceLoader
    from .expression import ExpressionSurfaceLoader

    for loader in (ExpressionSurfaceLoader, BSplineSurfaceLoader, CompositeSurfaceLoader):
        registry.add(loader)
    # OpenCascade is an optional extra: registered lazily so that listing the
    # plugins never imports OCP (the module itself imports OCP only in load()).
    registry.add_lazy("step", "Face of a STEP file (B-spline via OpenCascade) with its trimming loops; "
                      "extra 'cad'", "csfc_surfaces.occ:StepSurfaceLoader")
    registry.add_lazy("iges", "Face of an IGES file (B-spline via OpenCascade) with its trimming loops; "
                      "extra 'cad'", "csfc_surfaces.occ:IgesSurfaceLoader")
