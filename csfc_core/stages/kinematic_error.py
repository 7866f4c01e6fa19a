"""Kinematic error (the paper's fourth step): joint interpolation versus the straight CL move.

With tool-centre-point control off, the controller moves every joint linearly
between two blocks, so the tool tip follows ``FK(J(t))`` instead of the
straight segment between the CL points. Where that deviation exceeds
``tolerance.kinematic``, the segment gets a new CC point at its parametric
midpoint (on the surface, with its own orientation), recursively, until
every segment is within tolerance or the level budget ends - then the report
says how many segments still exceed it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.interfaces import Kinematics, OrientationPolicy
from csfc_core.contracts.model import MoveKind, Toolpath

FloatArray = NDArray[np.float64]


def kinematic_error(kin: Kinematics, joints_a: FloatArray, joints_b: FloatArray, samples: int = 16) -> FloatArray:
    """Largest distance of the joint-interpolated tool tip from the straight CL segment.

    The controller (TCP off) moves the joints linearly from ``joints_a[k]`` to
    ``joints_b[k]``; the tip then follows ``FK(J(t))``. This returns, per
    segment, ``max_t dist(FK(J(t)), [FK(J_a), FK(J_b)])`` over ``samples``
    interior values of ``t`` (docs/algorithms.md#kinematic-error-and-point-insertion), in mm.

    Parameters
    ----------
    kin : Kinematics
        Any kinematics with a vectorised ``forward``.
    joints_a, joints_b : array (N, 5)
        Segment start and end joints (mm, degrees), e.g. ``J[:-1]`` and ``J[1:]``.
    samples : int
        Interior samples per segment; the sagitta of a smooth arc is found to
        about ``(1 / (samples + 1))^2`` relative accuracy.
    """
    ja = np.atleast_2d(np.asarray(joints_a, dtype=float))
    jb = np.atleast_2d(np.asarray(joints_b, dtype=float))
    if ja.shape != jb.shape:
        raise ValueError(f"joints_a and joints_b differ in shape: {ja.shape} and {jb.shape}")
    t = np.arange(1, samples + 1) / (samples + 1)
    out = np.empty(len(ja))
    chunk = max(1, 200_000 // max(samples, 1))  # bounds the temporary (chunk * samples, 5) arrays
    for s in range(0, len(ja), chunk):
        a, b = ja[s : s + chunk], jb[s : s + chunk]
        pa, _ = kin.forward(a)
        pb, _ = kin.forward(b)
        J = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
        p, _ = kin.forward(J.reshape(-1, 5))
        p = p.reshape(len(a), samples, 3)
        seg = pb - pa
        L2 = np.einsum("ij,ij->i", seg, seg)
        rel = p - pa[:, None, :]
        u = np.einsum("isj,ij->is", rel, seg) / np.where(L2 > 0, L2, 1.0)[:, None]
        u = np.clip(np.where(L2[:, None] > 0, u, 0.0), 0.0, 1.0)
        dist = np.linalg.norm(rel - u[..., None] * seg[:, None, :], axis=-1)
        out[s : s + chunk] = dist.max(axis=1)
    return out


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _midpoints(path: Toolpath, seg: NDArray[np.int_], orienter: OrientationPolicy) -> dict[str, FloatArray]:
    """New rows between points ``seg`` and ``seg + 1``: on the surface where both ends are."""
    a, b = seg, seg + 1
    uv = 0.5 * (path.uv[a] + path.uv[b])
    feed = _unit(path.feed[a] + path.feed[b])
    points = 0.5 * (path.points[a] + path.points[b])
    normals = _unit(path.normals[a] + path.normals[b])
    tips = 0.5 * (path.tips[a] + path.tips[b])
    axes = _unit(path.axes[a] + path.axes[b])
    lead = 0.5 * (path.lead_rad[a] + path.lead_rad[b])
    tilt = 0.5 * (path.tilt_rad[a] + path.tilt_rad[b])
    on = np.all(np.isfinite(uv), axis=1)
    if np.any(on):
        p = orienter.pose(uv[on], feed[on])
        points[on], normals[on], feed[on], tips[on], axes[on], lead[on], tilt[on] = (
            p.points, p.normals, p.feed, p.tips, p.axes, p.lead, p.tilt
        )
    return {
        "uv": uv, "points": points, "normals": normals, "feed": feed, "tips": tips,
        "axes": axes, "lead_rad": lead, "tilt_rad": tilt, "kinds": path.kinds[b],
        "cells": np.full(len(seg), -1) if path.cells is None or path.cells.ndim == 1 else np.full((len(seg), path.cells.shape[1]), -1),
    }


def _insert_after(path: Toolpath, seg: NDArray[np.int_], rows: dict[str, FloatArray]) -> Toolpath:
    fields = {}
    for name, new in rows.items():
        old = getattr(path, name)
        if old is None:
            fields[name] = None
            continue
        fields[name] = np.insert(old, seg + 1, new.astype(old.dtype), axis=0)
    return Toolpath(info=dict(path.info), **fields)


def limit_kinematic_error(
    path: Toolpath, kin: Kinematics, orienter: OrientationPolicy, tolerance: float, *, max_levels: int = 10, samples: int = 12
) -> tuple[Toolpath, FloatArray, dict[str, Any]]:
    """Insert points until joint interpolation stays within ``tolerance`` (mm).

    Returns the refined path, its joints and a report. Machines with TCP
    control interpolate in part coordinates, so nothing is inserted for them.
    """
    joints = kin.inverse(path.tips, path.axes)
    report: dict[str, Any] = {"tolerance_mm": tolerance, "tcp": bool(kin.machine.tcp), "points_added": 0}
    if kin.machine.tcp:
        report.update(max_error_mm=0.0, segments_over_tolerance=0, levels=0)
        return path, joints, report
    added = 0
    levels = 0
    while True:
        cutting = path.kinds[1:] != MoveKind.RAPID
        err = np.zeros(len(path) - 1)
        err[cutting] = kinematic_error(kin, joints[:-1][cutting], joints[1:][cutting], samples)
        bad = np.flatnonzero(err > tolerance)
        if len(bad) == 0 or levels >= max_levels:
            break
        path = _insert_after(path, bad, _midpoints(path, bad, orienter))
        joints = kin.inverse(path.tips, path.axes)
        added += len(bad)
        levels += 1
    report.update(
        points_added=added,
        levels=levels,
        max_error_mm=float(err.max(initial=0.0)),
        segments_over_tolerance=int(len(bad)),
    )
    if len(bad):
        worst = int(bad[np.argmax(err[bad])])
        report["worst_segment"] = {"index": worst, "error_mm": float(err[worst]), "uv": path.uv[worst].tolist()}
    return path, joints, report
