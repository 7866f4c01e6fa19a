"""Regions from DXF drawings: closed loops drawn in the (u, v) parameter plane.

Closed LWPOLYLINE (bulges included), POLYLINE, SPLINE, CIRCLE and ELLIPSE
entities in modelspace are loops; drawing coordinates are (u, v). The loop
that contains all the others is the outer boundary, the others are holes.
Curves are flattened to polylines within ``tolerance`` (ezdxf's own
flattening; splines are evaluated on their valid knot span, which also
covers periodic splines). Annotation and other entities (TEXT, DIMENSION,
POINT, HATCH, INSERT...) are ignored; LINE and ARC entities are rejected
because a boundary drawn from separate pieces is not a loop.

Every problem is an :class:`~csfc_core.contracts.errors.InputError` that names the file
and the entity handle, e.g. ``boundary.dxf: entity #2F: polyline is not
closed``. Each loop goes through :class:`~csfc_core.contracts.region.Region`'s checks
(self-intersection, parametric domain) under its entity name, so inline
``[region] outer/holes`` loops and DXF loops are judged alike.

Examples
--------
>>> import ezdxf, tempfile, pathlib
>>> doc = ezdxf.new(units=4)
>>> _ = doc.modelspace().add_lwpolyline([(0, 0), (1, 0), (1, 1), (0, 1)], close=True)
>>> _ = doc.modelspace().add_circle((0.5, 0.5), 0.2)
>>> tmp = tempfile.TemporaryDirectory()
>>> path = pathlib.Path(tmp.name) / "boundary.dxf"
>>> doc.saveas(path)
>>> region = load_dxf_region(path, domain=((0, 1), (0, 1)), source="job.toml")
>>> len(region.holes), round(region.area, 3)   # 1 - pi 0.2^2
(1, 0.874)
>>> tmp.cleanup()
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LinearRing, Polygon

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

#: Entities that make loops, and the word used for them in messages.
LOOP_TYPES = {
    "LWPOLYLINE": "polyline",
    "POLYLINE": "polyline",
    "SPLINE": "spline",
    "CIRCLE": "circle",
    "ELLIPSE": "ellipse",
}
#: Open curve pieces: rejected with a hint rather than silently ignored.
PIECE_TYPES = {"LINE": "line", "ARC": "arc"}
#: Default flattening tolerance, relative to the size of the domain (or drawing).
RELATIVE_TOLERANCE = 1e-4


def load_dxf_region(
    path: str | Path,
    *,
    domain: tuple[tuple[float, float], tuple[float, float]] | None,
    source: str | None = None,
    tolerance: float | None = None,
    layer: str | None = None,
) -> Region:
    """Read the region of a job from a DXF file.

    Parameters
    ----------
    path : str or Path
        The DXF file.
    domain : ((u0, u1), (v0, v1)) or None
        The surface's parametric domain: every loop must lie inside it.
    source : str, optional
        The job file, named when the DXF cannot be read at all.
    tolerance : float, optional
        Largest distance between a curve and its polyline, in (u, v) units;
        default ``1e-4`` of the domain's size. Gaps up to it close a loop.
    layer : str, optional
        Only read entities on this layer.
    """
    import ezdxf

    path = Path(path)
    name = path.name
    try:
        doc = ezdxf.readfile(path)
    except FileNotFoundError:
        raise InputError(f"file {name} not found", source=source, field="region.dxf") from None
    except (OSError, ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"cannot read {name} as DXF ({exc})", source=source, field="region.dxf") from None

    entities = [e for e in doc.modelspace() if layer is None or e.dxf.get("layer", "0") == layer]
    if tolerance is None:
        tolerance = RELATIVE_TOLERANCE * _size(domain, entities)
    loops: list[FloatArray] = []
    names: list[str] = []
    for entity in entities:
        kind = entity.dxftype()
        label = f"entity #{entity.dxf.handle}"
        if kind in PIECE_TYPES:
            raise InputError(
                f"{PIECE_TYPES[kind]} is an open curve: draw each boundary as one closed "
                "LWPOLYLINE, POLYLINE, SPLINE, CIRCLE or ELLIPSE",
                source=name,
                field=label,
            )
        if kind not in LOOP_TYPES:
            continue
        points = _flatten(entity, tolerance, name, label)
        if np.linalg.norm(points[0] - points[-1]) > tolerance:
            raise InputError(f"{LOOP_TYPES[kind]} is not closed", source=name, field=label)
        # Region's own checks, one loop at a time: self-intersection, area, domain.
        Region(points, domain=domain, source=name, names=[label])
        loops.append(points)
        names.append(label)
    if not loops:
        where = f" on layer {layer!r}" if layer is not None else ""
        raise InputError(
            f"no closed loop (LWPOLYLINE, POLYLINE, SPLINE, CIRCLE or ELLIPSE) in modelspace{where}", source=name
        )
    outer, holes = _arrange(loops, names, name)
    return Region(
        loops[outer],
        [loops[k] for k in holes],
        domain=domain,
        source=name,
        names=[names[outer]] + [names[k] for k in holes],
    )


def _size(domain, entities) -> float:
    if domain is not None:
        (u0, u1), (v0, v1) = domain
        return max(u1 - u0, v1 - v0)
    from ezdxf import bbox

    box = bbox.extents(entities)
    return float(max(box.size.x, box.size.y)) if box.has_data else 1.0


def _flatten(entity, tolerance: float, name: str, label: str) -> FloatArray:
    """Points of a curve entity in (u, v), first and last as the curve gives them."""
    from ezdxf import path as ezpath

    kind = entity.dxftype()
    try:
        if kind == "POLYLINE" and (entity.is_poly_face_mesh or entity.is_polygon_mesh):
            raise InputError("a polyface or polygon mesh is not a boundary loop", source=name, field=label)
        if kind == "SPLINE":
            return _spline_points(entity.construction_tool(), tolerance)
        closed_flag = kind in ("LWPOLYLINE", "POLYLINE") and bool(getattr(entity, "is_closed", False))
        p = ezpath.make_path(entity)
        pts = np.array([(q.x, q.y) for q in p.flattening(tolerance, segments=16)], dtype=float)
        if closed_flag and len(pts):
            # Flattening a closing bulge may end a rounding error away from the start: snap, don't add.
            scale = max(1.0, float(np.abs(pts).max()))
            if np.linalg.norm(pts[0] - pts[-1]) <= 1e-9 * scale:
                pts[-1] = pts[0]
            else:
                pts = np.vstack([pts, pts[:1]])
        return pts
    except InputError:
        raise
    except Exception as exc:  # ezdxf raises many kinds on malformed entities
        raise InputError(f"cannot read this {LOOP_TYPES[kind]} ({exc})", source=name, field=label) from None


def _spline_points(bs, tolerance: float) -> FloatArray:
    """Flatten a (rational) B-spline on its valid span ``[t_p, t_n]``.

    ezdxf flattens over the whole knot vector, which is wrong for unclamped
    (e.g. periodic) knots; scipy evaluates the spline by its definition.
    """
    from scipy.interpolate import BSpline

    p = bs.degree
    ctrl = np.array([(q.x, q.y) for q in bs.control_points], dtype=float)
    knots = np.asarray(bs.knots(), dtype=float)
    weights = np.asarray(bs.weights(), dtype=float) if bs.is_rational else np.ones(len(ctrl))
    curve = BSpline(knots, np.column_stack([ctrl * weights[:, None], weights]), p)
    t0, t1 = knots[p], knots[len(ctrl)]
    spans = max(1, len(np.unique(knots[p : len(ctrl) + 1])) - 1)
    n = 16 * spans
    while True:
        t = np.linspace(t0, t1, n + 1)
        h = curve(t)
        pts = h[:, :2] / h[:, 2:]
        mid = curve(0.5 * (t[:-1] + t[1:]))
        deviation = np.linalg.norm(mid[:, :2] / mid[:, 2:] - 0.5 * (pts[:-1] + pts[1:]), axis=1).max()
        if deviation <= tolerance or n >= 1 << 20:
            return pts
        n *= 2


def _arrange(loops: Sequence[FloatArray], names: Sequence[str], name: str) -> tuple[int, list[int]]:
    """Index of the outer loop and of the holes; crossing, nesting and several outer loops are errors."""
    rings = [LinearRing(p[:-1] if np.allclose(p[0], p[-1]) else p) for p in loops]
    polys = [Polygon(r) for r in rings]
    for i in range(len(rings)):
        for j in range(i):
            if rings[i].intersects(rings[j]):
                raise InputError(f"crosses or touches {names[j]}", source=name, field=names[i])
    inside = np.array([[i != j and polys[j].contains(polys[i]) for j in range(len(polys))] for i in range(len(polys))])
    outermost = [i for i in range(len(polys)) if not inside[i].any()]
    if len(outermost) > 1:
        listed = ", ".join(names[i] for i in outermost)
        raise InputError(
            f"more than one outermost loop ({listed}): the region needs one outer boundary that contains the others",
            source=name,
        )
    outer = outermost[0]
    holes = [i for i in range(len(polys)) if i != outer]
    for i in holes:
        container = [j for j in holes if inside[i, j]]
        if container:
            raise InputError(
                f"lies inside the hole {names[container[0]]}: islands inside holes are not supported",
                source=name,
                field=names[i],
            )
    return outer, holes
