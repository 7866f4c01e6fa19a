"""PNG pictures of grids, paths and scallop maps, on the part's x, y in mm (paper Figs. 9, 11, 12).

matplotlib is imported lazily and forced onto the non-interactive Agg backend;
PNGs are written without timestamps so the same job gives the same bytes.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

from csfc_core.contracts.model import MoveKind

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.geometry import Surface
    from csfc_core.contracts.model import Grid, Toolpath
    from csfc_core.contracts.region import Region


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


#: Colours of a written picture: plots have few, and a palette PNG is a third of an RGBA one.
PALETTE_COLOURS = 256
#: Line drawings (grids, paths, charts) need fewer: a handful of line colours and their antialiasing.
LINE_COLOURS = 64


def _png(fig, colours: int = LINE_COLOURS) -> bytes:
    """The figure as a palette PNG of ``colours`` colours (no timestamp: the same figure gives
    the same bytes). The colours that carry meaning (moves, tool axis, gouge, uncut) are always
    in the palette: an adaptive palette alone merges a colour that covers few pixels into its
    neighbour, and a legend would then name a colour the picture does not show."""
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    _pyplot().close(fig)
    image = Image.open(io.BytesIO(buf.getvalue())).convert("RGB")
    adaptive = image.quantize(colors=colours - len(KEY_COLOURS), method=Image.Quantize.MEDIANCUT,
                              dither=Image.Dither.NONE)
    entries = adaptive.getpalette()[: 3 * (colours - len(KEY_COLOURS))]
    palette = Image.new("P", (1, 1))
    palette.putpalette(entries + [c for rgb in KEY_COLOURS for c in rgb] + [0] * 3 * (256 - colours))
    small = image.quantize(palette=palette, dither=Image.Dither.NONE)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def _rgb(name) -> tuple[int, int, int]:
    from matplotlib.colors import to_rgb

    return tuple(int(round(255 * c)) for c in to_rgb(name))  # type: ignore[return-value]


def _grid_lines(grid: "Grid"):
    """Node index pairs of the grid lines that border at least one active cell."""
    active = grid.active
    nu, nv = grid.node_shape
    along_xi = np.zeros((nu - 1, nv), bool)  # edge (i,j)-(i+1,j)
    along_xi[:, :-1] |= active
    along_xi[:, 1:] |= active
    along_eta = np.zeros((nu, nv - 1), bool)  # edge (i,j)-(i,j+1)
    along_eta[:-1, :] |= active
    along_eta[1:, :] |= active
    return along_xi, along_eta


def _segments(A: np.ndarray, B: np.ndarray, keep: np.ndarray) -> np.ndarray:
    return np.stack([A[keep], B[keep]], axis=1)


#: Samples per side of the surface grid drawn as z contours under the plan views.
_CONTOUR_SAMPLES = 60


def part_xyz(surface: "Surface", region: "Region", samples: int = _CONTOUR_SAMPLES):
    """The part's x, y, z (mm) on a ``samples`` x ``samples`` grid over the region's (u, v) box,
    NaN outside the region (for the z contours of the plan views)."""
    u0, v0, u1, v1 = region.bounds
    U, V = np.meshgrid(np.linspace(u0, u1, samples), np.linspace(v0, v1, samples), indexing="ij")
    P = np.asarray(surface.point(U, V), dtype=float)
    inside = region.contains(U.ravel(), V.ravel()).reshape(U.shape)
    Z = np.where(inside, P[..., 2], np.nan)
    return P[..., 0], P[..., 1], Z


def plan_axes(ax, surface: "Surface", region: "Region") -> None:
    """A plan view on the part's x, y (mm): equal scale, the region's outline, z as labelled contours."""
    X, Y, Z = part_xyz(surface, region)
    if np.isfinite(Z).any() and np.nanmax(Z) - np.nanmin(Z) > 1e-9:
        lines = ax.contour(X, Y, Z, levels=8, colors="0.55", linewidths=0.5)
        ax.clabel(lines, fontsize=6, fmt="z %.3g")
    for loop in region.boundary_curves():
        P = np.asarray(surface.point(loop[:, 0], loop[:, 1]), dtype=float)
        ax.plot(P[:, 0], P[:, 1], color="black", lw=1.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def grid_png(surface: "Surface", region: "Region", grid: "Grid", title: str = "") -> bytes:
    """``grid.png``: :func:`grid_figure` as a PNG."""
    return _png(grid_figure(surface, region, grid, title))


def grid_figure(surface: "Surface", region: "Region", grid: "Grid", title: str = ""):
    """Two panels: the grid on the part's x, y (mm) with z contours, and on the surface in 3-D."""
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    from matplotlib.collections import LineCollection

    along_xi, along_eta = _grid_lines(grid)
    S = surface.point(grid.U, grid.V)
    fig = plt.figure(figsize=(10, 4.6))
    ax = fig.add_subplot(1, 2, 1)
    segs3 = np.concatenate([_segments(S[:-1, :], S[1:, :], along_xi), _segments(S[:, :-1], S[:, 1:], along_eta)])
    ax.add_collection(LineCollection(segs3[..., :2], colors="tab:blue", linewidths=0.5))
    plan_axes(ax, surface, region)
    ax.set_title(f"grid on the part: {grid.node_shape[0]} x {grid.node_shape[1]} nodes", fontsize=10)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.add_collection(Line3DCollection(segs3, colors="tab:blue", linewidths=0.4))
    _limits3d(ax3, S.reshape(-1, 3))
    ax3.set_title("grid on the surface (mm)", fontsize=10)
    fig.suptitle(title)
    return fig


