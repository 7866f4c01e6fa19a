"""OpenCascade side of the STEP/IGES loaders: read a file, pick a face, convert it.

Every function imports the OCP (cadquery-ocp) classes it uses, so that this
module imports (and its docs build, and doctest collection runs) without the
optional extra; :mod:`.occ` checks that OCP is there before calling in.

A face becomes a :class:`~.bspline.BSplineSurface` (OpenCascade converts any
other surface type with ``BRepBuilderAPI_NurbsConvert``, which also maps the
trimming curves) and its wires become a :class:`~csfc_core.contracts.region.Region` in
(u, v): the outer wire and one hole per inner wire. Each edge's pcurve (its
curve in the face's parameter plane) is sampled and refined until the surface
image of every polygon segment's midpoint is within ``tolerance`` mm of the
image of the pcurve's midpoint.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.region import Region

from ._net_input import Net, check_net
from .bspline import BSplineSurface

FloatArray = NDArray[np.float64]

#: Points per curved edge before refinement; straight pcurves need only their ends.
INITIAL_SAMPLES = 17
#: Refinement rounds (each may double the points of a segment): 2^12 per initial segment at most.
MAX_ROUNDS = 12

_quiet_lock = threading.Lock()
_quiet = False


def _silence_occ() -> None:
    """OpenCascade prints progress to stdout; keep only failures (stdout may carry JSON)."""
    from OCP.Message import Message, Message_Gravity

    global _quiet
    with _quiet_lock:
        if not _quiet:
            for printer in Message.DefaultMessenger_s().Printers():
                printer.SetTraceLevel(Message_Gravity.Message_Fail)
            _quiet = True


@dataclass
class CadFace:
    """One face of a CAD file, as csfc uses it."""

    surface: BSplineSurface
    index: int
    name: str | None
    faces_in_file: int
    reversed: bool


def read_faces(path: str, fmt: str, shown: str):
    """(faces, names): the distinct faces of a STEP or IGES file and their names (None if unnamed)."""
    from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.IGESControl import IGESControl_Reader
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_Reader
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS

    _silence_occ()
    reader = STEPControl_Reader() if fmt == "step" else IGESControl_Reader()
    Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")  # csfc works in millimetres
    status = reader.ReadFile(path)
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"not a readable {fmt.upper()} file (OpenCascade's reader: "
                         f"{status.name.removeprefix('IFSelect_')})", source=shown)
    reader.TransferRoots()
    if reader.NbShapes() == 0:
        raise InputError(f"no shape could be read from the {fmt.upper()} file", source=shown)
    shape = reader.OneShape()
    found = ShapeMap()
    TopExp.MapShapes_s(shape, TopAbs_FACE, found)
    faces = [TopoDS.Face(found.FindKey(k)) for k in range(1, found.Size() + 1)]
    if not faces:
        raise InputError("the file holds no faces", source=shown)
    transfer = reader.WS().TransferReader()
    names = [_entity_name(transfer, face) for face in faces]
    return faces, names


def _entity_name(transfer, face) -> str | None:
    # Mode -1 searches every transfer result, not only the roots' final ones:
    # the faces of a shell are intermediate results of the shell's transfer.
    entity = transfer.EntityFromShapeResult(face, -1) or transfer.EntityFromShapeResult(face, 1)
    if entity is None:
        return None
    if hasattr(entity, "Name"):  # STEP representation items
        text = entity.Name()
        name = text.ToCString().strip() if text is not None else ""
    elif hasattr(entity, "HasName") and entity.HasName():  # IGES entities
        # NameValue() is the Name property if any, else the label with its
        # subscript, "HOLEFACE(0)": the label alone is what a user writes.
        name = entity.NameValue().ToCString().strip()
        if entity.HasShortLabel():
            label = entity.ShortLabel().ToCString().strip()
            if name.startswith(label + "(") and name.endswith(")"):
                name = label
    else:
        name = ""
    return name or None


def select_face(faces, names: list[str | None], selector: int | str, *, source: str, field: str) -> int:
    """The index of the face a job asks for (by 0-based index or by name)."""
    if isinstance(selector, int):
        if not 0 <= selector < len(faces):
            raise InputError(f"face index {selector} out of range: the file has {len(faces)} "
                             f"face{'s' if len(faces) != 1 else ''} (0..{len(faces) - 1})", source=source, field=field)
        return selector
    matches = [k for k, n in enumerate(names) if n == selector]
    if not matches:
        known = sorted({n for n in names if n})
        listed = f"named faces: {', '.join(repr(n) for n in known[:20])}" if known else "its faces have no names"
        raise InputError(f"no face named {selector!r} in the file ({listed}); "
                         f"or give the face index 0..{len(faces) - 1}", source=source, field=field)
    if len(matches) > 1:
        raise InputError(f"{len(matches)} faces are named {selector!r} (indices {matches}); give the index",
                         source=source, field=field)
    return matches[0]


def face_net(face) -> tuple[Net, object]:
    """The face's surface as a checked net, and the face whose pcurves go with it."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
    from OCP.GeomAbs import GeomAbs_BSplineSurface
    from OCP.TopoDS import TopoDS

    adaptor = BRepAdaptor_Surface(face, False)
    if adaptor.GetType() != GeomAbs_BSplineSurface:
        face = TopoDS.Face(BRepBuilderAPI_NurbsConvert(face, True).Shape())
        adaptor = BRepAdaptor_Surface(face, False)
    bs = adaptor.BSpline()  # a copy with the face's location applied
    if bs.IsUPeriodic():
        bs.SetUNotPeriodic()  # same parametrisation, clamped knots
    if bs.IsVPeriodic():
        bs.SetVNotPeriodic()
    n_u, n_v = bs.NbUPoles(), bs.NbVPoles()
    P = np.empty((n_u, n_v, 3))
    for i in range(n_u):
        for j in range(n_v):
            P[i, j] = bs.Pole(i + 1, j + 1).Coord()
    W = None
    if bs.IsURational() or bs.IsVRational():
        W = np.array([[bs.Weight(i + 1, j + 1) for j in range(n_v)] for i in range(n_u)])
    tu, tv = bs.UKnotSequence(), bs.VKnotSequence()
    knots_u = np.array([tu.Value(k) for k in range(tu.Lower(), tu.Upper() + 1)])
    knots_v = np.array([tv.Value(k) for k in range(tv.Lower(), tv.Upper() + 1)])
    return check_net([bs.UDegree(), bs.VDegree()], knots_u, knots_v, P, W, prefix=""), face


