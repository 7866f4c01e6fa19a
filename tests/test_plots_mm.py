"""Pictures in millimetres: plan views on the part's x, y, the scallop map's scale and maximum,
the 3-D path view's tool axes and legend, small palette PNGs."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job
from csfc_core.contracts.model import MoveKind
from csfc_core.output import plots

#: A 60 x 30 mm plate off the origin (x 10..70, y -5..25): in (u, v) it would be a unit square.
PLATE = """\
[surface]
kind = "expression"
x = "60*u + 10"
y = "30*v - 5"
z = "1.5*exp(-((u - 0.5)**2 + (v - 0.5)**2)/0.1)"

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = 0.3

[grid]
generator = "iso-parametric"

[path]
strategy = "zigzag"
"""
X_RANGE, Y_RANGE = (10.0, 70.0), (-5.0, 25.0)


@pytest.fixture(scope="module")
def plate_run():
    job = load_job_text(PLATE, source="plate.toml", base_dir=Path("."), registry=default_registry(), name="plate")
    return run_job(job, default_registry())


def _assert_plan_in_mm(ax) -> None:
    """x, y labelled in mm, equal scale, limits spanning the plate's extent (not the unit square)."""
    assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)"
    assert ax.get_aspect() == 1.0
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 <= X_RANGE[0] + 1e-6 and x1 >= X_RANGE[1] - 1e-6 and x1 - x0 < 1.2 * (X_RANGE[1] - X_RANGE[0])
    assert y0 <= Y_RANGE[0] + 1e-6 and y1 >= Y_RANGE[1] - 1e-6 and y1 - y0 < 1.2 * (Y_RANGE[1] - Y_RANGE[0])


def test_grid_and_path_plan_views_are_on_the_parts_x_y(plate_run):
    state = plate_run
    grid_fig = plots.grid_figure(state.surface, state.region, state.grid)
    _assert_plan_in_mm(grid_fig.axes[0])
    path_fig = plots.path_figure(state.surface, state.region, state.path)
    _assert_plan_in_mm(path_fig.axes[0])
    ax3 = path_fig.axes[1]
    assert (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()) == ("x (mm)", "y (mm)", "z (mm)")


def test_the_3d_path_view_has_tool_axes_and_a_legend_for_every_kind_of_move(plate_run):
    state = plate_run
    fig = plots.path_figure(state.surface, state.region, state.path)
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    for kind in ("cutting", "approach", "retract", "tool axis"):
        assert any(label.startswith(kind) for label in labels), (kind, labels)
    # The tool axes are drawn at poses spread along the whole path, each from its tip along its axis.
    at = plots.tool_axes_at_intervals(state.path)
    assert 10 <= len(at) <= 40
    tips = state.path.tips[at]
    assert np.ptp(tips[:, 0]) > 0.5 * (X_RANGE[1] - X_RANGE[0])


def test_the_scallop_map_scale_covers_the_measured_range_with_the_tolerance_and_marks_the_maximum():
    x, y = np.meshgrid(np.linspace(0.0, 120.0, 61), np.linspace(0.0, 100.0, 51), indexing="ij")
    values = 0.05 + 0.03 * np.sin(x / 7.0) ** 2
    values[40, 20] = 0.31  # the peak, over the tolerance 0.1 (the old scale stopped at 1.5 h = 0.15)
    values[:3, :3] = np.nan  # outside the region
    fig = plots.scallop_map_figure(x, y, np.zeros_like(x), values, 0.1, gouge_tolerance=0.005)
    ax, bar = fig.axes
    _lo, hi = bar.get_ylim()
    assert hi >= 0.31 and hi < 0.32  # the actual maximum, not a fixed multiple of h
    assert any(abs(line.get_ydata()[0] - 0.1) < 1e-12 for line in bar.lines)  # the tolerance marked
    assert "h = 0.1 mm" in bar.get_ylabel()
    texts = [t.get_text() for t in ax.texts]
    assert any("max 0.3100 mm" in t and "x 80.0, y 40.0" in t for t in texts), texts
    assert ax.get_xlabel() == "x (mm)" and ax.get_aspect() == 1.0
    assert ax.get_xlim()[1] - ax.get_xlim()[0] == pytest.approx(120.0 + 2.0, abs=2.5)  # the part, not (u, v)


def test_a_large_sample_grid_keeps_its_peak_and_its_gouges_in_the_picture():
    from csfc_verify.scallop_map import MAX_CELLS, picture_grid

    n = 3 * MAX_CELLS + 7
    u = (np.arange(n) + 0.5) / n
    grid = np.full((n, n), 0.02)
    grid[500, 17] = 0.4
    grid[n - 1, n - 1] = -0.2
    uc, vc, shown = picture_grid(u, u, grid, gouge_tolerance=0.01)
    assert max(shown.shape) <= MAX_CELLS and len(uc) == shown.shape[0] and len(vc) == shown.shape[1]
    assert shown.max() == 0.4 and shown.min() == -0.2
    assert uc[0] > u[0] and uc[-1] > u[-1] - 4.0 / n


def test_run_pictures_are_small_palette_pngs(plate_run):
    for name in ("grid.png", "toolpath.png", "scallop.png"):
        data = plate_run.outputs.files[name]
        image = Image.open(io.BytesIO(data))
        assert image.format == "PNG" and image.mode == "P", name
        assert len(data) < 120_000, (name, len(data))


def test_the_legends_colours_are_in_the_picture(plate_run):
    """A palette PNG keeps every colour the legend names, however few pixels have it."""
    image = Image.open(io.BytesIO(plate_run.outputs.files["toolpath.png"])).convert("RGB")
    present = {rgb for _, rgb in image.getcolors(maxcolors=1 << 16)}
    for kind in (MoveKind.FEED, MoveKind.PLUNGE, MoveKind.RETRACT):
        assert plots._rgb(plots.MOVE_STYLES[kind][1]) in present, plots.MOVE_STYLES[kind][0]
    assert plots._rgb(plots.TOOL_AXIS_COLOUR) in present
