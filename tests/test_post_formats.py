"""Every postprocessor: golden files, read-back (dxfgrabber, CLDATA, CSV, Sinumerik, Heidenhain), determinism.

Regenerate the golden files after an intended change with
``CSFC_UPDATE_GOLDEN=1 pytest tests/test_post_formats.py`` and review the diff.
"""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _gcode import parse_gcode, parse_heidenhain, sample_request, sample_toolpath
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import MoveKind
from csfc_core.contracts.registry import Registry
from csfc_machines.plugin import builtin_kinematics
from csfc_post.apt import read_cldata

GOLDEN = Path(__file__).parent / "golden" / "post"
UPDATE = os.environ.get("CSFC_UPDATE_GOLDEN") == "1"
REGISTRY = Registry.from_entry_points()

#: (golden file stem, post, machine, tcp)
GOLDEN_CASES = [
    ("linuxcnc_xyzac", "linuxcnc", "xyzac-trt", None),
    ("linuxcnc_maho600e", "linuxcnc", "maho600e", None),
    ("linuxcnc_head_table_tcp", "linuxcnc", "head-table-bc", True),
    ("fanuc_xyzbc", "fanuc", "xyzbc-trt", None),
    ("fanuc_head_table_tcp", "fanuc", "head-table-bc", True),
    ("heidenhain_xyzac", "heidenhain", "xyzac-trt", None),
    ("heidenhain_head_table_tcp", "heidenhain", "head-table-bc", True),
    ("sinumerik", "sinumerik", "head-table-bc", None),
    ("apt_cl", "apt-cl", "xyzac-trt", None),
    ("csv_xyzac", "csv", "xyzac-trt", None),
    ("dxf_entities", "dxf", "xyzac-trt", None),
]


def write(post: str, machine: str | None = "xyzac-trt", tcp: bool | None = None, **post_options) -> bytes:
    kin = builtin_kinematics(machine, tcp=tcp, tool_length=40.0) if machine else None
    return REGISTRY.load("post", post)().write(sample_request(kin, **post_options))


def dxf_entities(data: bytes) -> bytes:
    """The ENTITIES section: the drawing without ezdxf's version-dependent header and tables."""
    text = data.decode()
    start = text.index("ENTITIES")
    return text[start : text.index("ENDSEC", start)].encode()


def test_all_formats_are_registered():
    assert {"linuxcnc", "fanuc", "heidenhain", "sinumerik", "apt-cl", "dxf", "csv"} <= set(REGISTRY.names("post"))
    for name in REGISTRY.names("post"):
        assert REGISTRY.load("post", name).extension.startswith(".")


@pytest.mark.parametrize("stem, post, machine, tcp", GOLDEN_CASES)
def test_golden_files(stem, post, machine, tcp):
    cls = REGISTRY.load("post", post)
    data = write(post, machine, tcp)
    if post == "dxf":
        data, suffix = dxf_entities(data), ".txt"
    else:
        suffix = cls.extension
    golden = GOLDEN / f"{stem}{suffix}"
    if UPDATE:
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_bytes(data)
    assert golden.exists(), f"missing {golden.name}: run with CSFC_UPDATE_GOLDEN=1 and review it"
    assert data.decode() == golden.read_text(), f"{golden.name} changed: review, then CSFC_UPDATE_GOLDEN=1"
    again = write(post, machine, tcp)
    assert (dxf_entities(again) if post == "dxf" else again) == data  # deterministic