def face_loops(face, surface: BSplineSurface, tolerance: float) -> tuple[FloatArray, list[FloatArray]]:
    """(outer, holes): the face's wires as closed polygons in (u, v)."""
    from OCP.BRepTools import BRepTools
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    outer_wire = BRepTools.OuterWire_s(face)
    outer, holes = None, []
    explorer = TopExp_Explorer(face, TopAbs_WIRE)
    while explorer.More():
        wire = TopoDS.Wire(explorer.Current())
        loop = _wire_polygon(wire, face, surface, tolerance)
        if outer is None and wire.IsSame(outer_wire):
            outer = loop
        else:
            holes.append(loop)
        explorer.Next()
    if outer is None:  # pragma: no cover - every face read from a file has an outer wire
        raise InputError("the face has no outer wire")
    return outer, holes


def _wire_polygon(wire, face, surface: BSplineSurface, tolerance: float) -> FloatArray:
    from OCP.BRepTools import BRepTools_WireExplorer
    from OCP.TopAbs import TopAbs_REVERSED
    from OCP.TopoDS import TopoDS

    pieces = []
    edges = BRepTools_WireExplorer(wire, face)
    while edges.More():
        edge = TopoDS.Edge(edges.Current())
        points = _edge_points(edge, face, surface, tolerance)
        if edge.Orientation() == TopAbs_REVERSED:
            points = points[::-1]
        if pieces and np.allclose(pieces[-1][-1], points[0], rtol=0, atol=1e-12):
            points = points[1:]
        pieces.append(points)
        edges.Next()
    loop = np.vstack(pieces)
    if len(loop) > 1 and np.allclose(loop[0], loop[-1], rtol=0, atol=1e-12):
        loop = loop[:-1]
    return loop


