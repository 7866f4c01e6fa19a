"""Regions read from DXF: loops, holes, flattening, and every input error."""

from __future__ import annotations

import math

import ezdxf
import numpy as np
import pytest
from ezdxf.math import closed_uniform_bspline

from csfc_core.contracts.errors import InputError
from csfc_core.stages.region_dxf import load_dxf_region

DOMAIN = ((0.0, 100.0), (0.0, 60.0))
SQUARE = [(5, 5), (95, 5), (95, 55), (5, 55)]


def drawing():
    doc = ezdxf.new(units=4)
    return doc, doc.modelspace()


def save(tmp_path, doc, name="boundary.dxf"):
    path = tmp_path / name
    doc.saveas(path)
    return path


def load(path, **kw):
    return load_dxf_region(path, domain=DOMAIN, source="job.toml", **kw)


def test_outer_loop_and_holes_of_every_kind(tmp_path):
    doc, msp = drawing()
    msp.add_circle((20, 20), 5)  # drawn before the outer loop on purpose
    msp.add_lwpolyline(SQUARE, close=True)
    msp.add_ellipse((50, 30), major_axis=(8, 0), ratio=0.5)
    msp.add_spline(fit_points=[(70, 10), (80, 12), (82, 20), (72, 22), (70, 10)])  # closed by its points
    msp.add_polyline2d([(10, 40), (20, 40), (15, 50)], close=True)
    spline = msp.add_spline()
    spline.apply_construction_tool(closed_uniform_bspline([(80, 40), (90, 42), (88, 50), (78, 48)]))
    spline.closed = True
    msp.add_text("notes are ignored").set_placement((1, 1))
    region = load(save(tmp_path, doc))
    assert len(region.holes) == 5
    assert np.allclose(region.bounds, (5, 5, 95, 55))
    holes = math.pi * 25 + math.pi * 8 * 4 + 50
    spline_areas = 90 * 50 - holes - region.area
    assert 150 < spline_areas < 260  # the two spline islands, roughly 100 mm^2 each
    assert region.contains([20, 50, 30], [20, 30, 5.0 + 1e-9]).tolist() == [False, False, True]


def test_flattening_follows_the_tolerance_and_bulges(tmp_path):
    doc, msp = drawing()
    msp.add_lwpolyline([(10, 30, 1), (50, 30, 1)], format="xyb", close=True)  # a circle of two bulges
    exact = math.pi * 20**2
    path = save(tmp_path, doc)
    coarse = load(path, tolerance=0.5)
    fine = load(path)  # default: 1e-4 of the domain size
    assert abs(fine.area - exact) < 1e-3 * exact < abs(coarse.area - exact)
    assert coarse.area < fine.area < exact  # inscribed polygons


def test_layers(tmp_path):
    doc, msp = drawing()
    msp.add_lwpolyline(SQUARE, close=True, dxfattribs={"layer": "BOUNDARY"})
    msp.add_circle((30, 30), 40, dxfattribs={"layer": "SKETCH"})  # would leave the domain
    region = load(save(tmp_path, doc), layer="BOUNDARY")
    assert region.area == pytest.approx(90 * 50)
    with pytest.raises(InputError, match="no closed loop .* on layer 'NONE'"):
        load(save(tmp_path, doc), layer="NONE")


def entity_error(tmp_path, build, pattern):
    doc, msp = drawing()
    build(msp)
    with pytest.raises(InputError, match=pattern) as info:
        load(save(tmp_path, doc))
    return str(info.value)


def test_open_loops(tmp_path):
    text = entity_error(tmp_path, lambda m: m.add_lwpolyline([(10, 10), (50, 10), (50, 30)]), "polyline is not closed")
    handle = text.split("#")[1].split(":")[0]
    assert text == f"boundary.dxf: entity #{handle}: polyline is not closed"
    entity_error(tmp_path, lambda m: m.add_spline(fit_points=[(10, 10), (50, 12), (30, 40)]), r"entity #\w+: spline is not closed")
    entity_error(
        tmp_path,
        lambda m: m.add_ellipse((50, 30), major_axis=(8, 0), ratio=0.5, start_param=0, end_param=3),
        r"entity #\w+: ellipse is not closed",
    )
    entity_error(tmp_path, lambda m: m.add_line((0, 0), (10, 10)), r"entity #\w+: line is an open curve")


def test_self_intersection(tmp_path):
    bow_tie = [(10, 10), (50, 50), (50, 10), (10, 50)]
    entity_error(tmp_path, lambda m: m.add_lwpolyline(bow_tie, close=True), r"boundary.dxf: entity #\w+: loop intersects itself")


