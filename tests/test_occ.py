"""STEP and IGES faces through OpenCascade: the same NURBS as inline, the hole as a trimming loop.

The CAD files are written in the tests by OpenCascade itself: a bicubic NURBS
face with a hole cut by a cylinder (BRepAlgoAPI_Cut), a planar face and the
side of a cylinder, in one STEP file and in IGES files of both kinds (BRep
faces, entity 510, and trimmed surfaces, entity 144). Tests that need OCP are
marked ``cad`` and skipped without the optional extra.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext
from csfc_core.contracts.job import load_job_text
from csfc_core.drivers.pipeline import run_job
from csfc_core.contracts.registry import default_registry
from csfc_surfaces.bspline import BSplineSurface
from csfc_surfaces.occ import IgesSurfaceLoader, StepSurfaceLoader

HOLE_CENTRE, HOLE_RADIUS = np.array([15.0, 12.0]), 4.0
BOSS_CENTRE, BOSS_RADIUS, BOSS_HEIGHT = np.array([50.0, 0.0]), 5.0, 8.0


def blade_net(decimals: int | None = 6) -> dict:
    """A bicubic NURBS over [0, 1] x [0, 2], by default rounded to 6 decimals so
    that IGES (10 significant digits) stores exactly the doubles of the inline net."""
    rng = np.random.default_rng(7)
    n_u, n_v = 6, 5
    P = np.zeros((n_u, n_v, 3))
    for i in range(n_u):
        for j in range(n_v):
            P[i, j] = [30 * i / (n_u - 1) + rng.uniform(-1, 1), 24 * j / (n_v - 1) + rng.uniform(-1, 1),
                       3 * np.sin(0.9 * i + 0.5 * j)]
    return {"degree": [3, 3], "knots_u": [0, 0, 0, 0, 0.4, 0.7, 1, 1, 1, 1], "knots_v": [0, 0, 0, 0, 1.2, 2, 2, 2, 2],
            "control_points": _rounded(P, decimals), "weights": _rounded(rng.uniform(0.8, 1.3, (n_u, n_v)), decimals)}


def _rounded(x: np.ndarray, decimals: int | None) -> list:
    return (x if decimals is None else np.round(x, decimals)).tolist()


def write_cad_files(folder: Path, net: dict) -> None:
    """part.step, part.igs (BRep faces) and part144.igs (trimmed surfaces) with three faces."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCylinder
    from OCP.collections import Array1_double, Array1_int, Array2_double, Array2_gp_Pnt
    from OCP.Geom import Geom_BSplineSurface
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pln, gp_Pnt
    from OCP.IGESControl import IGESControl_Writer
    from OCP.Message import Message, Message_Gravity
    from OCP.STEPConstruct import STEPConstruct
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.TCollection import TCollection_HAsciiString
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS, TopoDS_Compound

    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)
    P, W = np.asarray(net["control_points"]), np.asarray(net["weights"])
    n_u, n_v = W.shape
    poles, weights = Array2_gp_Pnt(1, n_u, 1, n_v), Array2_double(1, n_u, 1, n_v)
    for i in range(n_u):
        for j in range(n_v):
            poles.SetValue(i + 1, j + 1, gp_Pnt(*P[i, j]))
            weights.SetValue(i + 1, j + 1, float(W[i, j]))

    def knots(t):
        values, counts = np.unique(t, return_counts=True)
        k, m = Array1_double(1, len(values)), Array1_int(1, len(values))
        for n, (x, c) in enumerate(zip(values, counts)):
            k.SetValue(n + 1, float(x))
            m.SetValue(n + 1, int(c))
        return k, m

    (ku, mu), (kv, mv) = knots(net["knots_u"]), knots(net["knots_v"])
    surface = Geom_BSplineSurface(poles, weights, ku, kv, mu, mv, *net["degree"])
    face = BRepBuilderAPI_MakeFace(surface, 1e-7).Face()
    drill = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(*HOLE_CENTRE, -30), gp_Dir(0, 0, 1)), HOLE_RADIUS, 60).Shape()
    blade = TopoDS.Face(TopExp_Explorer(BRepAlgoAPI_Cut(face, drill).Shape(), TopAbs_FACE).Current())
    floor = BRepBuilderAPI_MakeFace(gp_Pln(gp_Pnt(0, 0, -5), gp_Dir(0, 0, 1)), 0, 10, 0, 10).Face()
    boss_solid = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(*BOSS_CENTRE, 0), gp_Dir(0, 0, 1)), BOSS_RADIUS,
                                          BOSS_HEIGHT).Shape()
    boss = TopoDS.Face(TopExp_Explorer(boss_solid, TopAbs_FACE).Current())  # the lateral face
    compound, builder = TopoDS_Compound(), BRep_Builder()
    builder.MakeCompound(compound)
    for f in (floor, blade, boss):
        builder.Add(compound, f)
    step = STEPControl_Writer()
    step.Transfer(compound, STEPControl_AsIs)
    finder = step.WS().TransferWriter().FinderProcess()
    for f, name in ((blade, "blade"), (floor, "floor"), (boss, "boss")):
        STEPConstruct.FindEntity_s(finder, f).SetName(TCollection_HAsciiString(name))
    step.Write(str(folder / "part.step"))
    for mode, name in ((1, "part.igs"), (0, "part144.igs")):
        iges = IGESControl_Writer("MM", mode)
        iges.AddShape(compound)
        iges.ComputeModel()
        iges.Write(str(folder / name))
    label_iges_faces(folder / "part.igs", ["FLOOR", "BLADE", "BOSS"])