# ------------------------------------------------------------------- DXF
def test_dxf_reads_back_with_dxfgrabber(tmp_path):
    dxfgrabber = pytest.importorskip("dxfgrabber")
    path = sample_toolpath()
    data = write("dxf")
    file = tmp_path / "path.dxf"
    file.write_bytes(data)
    drawing = dxfgrabber.readfile(str(file))
    assert drawing.header["$INSUNITS"] == 4  # millimetres
    polylines = [e for e in drawing.entities if e.dxftype == "POLYLINE"]
    assert {p.layer for p in polylines} == {"FEED", "RAPID"}
    assert all(p.mode == "polyline3d" for p in polylines)
    # Rebuild the point sequence: consecutive polylines share their end points.
    points = [tuple(polylines[0].points[0])]
    layers = []
    for p in polylines:
        assert tuple(p.points[0]) == pytest.approx(points[-1])
        points += [tuple(q) for q in p.points[1:]]
        layers += [p.layer] * (len(p.points) - 1)
    np.testing.assert_allclose(np.array(points), path.tips, atol=1e-9)
    expected = ["RAPID" if k == MoveKind.RAPID else "FEED" for k in path.kinds[1:]]
    assert layers == expected


def test_dxf_is_byte_reproducible_across_processes():
    """Same bytes in this process and in fresh ones with other string-hash seeds (ezdxf iterates sets)."""
    here = write("dxf")
    assert here == write("dxf")
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "from test_post_formats import write; sys.stdout.buffer.write(write('dxf'))"
    )
    for seed in ("1", "5"):  # ezdxf alone orders its CLASSES differently under these two seeds
        env = {**os.environ, "PYTHONHASHSEED": seed}
        other = subprocess.run(
            [sys.executable, "-c", code, str(Path(__file__).parent)], capture_output=True, timeout=120, check=True, env=env
        ).stdout
        assert other == here


# --------------------------------------------------------------- CLDATA
def test_cldata_round_trip():
    path = sample_toolpath()
    text = write("apt-cl", machine=None).decode()
    tips, axes, kinds, feeds = read_cldata(text)
    np.testing.assert_allclose(tips, path.tips, atol=5e-5)
    np.testing.assert_allclose(axes, path.axes, atol=1e-7)
    assert kinds.tolist() == path.kinds.tolist()
    expected = np.where(path.kinds == MoveKind.FEED, 1000.0, 300.0)
    expected[path.kinds == MoveKind.RAPID] = np.nan
    np.testing.assert_array_equal(feeds, expected)
    assert "CUTTER/10.0000, 1.0000, 4.0000, 1.0000, 0.0000, 0.0000, 40.0000" in text
    assert text.splitlines()[-1] == "FINI"


def test_cldata_reader_file_continuations_and_inches(tmp_path):
    file = tmp_path / "other.cl"
    file.write_text(
        "$$ from another CAM system\nUNITS/INCHES\nFROM/0,0,1\nFEDRAT/IPM, 10\n"
        "GOTO/1.0, 2.0, $\n 0.5, 0.0, 0.6, 0.8\nGOTO/2.0, 2.0, 0.5\nRAPID\nGOTO/2,2,2,0,0,1\nFINI\nGOTO/9,9,9\n"
    )
    tips, axes, kinds, feeds = read_cldata(file)
    np.testing.assert_allclose(tips, [[0, 0, 25.4], [25.4, 50.8, 12.7], [50.8, 50.8, 12.7], [50.8, 50.8, 50.8]])
    np.testing.assert_allclose(axes[1], [0.0, 0.6, 0.8])  # tool axes are directions: never scaled
    np.testing.assert_allclose(axes[2], [0.0, 0.6, 0.8])  # a 3-value GOTO keeps the axis
    assert kinds.tolist() == [MoveKind.RAPID, MoveKind.FEED, MoveKind.FEED, MoveKind.RAPID]
    np.testing.assert_allclose(feeds[1:3], [254.0, 254.0])


def test_cldata_reader_errors_name_the_line():
    with pytest.raises(InputError, match=r"CLDATA: line 2: GOTO needs 3 or 6 numbers"):
        read_cldata("UNITS/MM\nGOTO/1,2\nFINI\n")
    with pytest.raises(InputError, match="no GOTO"):
        read_cldata("UNITS/MM\nFINI\n")