def test_loop_outside_the_domain(tmp_path):
    def build(m):
        m.add_lwpolyline(SQUARE, close=True)
        m.add_circle((50, 58), 5)

    entity_error(tmp_path, build, r"entity #\w+: loop leaves the surface's parametric domain")


def test_loops_crossing_each_other(tmp_path):
    def build(m):
        m.add_lwpolyline(SQUARE, close=True)
        m.add_circle((30, 30), 6)
        m.add_circle((38, 30), 6)

    text = entity_error(tmp_path, build, r"entity #\w+: crosses or touches entity #\w+")
    assert text.count("entity #") == 2


def test_hole_crossing_the_outer_loop(tmp_path):
    def build(m):
        m.add_lwpolyline(SQUARE, close=True)
        m.add_circle((95, 30), 4)

    entity_error(tmp_path, build, r"crosses or touches entity #\w+")


def test_no_loops(tmp_path):
    def build(m):
        m.add_text("nothing to machine")
        m.add_point((3, 3))

    text = entity_error(tmp_path, build, "no closed loop")
    assert text.startswith("boundary.dxf: no closed loop (LWPOLYLINE, POLYLINE, SPLINE, CIRCLE or ELLIPSE) in modelspace")


def test_nested_holes(tmp_path):
    def build(m):
        m.add_lwpolyline(SQUARE, close=True)
        m.add_circle((40, 30), 15)
        m.add_circle((40, 30), 5)

    entity_error(tmp_path, build, r"entity #\w+: lies inside the hole entity #\w+: islands inside holes are not supported")


def test_more_than_one_outermost_loop(tmp_path):
    def build(m):
        m.add_circle((20, 30), 10)
        m.add_circle((70, 30), 10)

    text = entity_error(tmp_path, build, "more than one outermost loop")
    assert text.startswith("boundary.dxf: more than one outermost loop (entity #")


def test_files_that_are_not_dxf(tmp_path):
    bad = tmp_path / "notes.dxf"
    bad.write_text("these are my notes\n")
    with pytest.raises(InputError, match=r"^job.toml: region.dxf: cannot read notes.dxf as DXF"):
        load(bad)
    binary = tmp_path / "photo.dxf"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match="cannot read photo.dxf as DXF"):
        load(binary)
    with pytest.raises(InputError, match=r"^job.toml: region.dxf: file missing.dxf not found"):
        load(tmp_path / "missing.dxf")


def test_same_checks_as_inline_loops(tmp_path):
    # A DXF hole that touches the outer loop fails like an inline hole would.
    def build(m):
        m.add_lwpolyline(SQUARE, close=True)
        m.add_lwpolyline([(5, 20), (20, 20), (20, 30), (5, 30)], close=True)

    entity_error(tmp_path, build, r"entity #\w+: crosses or touches entity #\w+")


def test_loops_closed_by_their_points_and_tiny_gaps(tmp_path):
    doc, msp = drawing()
    msp.add_lwpolyline(SQUARE + [SQUARE[0]])  # no closed flag, last point repeats the first
    msp.add_lwpolyline([(20, 20), (30, 20), (30, 30), (20, 30 + 1e-3), (20, 20 + 1e-4)])  # gap below the tolerance
    region = load_dxf_region(save(tmp_path, doc), domain=None)  # no domain: tolerance from the drawing
    assert len(region.holes) == 1
    assert region.area == pytest.approx(90 * 50 - 100, abs=0.01)
    with pytest.raises(InputError, match="polyline is not closed"):
        load(save(tmp_path, doc), tolerance=1e-6)


def test_closed_polyline_ending_in_a_bulge_arc(tmp_path):
    """A closed polyline whose closing segment is a bulge arc is one loop, arc included
    (flattening may end a rounding error away from the start point)."""
    doc = ezdxf.new(units=4)
    # (x, y, start_width, end_width, bulge): a rounded plate whose last segment is an arc.
    doc.modelspace().add_lwpolyline(
        [(0.1, 0.1, 0, 0, 0), (0.9, 0.1, 0, 0, 0), (0.9, 0.9, 0, 0, 0), (0.1, 0.9, 0, 0, 0.2)],
        format="xyseb", close=True,
    )
    path = tmp_path / "plate.dxf"
    doc.saveas(path)
    region = load_dxf_region(path, domain=((0.0, 1.0), (0.0, 1.0)), source="plate.dxf")
    assert region.area > 0.64  # the square plus the bulge on its left side
