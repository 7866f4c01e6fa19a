"""Lower bound on path length, integral of dA / w_max (docs/algorithms.md#lower-bound-on-path-length)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from csfc_core.stages.bound import lower_bound
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.flat import FlatCutter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _surfaces import Cylinder, Example1, Plane  # noqa: E402

FLAT = FlatCutter(Cutter("flat", 3.0))
H = 0.1


def circle(cx, cy, r, n=64):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], -1)


UNIT = ((0.0, 1.0), (0.0, 1.0))
L_SHAPE = [[0.05, 0.05], [0.95, 0.05], [0.95, 0.45], [0.5, 0.45], [0.43, 0.95], [0.05, 0.95]]
REGIONS = {
    "whole": Region.whole_domain(UNIT),
    "holes": Region([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], [circle(0.3, 0.3, 0.137), circle(0.71, 0.64, 0.2, 17)], domain=UNIT),
    "l-shape": Region(L_SHAPE, [circle(0.2, 0.7, 0.08, 9)], domain=UNIT),
}


@pytest.mark.parametrize("name", REGIONS)
def test_plane_with_constant_width_is_area_over_width(name):
    region = REGIONS[name]
    plane = Plane()
    strip = ScallopStrip(plane, FLAT, H, lead_deg=5.0)
    w = 2 * 3.0 * math.sqrt(1 - (1 - H / (3.0 * math.sin(math.radians(5.0)))) ** 2)
    result = lower_bound(strip, region, initial_cells=4)
    area = region.area * plane.area_element  # polygon area, exactly (clipping is exact)
    assert result["area_mm2"] == pytest.approx(area, rel=1e-12)
    assert result["lower_bound_mm"] == pytest.approx(area / w, rel=1e-9)
    assert result["converged"] and result["evaluations"] > 0


class AnalyticStrip:
    """A strip with a smooth, known w_max on the unit square (z = 0 plane, 10 mm a unit)."""

    class surface:
        domain = UNIT

        @staticmethod
        def derivatives(u, v, order=1):
            return Plane(10.0, 10.0, 0.0, 0.0).derivatives(u, v, order)

    @staticmethod
    def best_direction(u, v, samples=36):
        u, v = np.asarray(u, float), np.asarray(v, float)
        w = 2.0 + np.sin(3 * u) * np.cos(2 * v) + 0.8 * np.exp(-300 * ((u - 0.6) ** 2 + (v - 0.4) ** 2))
        return np.zeros(u.shape + (3,)), w


def reference(region, n=2000):
    """Dense midpoint sum with the region's indicator (slow, for comparison)."""
    x = (np.arange(n) + 0.5) / n
    U, V = np.meshgrid(x, x, indexing="ij")
    inside = region.contains(U, V)
    _, w = AnalyticStrip.best_direction(U, V)
    return float((100.0 / w)[inside].sum() / n / n)


@pytest.mark.parametrize("name", ["whole", "holes", "l-shape"])
def test_adaptive_quadrature_with_holes_matches_a_dense_reference(name):
    region = REGIONS[name]
    result = lower_bound(AnalyticStrip(), region, rel_tol=1e-5, initial_cells=2)
    assert result["lower_bound_mm"] == pytest.approx(reference(region), rel=1e-4)
    assert result["levels"] > 2
    coarse = lower_bound(AnalyticStrip(), region, rel_tol=0.005, initial_cells=2)
    assert coarse["lower_bound_mm"] == pytest.approx(result["lower_bound_mm"], rel=0.005)
    assert coarse["evaluations"] < result["evaluations"]


@pytest.fixture(scope="module")
def example1_bounds():
    surface = Example1()
    region = Region.whole_domain(surface.domain)
    out = {}
    for lead in (1.0, 5.0):
        out[lead] = lower_bound(ScallopStrip(surface, FLAT, H, lead_deg=lead), region)
    strip = ScallopStrip(surface, FLAT, H, lead_deg=1.0)
    out["finer"] = lower_bound(strip, region, rel_tol=1e-3, initial_cells=20)
    return out


def example1_area_element(u, v):
    """|Su x Sv| of Example 1 in closed form: Su = (100, 0, 2 z'), Sv = (0, 100, -z'),
    z' = -800 q exp(-40 q^2), q = 2u - 0.5 - v, so |Su x Sv| = 10^4 sqrt(1 + 5e-4 z'^2)."""
    q = 2.0 * u - 0.5 - v
    zq = -800.0 * q * np.exp(-40.0 * q * q)
    return 1e4 * np.sqrt(1.0 + 5e-4 * zq * zq)


def test_example1_bound_is_stable_and_matches_independent_quadratures(example1_bounds):
    from scipy.integrate import dblquad

    coarse, finer = example1_bounds[1.0], example1_bounds["finer"]
    assert coarse["converged"] and finer["converged"] and finer["evaluations"] > coarse["evaluations"]
    area, _ = dblquad(lambda v, u: example1_area_element(u, v), 0.0, 1.0, 0.0, 1.0, epsrel=1e-10)
    assert coarse["area_mm2"] == pytest.approx(area, rel=1e-6)
    assert coarse["lower_bound_mm"] == pytest.approx(finer["lower_bound_mm"], rel=0.005)
    # The integrand dA / w_max on a dense midpoint grid (100 x 100), w_max from the strip
    # model itself (its widths are tested against closed forms elsewhere): the adaptive
    # quadrature must agree within its 0.5 % target (measured: 3e-5).
    x = (np.arange(100) + 0.5) / 100
    U, V = (a.ravel() for a in np.meshgrid(x, x, indexing="ij"))
    surface = Example1()
    for lead in (1.0, 5.0):
        _, w = ScallopStrip(surface, FLAT, H, lead_deg=lead).best_direction(U, V)
        reference = float(np.mean(example1_area_element(U, V) / w))
        assert example1_bounds[lead]["lower_bound_mm"] == pytest.approx(reference, rel=1e-3)
    # A larger lead narrows the flat end's strip: the bound grows.
    assert example1_bounds[5.0]["lower_bound_mm"] > example1_bounds[1.0]["lower_bound_mm"] * 1.1


def test_bound_reports_an_unavoidable_gouge():
    tight = ScallopStrip(Cylinder(2.0, concave=True, length=10.0, half_angle=0.5), FLAT, H, source="job.toml")
    region = Region.whole_domain(tight.surface.domain)
    with pytest.raises(InputError, match="cutter.radius: the cutter gouges at"):
        lower_bound(tight, region)