# ------------------------------------------------------------------ CSV
def test_csv_has_cl_data_and_joints():
    path = sample_toolpath()
    kin = builtin_kinematics("xyzac-trt")
    rows = list(csv.DictReader(io.StringIO(write("csv").decode())))
    assert len(rows) == len(path)
    tips = np.array([[float(r[c]) for c in "xyz"] for r in rows])
    np.testing.assert_allclose(tips, path.tips, atol=5e-5)
    joints = np.array([[float(r[c]) for c in ("X", "Y", "Z", "A", "C")] for r in rows])
    np.testing.assert_allclose(kin.forward(joints)[1], path.axes, atol=1e-6)
    assert [r["kind"] for r in rows][:3] == ["rapid", "plunge", "feed"] and rows[0]["feed"] == ""


# ----------------------------------------------------- Sinumerik, Heidenhain
def test_sinumerik_orientation_vectors_read_back():
    path = sample_toolpath()
    text = write("sinumerik", machine=None).decode()
    for word in ("TRAORI", "ORIWKS", "TRAFOOF", "T3 D1", "S12000 M3", "M30"):
        assert word in text.splitlines()
    moves = parse_gcode(text)[2 : 2 + len(path)]
    np.testing.assert_allclose([m.vector(("X", "Y", "Z")) for m in moves], path.tips, atol=1e-4)
    np.testing.assert_allclose([m.vector(("A3", "B3", "C3")) for m in moves], path.axes, atol=1e-7)
    # All three components are written together whenever the orientation changes.
    for m in parse_gcode(text):
        assert len({"A3", "B3", "C3"} & m.words) in (0, 3)


@pytest.mark.parametrize("tcp", [False, True])
def test_heidenhain_blocks_read_back(tcp):
    kin = builtin_kinematics("head-table-bc", tcp=tcp, tool_length=40.0)
    path = sample_toolpath()
    text = write("heidenhain", "head-table-bc", tcp).decode()
    lines = text.splitlines()
    assert lines[0] == "0 BEGIN PGM 1234 MM" and lines[-1].endswith("END PGM 1234 MM")
    assert [int(l.split()[0]) for l in lines] == list(range(len(lines)))
    assert "TOOL CALL 3 Z S12000" in text and ("M128" in text) is tcp and ("M129" in text) is tcp
    blocks = parse_heidenhain(text)[2 : 2 + len(path)]  # after the retract and the approach
    xyz = np.array([[b[1][c] for c in "XYZ"] for b in blocks])
    ang = np.array([[b[1][c] for c in kin.letters] for b in blocks])
    t, k = kin.forward(np.column_stack([xyz, ang]))
    np.testing.assert_allclose(xyz if tcp else t, path.tips, atol=1e-3)
    np.testing.assert_allclose(k, path.axes, atol=2e-6)
    assert [b[0] for b in blocks] == [bool(k == MoveKind.RAPID) for k in path.kinds]


# --------------------------------------------------------------- errors
@pytest.mark.parametrize("post", ["linuxcnc", "fanuc", "heidenhain", "sinumerik"])
def test_unreachable_pose_is_an_error_naming_the_point(post):
    from _gcode import toolpath_from, unit_axes

    tips = np.zeros((3, 3))
    axes = unit_axes(np.array([10.0, 100.0, 10.0]), np.zeros(3))  # A would be 100 deg, limits [-90, 90]
    request = sample_request(builtin_kinematics("xyzac-trt"), toolpath_from(tips, axes, [0, 2, 2]))
    with pytest.raises(InputError, match=r"point 1: A = .* outside the A-axis limits \[-90, 90\] deg"):
        REGISTRY.load("post", post)().write(request)


def test_toolpath_without_orientation_is_an_error():
    from dataclasses import replace

    request = sample_request(None, replace(sample_toolpath(), tips=None, axes=None))
    with pytest.raises(InputError, match="no tool tips and axes"):
        REGISTRY.load("post", "linuxcnc")().write(request)