def _edge_points(edge, face, surface: BSplineSurface, tolerance: float) -> FloatArray:
    """Samples of the edge's pcurve, refined where the polygon strays from it on the surface."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.GeomAbs import GeomAbs_BSplineCurve, GeomAbs_Line

    curve = BRepAdaptor_Curve2d(edge, face)
    a, b = curve.FirstParameter(), curve.LastParameter()

    def uv(ts: FloatArray) -> FloatArray:
        return np.array([curve.Value(float(t)).Coord() for t in ts])

    kind = curve.GetType()
    if kind == GeomAbs_Line:
        return uv(np.array([a, b]))  # straight in (u, v): exact with its two ends
    if kind == GeomAbs_BSplineCurve and curve.Degree() == 1:
        # A polyline in (u, v) (NurbsConvert turns lines into these): exact at its knots.
        knots = curve.BSpline().KnotSequence()
        t = np.array([knots.Value(k) for k in range(knots.Lower(), knots.Upper() + 1)])
        return uv(np.unique(np.clip(np.r_[a, t, b], min(a, b), max(a, b))))
    t = np.linspace(a, b, INITIAL_SAMPLES)
    points = uv(t)
    for _ in range(MAX_ROUNDS):
        mids = 0.5 * (t[:-1] + t[1:])
        on_curve = uv(mids)
        on_chord = 0.5 * (points[:-1] + points[1:])
        gap = np.linalg.norm(surface.point(on_curve[:, 0], on_curve[:, 1])
                             - surface.point(on_chord[:, 0], on_chord[:, 1]), axis=-1)
        split = gap > tolerance
        if not np.any(split):
            break
        t = np.sort(np.concatenate([t, mids[split]]))
        points = uv(t)
    return points


def load_face(path: str, fmt: str, selector: int | str, *, tolerance: float, flip_normal: bool,
              shown: str, source: str, field: str) -> CadFace:
    """Read ``path`` and return the selected face as a trimmed B-spline surface."""
    from OCP.TopAbs import TopAbs_REVERSED

    faces, names = read_faces(path, fmt, shown)
    index = select_face(faces, names, selector, source=source, field=field)
    face = faces[index]
    label = f"face {index}" + (f" ({names[index]!r})" if names[index] else "")
    with _as_input_error(label, shown):
        net, converted = face_net(face)
        surface = BSplineSurface.from_net(net, origin=f"{shown}: {label}")
        outer, holes = face_loops(converted, surface, tolerance)
    # The tool comes from the side the face's normal points to (outward on a
    # solid); a REVERSED face has the opposite normal to its surface.
    reversed_face = face.Orientation() == TopAbs_REVERSED
    if reversed_face != flip_normal:
        surface = surface.reversed_v()
        (v0, v1) = surface.domain[1]
        outer, holes = _mirror_v(outer, v0, v1), [_mirror_v(h, v0, v1) for h in holes]
    outer, holes = _into_domain(outer, surface.domain), [_into_domain(h, surface.domain) for h in holes]
    names_of_loops = [f"{label} outer wire"] + [f"{label} inner wire {k}" for k in range(len(holes))]
    surface.trim_region = Region(outer, holes, domain=surface.domain, source=shown, names=names_of_loops)
    return CadFace(surface, index, names[index], len(faces), reversed_face)


@contextmanager
def _as_input_error(label: str, shown: str):
    """OpenCascade failing on a face of the user's file is bad input, not a csfc bug."""
    try:
        yield
    except InputError as exc:
        raise InputError(f"{label}: {exc.reason}", source=shown, field=exc.field) from None
    except Exception as exc:
        if not type(exc).__module__.startswith("OCP"):
            raise
        raise InputError(f"{label}: OpenCascade cannot convert the face ({type(exc).__name__}: {exc})",
                         source=shown) from None


def _mirror_v(loop: FloatArray, v0: float, v1: float) -> FloatArray:
    return np.column_stack([loop[:, 0], (v0 + v1) - loop[:, 1]])


def _into_domain(loop: FloatArray, domain) -> FloatArray:
    """Clip rounding-size excursions (IGES stores ~10 digits) back into the domain.

    Larger excursions are left alone, so that :class:`Region` reports them.
    """
    (u0, u1), (v0, v1) = domain
    slack = 1e-7 * max(u1 - u0, v1 - v0)
    out = loop.copy()
    for k, (lo, hi) in enumerate(((u0, u1), (v0, v1))):
        near = (out[:, k] < lo) & (out[:, k] > lo - slack) | (out[:, k] > hi) & (out[:, k] < hi + slack)
        out[near, k] = np.clip(out[near, k], lo, hi)
    return out