def label_iges_faces(path: Path, labels: list[str]) -> None:
    """Write entity labels (directory entry field 18, columns 57-64) on the face entities (510),
    as CAD systems do; OpenCascade's writer leaves them blank."""
    lines = path.read_text().split("\n")
    faces = [k + 1 for k, line in enumerate(lines) if line[72:73] == "D" and line[:8].strip() == "510"
             and int(line[73:80]) % 2 == 1]
    for k, label in zip(faces, labels):
        lines[k] = lines[k][:56] + label.rjust(8) + lines[k][64:]
    path.write_text("\n".join(lines))


@pytest.fixture(scope="module")
def cad(tmp_path_factory):
    pytest.importorskip("OCP")
    folder = tmp_path_factory.mktemp("cad")
    net = blade_net()
    write_cad_files(folder, net)
    (folder / "blade.json").write_text(json.dumps(net))
    return folder, net


def load(loader, folder: Path, **options):
    return loader().load(options, LoadContext(source="job.toml", base_dir=folder))


FILES = [(StepSurfaceLoader, "part.step", "blade"), (IgesSurfaceLoader, "part.igs", "BLADE"),
         (IgesSurfaceLoader, "part144.igs", 1)]


# ---------------------------------------------------------------- evaluation
@pytest.mark.cad
@pytest.mark.parametrize("loader, name, face", FILES)
def test_cad_face_evaluates_like_the_inline_nurbs(cad, loader, name, face):
    folder, net = cad
    s = load(loader, folder, file=name, face=face)
    inline = BSplineSurface(**net)
    assert s.degree == (3, 3) and s.is_rational and s.domain == inline.domain
    u, v = np.meshgrid(np.linspace(0, 1, 31), np.linspace(0, 2, 29), indexing="ij")
    a, b = s.derivatives(u, v), inline.derivatives(u, v)
    for x, y in zip((a.S, a.Su, a.Sv, a.Suu, a.Suv, a.Svv), (b.S, b.Su, b.Sv, b.Suu, b.Suv, b.Svv)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-8)


@pytest.mark.cad
def test_step_keeps_full_double_nets_to_1e8(cad, tmp_path):
    """STEP stores reals with enough digits for arbitrary doubles (IGES, with 10, does not)."""
    net = blade_net(decimals=None)
    write_cad_files(tmp_path, net)
    s, inline = load(StepSurfaceLoader, tmp_path, file="part.step", face="blade"), BSplineSurface(**net)
    u, v = np.meshgrid(np.linspace(0, 1, 31), np.linspace(0, 2, 29), indexing="ij")
    a, b = s.derivatives(u, v), inline.derivatives(u, v)
    for x, y in zip((a.S, a.Su, a.Sv, a.Suu, a.Suv, a.Svv), (b.S, b.Su, b.Sv, b.Suu, b.Suv, b.Svv)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-8)


# ------------------------------------------------------------- trimming loops
def circle_preimage(surface, start_uv: np.ndarray, centre, radius, count: int = 2000) -> np.ndarray:
    """Points (u, v) whose image lies on the drill's circle, by Newton on (x, y) = c + r (cos t, sin t)."""
    theta = np.linspace(0, 2 * np.pi, count, endpoint=False)
    target = centre + radius * np.column_stack([np.cos(theta), np.sin(theta)])
    image = surface.point(start_uv[:, 0], start_uv[:, 1])[:, :2] - centre
    uv = start_uv[np.argmin(np.abs(np.angle(np.exp(1j * (theta[:, None] - np.arctan2(image[:, 1], image[:, 0]))))),
                            axis=1)]
    for _ in range(30):
        d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
        r = d.S[:, :2] - target
        J = np.stack([d.Su[:, :2], d.Sv[:, :2]], axis=-1)
        uv = uv - np.linalg.solve(J, r[..., None])[..., 0]
    assert np.abs(surface.point(uv[:, 0], uv[:, 1])[:, :2] - target).max() < 1e-10
    return uv


