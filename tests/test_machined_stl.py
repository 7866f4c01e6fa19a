"""``[output] stl``: the virtually machined surface as a binary STL, read back by a reader of
the format written here (struct), checked against closed forms and the verifier's heights."""

from __future__ import annotations

import struct
import types

import numpy as np
import pytest

from _jobs import BUMP_JOB
from _verify_surfaces import Cylinder, Plane, passes, region_box, toolpath
from csfc_core import hookimpl
from csfc_core.contracts.errors import NotAvailableError
from csfc_core.contracts.interfaces import Verifier, VerifyRequest
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.model import Cutter, MoveKind
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import Registry, default_registry
from csfc_core.drivers.pipeline import run_job
from csfc_core.output.files import stl_bytes
from csfc_verify.verifier import NBufferVerifier

BALL = Cutter("ball", 3.0, 3.0)
#: Ball-end passes along x, 2 mm apart, the tip on z = 0, beyond the region at both ends.
PASS_Y = np.arange(-3.0, 34.0, 2.0)


def read_stl(data: bytes) -> tuple[bytes, np.ndarray, np.ndarray, list[int]]:
    """Header, facet normals (m, 3), triangles (m, 3, 3) and attribute words of a binary STL."""
    (count,) = struct.unpack_from("<I", data, 80)
    assert len(data) == 84 + 50 * count, "a binary STL is 84 bytes plus 50 per triangle"
    records = list(struct.iter_unpack("<12fH", data[84:]))
    normals = np.array([r[0:3] for r in records], float).reshape(-1, 3)
    triangles = np.array([r[3:12] for r in records], float).reshape(-1, 3, 3)
    return data[:80], normals, triangles, [r[12] for r in records]


def machine_plane(region: Region) -> tuple[NBufferVerifier, bytes]:
    verifier = NBufferVerifier()
    verifier.verify(VerifyRequest(Plane(30.0, 30.0), region, BALL, passes(PASS_Y, -5.0, 35.0), 0.1, {"spacing": 0.5}))
    return verifier, stl_bytes(*verifier.machined_mesh(), "plane")


def xy_area(triangles: np.ndarray) -> float:
    a, b, c = triangles[:, 0, :2], triangles[:, 1, :2], triangles[:, 2, :2]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    return float(0.5 * np.abs(cross).sum())


# ------------------------------------------------------------------ format
def test_facet_normals_follow_the_winding():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    data = stl_bytes(square, np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 1, 1]]), "square")
    header, normals, triangles, attributes = read_stl(data)
    assert header == b"square".ljust(80)
    assert normals.tolist() == [[0, 0, 1], [0, 0, 1], [0, 0, -1], [0, 0, 0]]  # the last one is degenerate
    assert triangles[2].tolist() == [[0, 0, 0], [1, 1, 0], [1, 0, 0]] and attributes == [0, 0, 0, 0]
    with pytest.raises(ValueError, match="solid"):
        stl_bytes(square, np.array([[0, 1, 2]]), "solid part")  # an ASCII STL's first word


# ------------------------------------------------------ closed forms: plane
def test_plane_heights_are_the_ball_sections_and_the_verifiers():
    """On z = 0 the ball tip on the plane leaves 3 - sqrt(9 - d^2) at a distance d from the
    nearest pass; every vertex has that height and is one of the verifier's machined points."""
    verifier, data = machine_plane(region_box(5.0, 25.0, 5.0, 25.0))
    _, normals, triangles, _ = read_stl(data)
    assert len(triangles) == 2 * 39 * 39  # 40 x 40 samples at 0.5 mm: 39 x 39 cells of two triangles
    corners = triangles.reshape(-1, 3)
    d = np.min(np.abs(corners[:, 1:2] - PASS_Y[None, :]), axis=1)
    assert corners[:, 2] == pytest.approx(3.0 - np.sqrt(9.0 - d * d), abs=1e-5)
    last = verifier.last
    expected = (last.samples.points + last.remaining[:, None] * last.samples.normals).astype("<f4")
    assert {tuple(p) for p in corners.astype("<f4")} == {tuple(p) for p in expected}
    assert np.all(normals[:, 2] > 0.9)  # away from the material: up, tilted at most by the scallop flanks
    assert xy_area(triangles) == pytest.approx(19.5 * 19.5)  # the hull of the sample centres


