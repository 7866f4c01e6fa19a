"""Atomic, all-or-nothing, reproducible output files."""

from __future__ import annotations

import numpy as np
import pytest

from csfc_core.output.files import OutputSet, npz_bytes, write_atomic


def test_write_atomic_replaces_only_on_success(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    write_atomic(target, b"good")

    import os

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_atomic(target, b"broken")
    assert target.read_bytes() == b"good"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"], "temporary file left behind"


def test_outputset_rejects_duplicates():
    out = OutputSet()
    out.add("x", b"1")
    with pytest.raises(ValueError):
        out.add("x", b"2")


def test_npz_is_reproducible():
    a = np.arange(12.0).reshape(3, 4)
    assert npz_bytes(U=a, V=a.T) == npz_bytes(V=a.T, U=a)
