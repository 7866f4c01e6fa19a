"""Colour map of the remaining material over the region, as PNG bytes.

Scallop height runs from 0 (dark) to 1.5 h (bright); samples above the
tolerance are drawn on a red scale, gouges in blue and uncut samples in
grey. The image is drawn with matplotlib's Agg canvas (no pyplot state) and
saved without the software tag, so the same input gives the same bytes.
"""

from __future__ import annotations

import io

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_GOUGE = (0.12, 0.35, 0.95, 1.0)
_UNCUT = (0.6, 0.6, 0.6, 1.0)
_OUTSIDE = (1.0, 1.0, 1.0, 0.0)


def scallop_png(
    u: FloatArray,
    v: FloatArray,
    grid: FloatArray,
    tolerance: float,
    *,
    gouge_tolerance: float = 1e-3,
    title: str = "",
) -> bytes:
    """PNG of the remaining-material grid ``grid`` (nu, nv) over ``u`` x ``v``.

    ``grid`` holds NaN outside the region and +inf where uncut (the verifier's
    convention).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([[0.0, 0.05], [np.inf, -0.2]])
    >>> png = scallop_png(np.array([0.25, 0.75]), np.array([0.25, 0.75]), g, 0.1)
    >>> png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    h = float(tolerance)
    top = 1.5 * h
    # Below h: viridis; from h to 1.5 h: a red ramp, so "out of tolerance" reads at a glance.
    below = colormaps["viridis"](np.linspace(0.0, 1.0, 200))
    above = np.column_stack([np.linspace(0.85, 0.55, 100), np.linspace(0.25, 0.0, 100), np.linspace(0.2, 0.05, 100), np.ones(100)])
    cmap = ListedColormap(np.vstack([below, above]))
    norm = Normalize(0.0, top)

    values = np.asarray(grid, float)
    rgba = cmap(norm(np.clip(np.nan_to_num(values, nan=0.0, posinf=0.0), 0.0, top)))
    rgba[values < -gouge_tolerance] = _GOUGE
    rgba[np.isposinf(values)] = _UNCUT
    rgba[np.isnan(values)] = _OUTSIDE

    du = (u[1] - u[0]) if len(u) > 1 else 1.0
    dv = (v[1] - v[0]) if len(v) > 1 else 1.0
    extent = (u[0] - du / 2, u[-1] + du / 2, v[0] - dv / 2, v[-1] + dv / 2)
    fig = Figure(figsize=(7.0, 6.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.imshow(np.transpose(rgba, (1, 0, 2)), origin="lower", extent=extent, aspect="auto", interpolation="nearest")
    ax.set_xlabel("u")
    ax.set_ylabel("v")
    ax.set_title(title or "remaining material (scallop height)", fontsize=10)
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax)
    bar.set_label("scallop height (mm)")
    bar.ax.axhline(h, color="k", linewidth=1.0)
    handles = [Patch(color=_GOUGE, label="gouge"), Patch(color=_UNCUT, label="uncut")]
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
