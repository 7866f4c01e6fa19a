"""PNG pictures of grids and paths, in (u, v) and on the surface (paper Figs. 9, 11, 12).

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


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    _pyplot().close(fig)
    return buf.getvalue()


def _draw_region(ax, region: "Region") -> None:
    for loop in region.boundary_curves():
        ax.plot(loop[:, 0], loop[:, 1], color="black", lw=1.2)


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


def grid_png(surface: "Surface", region: "Region", grid: "Grid", title: str = "") -> bytes:
    """Two panels: the grid in (u, v) over the region, and on the surface in 3-D."""
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    from matplotlib.collections import LineCollection

    along_xi, along_eta = _grid_lines(grid)
    P = grid.nodes()
    S = surface.point(grid.U, grid.V)
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1)
    segs = np.concatenate([_segments(P[:-1, :], P[1:, :], along_xi), _segments(P[:, :-1], P[:, 1:], along_eta)])
    ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=0.5))
    _draw_region(ax, region)
    ax.set_aspect("equal")
    ax.set_xlabel("u")
    ax.set_ylabel("v")
    ax.set_title(f"grid in (u, v): {grid.node_shape[0]} x {grid.node_shape[1]} nodes")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    segs3 = np.concatenate([_segments(S[:-1, :], S[1:, :], along_xi), _segments(S[:, :-1], S[:, 1:], along_eta)])
    ax3.add_collection(Line3DCollection(segs3, colors="tab:blue", linewidths=0.4))
    _limits3d(ax3, S.reshape(-1, 3))
    ax3.set_title("grid on the surface (mm)")
    fig.suptitle(title)
    return _png(fig)


def path_png(surface: "Surface", region: "Region", path: "Toolpath", title: str = "") -> bytes:
    """Two panels: the path in (u, v) and on the surface; rapid moves dashed red."""
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1)
    uv = path.uv
    feed = path.kinds[1:] == MoveKind.FEED
    seg_uv = np.stack([uv[:-1], uv[1:]], axis=1)
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ok = feed & np.all(np.isfinite(seg_uv), axis=(1, 2))
    ax.add_collection(LineCollection(seg_uv[ok], colors="tab:blue", linewidths=0.6))
    _draw_region(ax, region)
    ax.set_aspect("equal")
    ax.set_xlabel("u")
    ax.set_ylabel("v")
    ax.set_title(f"path in (u, v): {len(path)} points")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    P = path.tips if path.tips is not None else path.points
    seg = np.stack([P[:-1], P[1:]], axis=1)
    ax3.add_collection(Line3DCollection(seg[feed], colors="tab:blue", linewidths=0.5))
    if np.any(~feed):
        ax3.add_collection(Line3DCollection(seg[~feed], colors="tab:red", linewidths=0.5, linestyles="dashed"))
    _limits3d(ax3, P)
    ax3.set_title("path on the surface (mm)")
    fig.suptitle(title)
    return _png(fig)


def _limits3d(ax, P: np.ndarray) -> None:
    P = P[np.all(np.isfinite(P), axis=1)]
    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-9)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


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