#: How each kind of move is drawn: (label, colour, line style).
MOVE_STYLES = {
    MoveKind.FEED: ("cutting", "tab:blue", "solid"),
    MoveKind.PLUNGE: ("approach", "tab:green", "solid"),
    MoveKind.RETRACT: ("retract", "tab:orange", "solid"),
    MoveKind.RAPID: ("rapid / link", "tab:red", "dashed"),
}


def _moves(ax, P: np.ndarray, kinds: np.ndarray, collection, width: float) -> list:
    """One line collection per kind of move (the kind of the point a segment arrives at); legend handles."""
    from matplotlib.lines import Line2D

    seg = np.stack([P[:-1], P[1:]], axis=1)
    ok = np.all(np.isfinite(seg), axis=(1, 2))
    handles = []
    for kind, (label, colour, style) in MOVE_STYLES.items():
        keep = ok & (kinds[1:] == kind)
        if not keep.any():
            continue
        ax.add_collection(collection(seg[keep], colors=colour, linewidths=width, linestyles=style))
        handles.append(Line2D([], [], color=colour, linestyle=style, label=f"{label} ({int(keep.sum())})"))
    return handles


#: Colour of the tool-axis vectors of the 3-D path view.
TOOL_AXIS_COLOUR = "tab:purple"


