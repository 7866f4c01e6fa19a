"""Writing results: all-or-nothing, atomically, byte-for-byte reproducibly.

A run collects its files in an :class:`OutputSet` and commits them only once
every stage has succeeded, so a failed run leaves no partial files. Each file
is written to a temporary file in the same folder and renamed over the
target, so a good file is never replaced by a broken one.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def json_bytes(obj: Any) -> bytes:
    """Deterministic, human-readable JSON (sorted keys, numpy types converted)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return o.as_posix()
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    return (json.dumps(obj, indent=2, sort_keys=True, default=default, allow_nan=True) + "\n").encode()


def npz_bytes(**arrays: np.ndarray) -> bytes:
    """A compressed ``.npz`` archive with fixed member timestamps (reproducible)."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


#: One binary STL triangle: normal, three vertices (little-endian float32), attribute word.
_STL_TRIANGLE = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


def stl_bytes(vertices: np.ndarray, triangles: np.ndarray, header: str = "") -> bytes:
    """A binary STL of the triangles ``vertices[triangles]`` (units as given: csfc writes mm).

    Each facet's normal is the unit ``(b - a) x (c - a)`` of its vertices ``a, b,
    c`` (zero for a degenerate triangle), so counter-clockwise triangles seen
    from outside get outward normals. ``header`` fills the 80-byte header
    (ASCII, padded with spaces; it must not start with ``solid``, which marks
    an ASCII STL). The same input gives the same bytes.

    Examples
    --------
    >>> data = stl_bytes(np.eye(3), np.array([[0, 1, 2]]), "demo")
    >>> len(data), int.from_bytes(data[80:84], "little")
    (134, 1)
    """
    if header.lower().startswith("solid"):
        raise ValueError("a binary STL header must not start with 'solid'")
    corners = np.asarray(vertices, float)[np.asarray(triangles, np.int64).reshape(-1, 3)]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    records = np.zeros(len(corners), _STL_TRIANGLE)
    records["normal"], records["vertices"] = normal, corners
    head = header.encode("ascii", "replace")[:80].ljust(80, b" ")
    return head + np.uint32(len(records)).astype("<u4").tobytes() + records.tobytes()


def check_writable(folder: Path) -> None:
    """Refuse, before any work, an output folder that cannot be made or written.

    Nothing is created: the nearest existing ancestor must be a writable folder
    (and ``folder`` itself, if it exists, a folder). :meth:`OutputSet.commit`
    still reports what only writing can find (a full disk).
    """
    from csfc_core.contracts.errors import InputError

    folder = Path(folder)
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        reason = "File exists" if probe == folder else "Not a directory"
        raise InputError(f"cannot write the results into this folder: {reason}", source=str(folder))
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise InputError("cannot write the results into this folder: Permission denied", source=str(folder))


class OutputSet:
    """Files of one run, held in memory until :meth:`commit`.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = OutputSet()
    >>> out.add("a.txt", b"hello")
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> [p.name for p in out.commit(d)]
    ['a.txt']
    """

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}

    def add(self, name: str, data: bytes | str) -> None:
        if isinstance(data, str):
            data = data.encode()
        if name in self.files:
            raise ValueError(f"output {name!r} written twice")
        self.files[name] = data

    def replace(self, name: str, data: bytes | str) -> None:
        """Add ``name``, or replace it (a picture redrawn by a later stage)."""
        self.files.pop(name, None)
        self.add(name, data)

    def add_json(self, name: str, obj: Any) -> None:
        self.add(name, json_bytes(obj))

    def __contains__(self, name: str) -> bool:
        return name in self.files

    def commit(self, folder: Path) -> list[Path]:
        """Write every file into ``folder`` (created if needed); return the paths.

        A folder that cannot be made or written is an :class:`InputError` naming it.
        """
        from csfc_core.contracts.errors import InputError

        folder = Path(folder)
        written = []
        try:
            for name in sorted(self.files):
                path = folder / name
                write_atomic(path, self.files[name])
                written.append(path)
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise InputError(f"cannot write the results into this folder: {reason}", source=str(folder)) from None
        return written