def test_uncut_samples_are_drawn_at_the_uncut_height():
    """Passes only up to y = 11: beyond the ball's reach (y > 14) no tool came within 4 h."""
    verifier = NBufferVerifier()
    path = passes(PASS_Y[PASS_Y <= 11.0], -5.0, 35.0)
    verifier.verify(VerifyRequest(Plane(30.0, 30.0), region_box(5.0, 25.0, 5.0, 25.0), BALL, path, 0.1, {"spacing": 0.5}))
    corners = read_stl(stl_bytes(*verifier.machined_mesh()))[2].reshape(-1, 3)
    far = corners[:, 1] > 14.0
    assert far.any() and corners[far, 2] == pytest.approx(0.4, abs=1e-6)
    assert verifier.last.report["uncut_height_mm"] == pytest.approx(0.4)


def test_holes_stay_open():
    """A 10 x 10 mm hole takes out 20 x 20 samples: the 21 x 21 cells touching them lose their
    two triangles, except the hole's four corner cells, which keep one (3 corners used)."""
    hole = [[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]]
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[hole])
    _, _, triangles, _ = read_stl(machine_plane(region)[1])
    assert len(triangles) == 2 * (39 * 39 - 21 * 21) + 4
    # The mesh's hole runs through the samples next to it (9.75 and 20.25), corners cut by 1/8 mm^2.
    assert xy_area(triangles) == pytest.approx(19.5**2 - (10.5**2 - 4 * 0.125))
    centre = triangles.mean(axis=1)
    inside = (centre[:, 0] > 10) & (centre[:, 0] < 20) & (centre[:, 1] > 10) & (centre[:, 1] < 20)
    assert not inside.any()


def test_a_slot_narrower_than_the_samples_stays_open():
    """A 0.3 mm slot between two sample columns (14.75 and 15.25) holds no sample, but the
    triangles across it are dropped: the mesh loses the 0.5 mm column along its 14 mm length."""
    slot = [[14.85, 8.0], [15.15, 8.0], [15.15, 22.0], [14.85, 22.0]]
    region = Region([[5.0, 5.0], [25.0, 5.0], [25.0, 25.0], [5.0, 25.0]], holes=[slot])
    _, _, triangles, _ = read_stl(machine_plane(region)[1])
    assert xy_area(triangles) == pytest.approx(19.5**2 - 0.5 * 14.0)
    centre = triangles.mean(axis=1)
    assert not ((np.abs(centre[:, 0] - 15.0) < 0.15) & (centre[:, 1] > 8) & (centre[:, 1] < 22)).any()


# ------------------------------------------------------- normals on curves
@pytest.mark.parametrize("convex", [True, False], ids=["convex", "concave"])
def test_normals_point_to_the_tool_side_of_a_cylinder(convex):
    """Outside of a cylinder (tool side away from the axis) and inside of a trough (towards it)."""
    surface = Cylinder(10.0, convex=convex, length=30.0, arc=14.0)
    tips, axes, kinds = [], [], []
    for k, v in enumerate(np.arange(-6.4, 6.5, 1.6)):
        for j, x in enumerate((-5.0, 35.0) if k % 2 == 0 else (35.0, -5.0)):
            tips.append(surface.point(x, v))
            axes.append(surface.normal(x, v))
            kinds.append(MoveKind.RAPID if k == j == 0 else MoveKind.FEED)
    verifier = NBufferVerifier()
    verifier.verify(VerifyRequest(surface, region_box(5.0, 25.0, -3.0, 3.0), BALL,
                                  toolpath(np.array(tips), np.array(axes), np.array(kinds)), 0.1, {}))
    _, normals, triangles, _ = read_stl(stl_bytes(*verifier.machined_mesh()))
    centre = triangles.mean(axis=1)
    radial = centre * np.array([0.0, 1.0, 1.0])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    outward = radial if convex else -radial
    assert len(normals) > 1000 and np.all(np.einsum("ij,ij->i", normals, outward) > 0.9)