@pytest.mark.cad
@pytest.mark.parametrize("loader, name, face", FILES)
@pytest.mark.parametrize("trim_tolerance", [1e-3, 1e-5])
def test_trimming_loops_reproduce_the_hole(cad, loader, name, face, trim_tolerance):
    folder, _ = cad
    s = load(loader, folder, file=name, face=face, trim_tolerance=trim_tolerance)
    region = s.trim_region
    assert len(region.holes) == 1
    hole = region.holes[0]
    # Every sample of the trimming loop lies on the drilled cylinder (the boolean's pcurve accuracy).
    on_hole = np.hypot(*(s.point(hole[:, 0], hole[:, 1])[:, :2] - HOLE_CENTRE).T)
    np.testing.assert_allclose(on_hole, HOLE_RADIUS, atol=1e-6)
    # The polygon matches the exact preimage of the circle within the sampling error: chords
    # within trim_tolerance (mm) of a circle of radius r lose at most (4/3) tolerance / r of its
    # area, and |Su|, |Sv| > 8 mm here turn the tolerance into < tolerance / 8 in (u, v).
    exact = Polygon(circle_preimage(s, hole, HOLE_CENTRE, HOLE_RADIUS))
    hole_area = Polygon(hole).area
    assert hole_area == pytest.approx(exact.area, rel=2 * trim_tolerance / HOLE_RADIUS)
    assert shapely.hausdorff_distance(Polygon(hole).exterior, exact.exterior) < trim_tolerance / 4 + 1e-7
    (u0, u1), (v0, v1) = s.domain
    assert region.area == pytest.approx((u1 - u0) * (v1 - v0) - hole_area, rel=1e-12)
    assert not region.contains(*exact.centroid.coords[0]) and region.contains(0.05, 0.05)


@pytest.mark.cad
def test_other_surface_types_are_converted_with_their_loops(cad):
    folder, _ = cad
    floor = load(StepSurfaceLoader, folder, file="part.step", face="floor")
    assert floor.degree == (1, 1) and floor.trim_region.area == pytest.approx(100.0, rel=1e-12)
    u, v = np.random.default_rng(0).uniform(0, 10, (2, 50))
    np.testing.assert_allclose(floor.point(u, v), np.column_stack([u, v, np.full(50, -5.0)]), atol=1e-12)
    np.testing.assert_allclose(floor.normal(u, v), [[0, 0, 1]] * 50, atol=1e-12)
    boss = load(StepSurfaceLoader, folder, file="part.step", face="boss")
    (u0, u1), (v0, v1) = boss.domain
    U, V = np.meshgrid(np.linspace(u0, u1, 60), np.linspace(v0, v1, 7), indexing="ij")
    S = boss.point(U, V)
    d = S[..., :2] - BOSS_CENTRE
    np.testing.assert_allclose(np.hypot(d[..., 0], d[..., 1]), BOSS_RADIUS, rtol=1e-12)
    assert S[..., 2].min() == pytest.approx(0.0, abs=1e-12) and S[..., 2].max() == pytest.approx(BOSS_HEIGHT)
    # The outward normal of the solid's side is the tool side: the boss is convex.
    k1, k2, _, _ = boss.principal_curvatures(U, V)
    np.testing.assert_allclose(k2, -1.0 / BOSS_RADIUS, rtol=1e-9)
    assert boss.trim_region.area == pytest.approx((u1 - u0) * (v1 - v0), rel=1e-9)
    flipped = load(StepSurfaceLoader, folder, file="part.step", face="boss", flip_normal=True)
    assert float(flipped.principal_curvatures(U[3, 3], V[3, 3])[0]) == pytest.approx(1.0 / BOSS_RADIUS, rel=1e-9)