def tool_axes_at_intervals(path: "Toolpath", count: int = 40) -> np.ndarray:
    """Indices of about ``count`` cutting points evenly spaced along the path's length, where the
    3-D view draws the tool axis."""
    P = path.tips if path.tips is not None else path.points
    feed = np.flatnonzero((path.kinds == MoveKind.FEED) & np.all(np.isfinite(P), axis=1))
    if feed.size == 0:
        return feed
    step = np.linalg.norm(np.diff(P[feed], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    marks = np.linspace(0.0, s[-1], min(count, feed.size))
    return np.unique(feed[np.clip(np.searchsorted(s, marks), 0, feed.size - 1)])


def path_png(surface: "Surface", region: "Region", path: "Toolpath", title: str = "") -> bytes:
    """``toolpath.png``: :func:`path_figure` as a PNG."""
    return _png(path_figure(surface, region, path, title))


def path_figure(surface: "Surface", region: "Region", path: "Toolpath", title: str = ""):
    """Two panels: the CC path on the part's x, y (mm) with z contours, and the tool tip's path in
    3-D with the tool axis drawn at intervals; every kind of move in its own style, in a legend."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    fig = plt.figure(figsize=(10.5, 4.6))
    ax = fig.add_subplot(1, 2, 1)
    handles = _moves(ax, path.points[:, :2], path.kinds, LineCollection, 0.6)
    plan_axes(ax, surface, region)
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85)
    ax.set_title(f"CC path on the part: {len(path)} points", fontsize=10)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    P = path.tips if path.tips is not None else path.points
    handles = _moves(ax3, P, path.kinds, Line3DCollection, 0.5)
    half = _limits3d(ax3, P)
    if path.axes is not None and path.tips is not None:
        from matplotlib.lines import Line2D

        at = tool_axes_at_intervals(path)
        tips, axes = P[at], path.axes[at] * (0.15 * half)
        ax3.add_collection(Line3DCollection(np.stack([tips, tips + axes], axis=1), colors=TOOL_AXIS_COLOUR, linewidths=0.9))
        handles.append(Line2D([], [], color=TOOL_AXIS_COLOUR, label=f"tool axis ({len(at)} poses)"))
    ax3.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.85)
    ax3.set_title("tool tip path (mm)" + (" and tool axis" if path.tips is not None else ""), fontsize=10)
    fig.suptitle(title)
    return fig


def _limits3d(ax, P: np.ndarray) -> float:
    """Equal scales on the three axes around ``P``, labelled in mm; returns the half range (mm)."""
    P = P[np.all(np.isfinite(P), axis=1)]
    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-9)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    return half


def scallop_map_png(*args, **kwargs) -> bytes:
    """``scallop.png``: :func:`scallop_map_figure` as a PNG."""
    return _png(scallop_map_figure(*args, **kwargs), PALETTE_COLOURS)


def scallop_map_figure(
    X: np.ndarray,
    Y: np.ndarray,
    Z: np.ndarray,
    values: np.ndarray,
    tolerance: float,
    *,
    gouge_tolerance: float,
    title: str = "",
    peak: tuple[float, float, float] | None = None,
):
    """The scallop map on the part's x, y (mm): ``values`` (remaining material, mm; NaN outside,
    +inf uncut) on the sample grid ``X``, ``Y``, z as contours of ``Z``. The colour scale covers the
    measured range (and the tolerance ``h``, marked on it): viridis up to ``h``, red above; gouges
    blue, uncut grey; the highest scallop is marked and labelled."""
    plt = _pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    h = float(tolerance)
    values = np.asarray(values, float)
    finite = np.isfinite(values)
    if peak is None and finite.any():
        k = np.unravel_index(np.argmax(np.where(finite, values, -np.inf)), values.shape)
        peak = (float(X[k]), float(Y[k]), float(values[k]))
    top = max(float(values[finite].max()) if finite.any() else 0.0, h, peak[2] if peak else 0.0) * 1.0001
    bottom = min(float(values[finite].min()) if finite.any() else 0.0, 0.0)
    cmap, norm = _scallop_colours(plt, h, bottom, top)
    fig = plt.figure(figsize=(6.6, 5.3))
    ax = fig.add_subplot()
    shown = np.ma.masked_invalid(np.where(values < -gouge_tolerance, np.nan, values))
    ok = np.isfinite(X) & np.isfinite(Y)
    Xf, Yf = np.where(ok, X, np.nanmean(X)), np.where(ok, Y, np.nanmean(Y))
    mesh = ax.pcolormesh(Xf, Yf, shown, cmap=cmap, norm=norm, shading="nearest", rasterized=True)
    for mask, colour in ((values < -gouge_tolerance, _GOUGE), (np.isposinf(values), _UNCUT)):
        if mask.any():
            ax.pcolormesh(Xf, Yf, np.ma.masked_where(~mask, np.ones_like(values)), cmap=ListedColormap([colour]),
                          shading="nearest", rasterized=True)
    Zm = np.where(np.isnan(values), np.nan, Z)
    if np.isfinite(Zm).any() and np.nanmax(Zm) - np.nanmin(Zm) > 1e-9:
        lines = ax.contour(Xf, Yf, Zm, levels=8, colors="0.15", linewidths=0.5, alpha=0.6)
        ax.clabel(lines, fontsize=6, fmt="z %.3g")
    if peak is not None:
        ax.plot(peak[0], peak[1], marker="x", color="black", markersize=10, mew=2)
        ax.annotate(f"max {peak[2]:.4f} mm\nat x {peak[0]:.1f}, y {peak[1]:.1f}", peak[:2], xytext=(8, 8),
                    textcoords="offset points", fontsize=8, bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8})
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title or "remaining material (scallop height)", fontsize=9)
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(f"scallop height (mm); black line: tolerance h = {h:g} mm")
    bar.ax.axhline(h, color="k", linewidth=2.0)
    handles = [Patch(color=_GOUGE, label=f"gouge > {gouge_tolerance:g} mm"), Patch(color=_UNCUT, label="uncut")]
    ax.legend(handles=handles, loc="lower right", fontsize=7, framealpha=0.8)
    return fig


_GOUGE = (0.12, 0.35, 0.95, 1.0)
_UNCUT = (0.6, 0.6, 0.6, 1.0)

#: Colours every picture's palette keeps exactly (see :func:`_png`).
KEY_COLOURS = tuple(dict.fromkeys(
    [_rgb(style[1]) for style in MOVE_STYLES.values()] + [_rgb(TOOL_AXIS_COLOUR), _rgb(_GOUGE[:3]), _rgb(_UNCUT[:3]),
                                                            (0, 0, 0), (255, 255, 255)]))


def _scallop_colours(plt, h: float, bottom: float, top: float):
    """Viridis from ``bottom`` up to the tolerance ``h``, a red ramp from ``h`` to ``top``."""
    from matplotlib.colors import ListedColormap, Normalize

    n_below = min(256, max(1, int(round(256 * (h - bottom) / (top - bottom)))))
    n_above = 256 - n_below
    below = plt.get_cmap("viridis")(np.linspace(0.0, 1.0, n_below))
    above = np.column_stack([np.linspace(0.85, 0.55, n_above), np.linspace(0.25, 0.0, n_above),
                             np.linspace(0.2, 0.05, n_above), np.ones(n_above)])
    return ListedColormap(np.vstack([below, above])), Normalize(bottom, top)


def compare_bars_png(
    labels: list[str],
    lengths_mm: list[float | None],
    times_s: list[float | None],
    *,
    bound_mm: float | None = None,
    paper_mm: list[float | None] | None = None,
    title: str = "",
) -> bytes:
    """Bar charts of path length and estimated machining time per cell (``compare_lengths.png``).

    Missing values (failed cells) leave a gap; the lower bound is a dashed
    line, the paper's lengths black markers.
    """
    plt = _pyplot()
    x = np.arange(len(labels))

    def values(seq):
        return np.array([np.nan if v is None else float(v) for v in seq])

    fig, (ax_len, ax_time) = plt.subplots(1, 2, figsize=(max(8.0, 1.3 * len(labels) + 4), 4.8))
    lengths = values(lengths_mm)
    ax_len.bar(x, lengths, color="tab:blue", label="this run")
    tops = [np.nanmax(lengths, initial=0.0)]
    if paper_mm is not None and any(v is not None for v in paper_mm):
        ax_len.plot(x, values(paper_mm), "k_", markersize=22, markeredgewidth=2, label="paper")
        tops.append(np.nanmax(values(paper_mm), initial=0.0))
    if bound_mm:
        ax_len.axhline(bound_mm, color="tab:red", ls="--", lw=1, label=f"lower bound {bound_mm:.0f} mm")
        tops.append(bound_mm)
    ax_len.set_ylim(0.0, 1.25 * max(max(tops), 1e-9))  # room for the legend above the bars
    ax_len.set_ylabel("path length (mm)")
    ax_len.legend(loc="upper right", fontsize=8, ncol=3)
    times = values(times_s)
    minutes = np.nanmax(times, initial=0.0) > 120.0
    ax_time.bar(x, times / 60.0 if minutes else times, color="tab:green")
    ax_time.set_ylabel(f"estimated machining time ({'min' if minutes else 's'})")
    for ax in (ax_len, ax_time):
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return _png(fig)


def sweep_lines_png(
    x_name: str,
    series: dict[str, tuple[list[float], list[float | None], list[float | None]]],
    *,
    title: str = "",
) -> bytes:
    """Path length and machining time against one swept parameter, a line per other setting.

    ``series`` maps a label to ``(x values, lengths (mm), times (s))``.
    """
    plt = _pyplot()
    fig, (ax_len, ax_time) = plt.subplots(1, 2, figsize=(11, 4.8))
    for label, (xs, lengths, times) in series.items():
        order = np.argsort(xs)
        xv = np.asarray(xs, float)[order]
        for ax, ys, scale in ((ax_len, lengths, 1.0), (ax_time, times, 1.0)):
            yv = np.array([np.nan if y is None else float(y) * scale for y in ys])[order]
            ax.plot(xv, yv, "o-", label=label or None)
    ax_len.set_ylabel("path length (mm)")
    ax_time.set_ylabel("estimated machining time (s)")
    for ax in (ax_len, ax_time):
        ax.set_xlabel(x_name)
        ax.grid(alpha=0.3)
    if any(series):
        ax_len.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _png(fig)