# --------------------------------------------------------------- in a run
def bump_run(tmp_path, stl: bool, registry=None, extra: str = ""):
    text = BUMP_JOB + extra + f"\n[output]\nstl = {'true' if stl else 'false'}\n"
    registry = registry or default_registry()
    job = load_job_text(text, source="bump.toml", base_dir=tmp_path, registry=registry, name="bump")
    return run_job(job, registry, plots=False)


def test_a_run_writes_it_the_same_every_time(tmp_path):
    first, second = bump_run(tmp_path, True), bump_run(tmp_path, True)
    data = first.outputs.files["machined.stl"]
    assert data == second.outputs.files["machined.stl"]
    header, normals, triangles, _ = read_stl(data)
    report = first.report["verification"]
    nu, nv = report["sample_grid"]  # the whole domain: every sample used
    assert report["samples"] == nu * nv and len(triangles) == 2 * (nu - 1) * (nv - 1)
    assert report["machined_stl"] == {"file": "machined.stl", "triangles": len(triangles)}
    assert len({tuple(p) for p in triangles.reshape(-1, 3)}) == nu * nv
    assert header.startswith(b"csfc ") and b"bump" in header
    assert np.all(normals[:, 2] > 0)  # a bump machined from above: every facet faces up
    # The machined surface lies within the verifier's scallop and gouge of the design surface
    # z = 1.5 exp(-((x/20 - 0.5)^2 + (y/20 - 0.4)^2) / 0.1) (heights along z, a gentle bump).
    x, y, z = triangles.reshape(-1, 3).T
    design = 1.5 * np.exp(-((x / 20 - 0.5) ** 2 + (y / 20 - 0.4) ** 2) / 0.1)
    assert np.all(z - design <= report["max_scallop_mm"] * 1.01 + 1e-6)
    assert np.all(z - design >= -report["max_gouge_mm"] * 1.5 - 1e-6)


def test_csfc_verify_writes_it_beside_verify_json(tmp_path, cli):
    job = tmp_path / "bump.toml"
    job.write_text(BUMP_JOB + '\n[output]\nstl = true\n')
    assert cli("run", job, "--out", tmp_path / "run", "--no-verify").code == 0
    assert not (tmp_path / "run" / "machined.stl").exists()  # only runs that verify write it
    result = cli("verify", job, tmp_path / "run" / "toolpath.cl", "--out", tmp_path / "check")
    assert result.code == 0, result
    triangles = read_stl((tmp_path / "check" / "machined.stl").read_bytes())[2]
    assert len(triangles) > 1000


def test_off_by_default(tmp_path):
    run = bump_run(tmp_path, False)
    assert "machined.stl" not in run.outputs.files and "machined_stl" not in run.report["verification"]


class _NoMesh(Verifier):
    """A verifier that measures but keeps no machined surface."""

    name = "no-mesh"
    description = "Measures nothing worth meshing."

    def verify(self, request):  # pragma: no cover - must not be reached
        raise AssertionError("the missing mesh is refused before machining")


def test_a_verifier_without_a_mesh_is_refused_before_machining(tmp_path):
    module = types.ModuleType("no_mesh_plugin")
    module.csfc_register_verifiers = hookimpl(lambda registry: registry.add(_NoMesh))
    registry = Registry.from_entry_points(extra=[("no-mesh", module, "no-mesh")])
    with pytest.raises(NotAvailableError) as caught:
        bump_run(tmp_path, True, registry, extra='\n[verify]\nverifier = "no-mesh"\njoint_space = false\n')
    assert str(caught.value) == "bump.toml: output.stl: the no-mesh verifier does not model the machined surface"