@pytest.mark.cad
def test_faces_of_a_solid_take_the_outward_normal(tmp_path):
    """Half of a box's faces are REVERSED (their plane's normal points inwards): the tool side
    is the outward normal all the same, and the mirrored trimming loops still cover each face."""
    pytest.importorskip("OCP")
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    size = np.array([40.0, 30.0, 20.0])
    writer = STEPControl_Writer()
    writer.Transfer(BRepPrimAPI_MakeBox(*size).Shape(), STEPControl_AsIs)
    writer.Write(str(tmp_path / "box.step"))
    reversed_faces = 0
    for index in range(6):
        face = load(StepSurfaceLoader, tmp_path, file="box.step", face=index)
        reversed_faces += face.cad_face["reversed_face"]
        region = face.trim_region
        u, v = region.polygon.representative_point().coords[0]
        point, normal = face.point(u, v), face.normal(u, v)
        outward = np.where(np.isclose(point, 0), -1.0, np.where(np.isclose(point, size), 1.0, 0.0))
        np.testing.assert_allclose(normal, outward, atol=1e-12)
        sides = np.sort(size[outward == 0])
        assert region.area == pytest.approx(sides[0] * sides[1], rel=1e-12)  # planes are parametrised by length
    assert reversed_faces == 3


@pytest.mark.cad
def test_face_selection_and_errors(cad):
    folder, _ = cad
    blade = load(StepSurfaceLoader, folder, file="part.step", face="blade")
    by_index = load(StepSurfaceLoader, folder, file="part.step", face=blade.cad_face["face"])
    assert by_index.cad_face == blade.cad_face and blade.cad_face["faces_in_file"] == 3
    cases = [
        (dict(file="part.step", face=3),
         "job.toml: surface.face: face index 3 out of range: the file has 3 faces (0..2)"),
        (dict(file="part.step", face="blad"),
         "job.toml: surface.face: no face named 'blad' in the file (named faces: 'blade', 'boss', 'floor'); "
         "or give the face index 0..2"),
        (dict(file="nothere.step"), "job.toml: surface.file: file not found: nothere.step"),
    ]
    for options, message in cases:
        with pytest.raises(InputError) as err:
            load(StepSurfaceLoader, folder, **options)
        assert str(err.value) == message
    with pytest.raises(InputError, match=r"^blade.json: not a readable STEP file \(OpenCascade's reader: Ret"):
        load(StepSurfaceLoader, folder, file="blade.json")
    with pytest.raises(InputError, match=r"its faces have no names"):
        load(IgesSurfaceLoader, folder, file="part144.igs", face="BLADE")


# ----------------------------------------------------------------- tool path
@pytest.mark.cad
def test_step_face_and_inline_nurbs_give_the_same_tool_path(cad):
    folder, net = cad
    registry = default_registry()
    rest = """
        [grid]
        generator = "iso-parametric"
        direction = "v"
        [path]
        strategy = "zigzag"
        [cutter]
        kind = "ball"
        radius = 3.0
        [tolerance]
        scallop = 0.2
    """.replace("        ", "")
    step_job = load_job_text('[surface]\nkind = "step"\nfile = "part.step"\nface = "blade"\n' + rest,
                             source="step.toml", base_dir=folder, registry=registry)
    a = run_job(step_job, registry, until="path", plots=False)
    region = a.setup.region  # the trimming loops: no [region] in the job
    assert len(region.holes) == 1

    def toml(x) -> str:
        return json.dumps(np.asarray(x).tolist())

    inline = ('[surface]\nkind = "bspline"\n' + "".join(f"{k} = {json.dumps(v)}\n" for k, v in net.items())
              + f"[region]\nouter = {toml(region.outer)}\nholes = [{toml(region.holes[0])}]\n" + rest)
    b = run_job(load_job_text(inline, source="inline.toml", base_dir=folder, registry=registry), registry,
                until="path", plots=False)
    assert a.path.points.shape == b.path.points.shape and len(a.path.points) > 100
    np.testing.assert_allclose(a.path.points, b.path.points, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(a.path.kinds, b.path.kinds)
    # No CC point of the path is inside the drilled hole.
    feed = np.isfinite(a.path.uv[:, 0])
    xy = a.path.points[feed, :2]
    assert np.hypot(*(xy - HOLE_CENTRE).T).min() > HOLE_RADIUS - 1e-6


# -------------------------------------------------------- without the extra
def test_missing_extra_gives_a_one_line_error(tmp_path, monkeypatch):
    (tmp_path / "part.step").write_text("ISO-10303-21;\n")
    monkeypatch.setitem(sys.modules, "OCP", None)  # what an install without the extra looks like
    for loader, kind in ((StepSurfaceLoader, "step"), (IgesSurfaceLoader, "iges")):
        with pytest.raises(InputError) as err:
            load(loader, tmp_path, file="part.step")
        assert str(err.value) == f"job.toml: surface.kind: '{kind}' needs the optional extra: pip install 'csfc[cad]'"
