"""Kinematic error (the paper's fourth step): joint interpolation versus the straight CL move.

With tool-centre-point control off, the controller moves every joint linearly
between two blocks, so the tool tip follows ``FK(J(t))`` instead of the
straight segment between the CL points. Where that deviation exceeds
``tolerance.kinematic``, the segment gets a new CC point at its parametric
midpoint (on the surface, with its own orientation), recursively, until
every segment is within tolerance (and, given the gouge tolerance, sinks
towards the surface by no more than :data:`SINK_SHARE` of it, :func:`motion_error`)
or the level budget ends - then the report
names the worst segment and the verdict fails the run (exit 3, ``kinematic
error ... mm over the tolerance``): never silently. Near the machine's
singular direction the primary axis is held first (:func:`solve_joints`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.interfaces import Kinematics, OrientationPolicy
from csfc_core.contracts.model import Cutter, MoveKind, Toolpath, air_breaks
from csfc_core.stages.singularity import cone_runs, hold_near_singular, unwinding_half_turns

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
    return motion_error(kin, joints_a, joints_b, samples)[0]


def motion_error(
    kin: Kinematics, joints_a: FloatArray, joints_b: FloatArray, samples: int = 16,
    normals_a: FloatArray | None = None, normals_b: FloatArray | None = None, reach: float = 0.0, tcp: bool = False,
    centre: float = 0.0, bend: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Per segment, the kinematic error (:func:`kinematic_error`) and how far the joint-interpolated
    tool may sink below the straight CL move towards the surface (mm).

    The sink at ``t`` is the tip's offset from its nearest chord point along
    ``-n`` (``n`` the blend of the end normals ``normals_a``, ``normals_b`` at
    that point; where they are not finite, the tool axis at that end: a move
    in the air sinks towards where the tool points), plus ``reach`` times the
    angle of the tool axis from the straight move's axis there (the end axes
    blended linearly, as the verifier sweeps a move): a tool point ``reach``
    from the tip (a flat end's rim) turned by that angle moves by up to that
    much. Without normals the sink is 0. ``centre`` moves the point whose
    path is measured that far up the tool axis from the tip: the centre of a
    ball end (``reach`` 0), whose surface a turn about it does not move, or
    of a bull end's corner circle (``reach`` the circle's radius).

    ``bend`` (1/mm per segment, optional) adds what a sideways slip costs on a
    curved surface: moved by ``e`` along the tangent plane, the tool meets the
    surface ``reach`` from its contact point risen by about ``bend * reach * e``
    (the slope of a surface of curvature ``bend`` there), plus ``bend e^2 / 2``
    under the tip itself. On a concave cylinder of radius 40 mm a flat end r = 3
    slipped 0.19 mm sideways sinks 0.014 mm into the surface, while its tip
    stays on the tangent plane.

    With ``tcp`` the controller moves the tip on the straight segment itself
    (the error is 0) while the rotary axes still turn linearly: only the
    axis's part of the sink remains.
    """
    ja = np.atleast_2d(np.asarray(joints_a, dtype=float))
    jb = np.atleast_2d(np.asarray(joints_b, dtype=float))
    if ja.shape != jb.shape:
        raise ValueError(f"joints_a and joints_b differ in shape: {ja.shape} and {jb.shape}")
    t = np.arange(1, samples + 1) / (samples + 1)
    dist = np.empty(len(ja))
    sink = np.zeros(len(ja))
    chunk = max(1, 200_000 // max(samples, 1))  # bounds the temporary (chunk * samples, 5) arrays
    for s in range(0, len(ja), chunk):
        a, b = ja[s : s + chunk], jb[s : s + chunk]
        pa, ka = kin.forward(a)
        pb, kb = kin.forward(b)
        J = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
        p, k = kin.forward(J.reshape(-1, 5))
        p, k = p.reshape(len(a), samples, 3), k.reshape(len(a), samples, 3)
        if tcp:
            p = pa[:, None, :] + t[None, :, None] * (pb - pa)[:, None, :]
        offset, u = chord_projection(p, pa, pb)
        dist[s : s + chunk] = np.linalg.norm(offset, axis=-1).max(axis=1)
        if normals_a is None or normals_b is None:
            continue
        if centre:
            offset, u = chord_projection(p + centre * k, pa + centre * ka, pb + centre * kb)
        na = np.where(np.isfinite(normals_a[s : s + chunk]), normals_a[s : s + chunk], ka)
        nb = np.where(np.isfinite(normals_b[s : s + chunk]), normals_b[s : s + chunk], kb)
        n = _unit(na[:, None, :] + u[..., None] * (nb - na)[:, None, :])
        normal = np.einsum("isj,isj->is", offset, n)
        down = np.maximum(0.0, -normal)
        if bend is not None:
            b = bend[s : s + chunk, None]
            slip = np.sqrt(np.maximum(np.einsum("isj,isj->is", offset, offset) - normal**2, 0.0))
            down = down + b * slip * (reach + 0.5 * slip)
        # The straight move's axis where its tip is nearest: the end axes blended as the verifier does.
        planned = _unit(ka[:, None, :] + u[..., None] * (kb - ka)[:, None, :])
        turned = np.arccos(np.clip(np.einsum("isj,isj->is", k, planned), -1.0, 1.0))
        sink[s : s + chunk] = (down + reach * turned).max(axis=1)
    return dist, sink


def off_great_circle(k: FloatArray, ka: FloatArray, kb: FloatArray) -> FloatArray:
    """Angle (M, S) of axes ``k`` (M, S, 3) from the great circle through ``ka``, ``kb`` (M, 3)
    (from ``ka`` where the two coincide)."""
    normal = np.cross(ka, kb)
    size = np.linalg.norm(normal, axis=1)
    normal = normal / np.where(size > 1e-12, size, 1.0)[:, None]
    off_plane = np.abs(np.arcsin(np.clip(np.einsum("isj,ij->is", k, normal), -1.0, 1.0)))
    same = np.arccos(np.clip(np.einsum("isj,ij->is", k, ka), -1.0, 1.0))
    return np.where(size[:, None] > 1e-12, off_plane, same)


def chord_distance(p: FloatArray, pa: FloatArray, pb: FloatArray) -> FloatArray:
    """Distance (M, S) of points ``p`` (M, S, 3) from the straight segments ``pa pb`` (M, 3)."""
    return np.linalg.norm(chord_projection(p, pa, pb)[0], axis=-1)


def chord_projection(p: FloatArray, pa: FloatArray, pb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Offsets (M, S, 3) of points ``p`` (M, S, 3) from their nearest points on the segments
    ``pa pb`` (M, 3), and the parameters (M, S) of those points (0 at ``pa``, 1 at ``pb``)."""
    seg = pb - pa
    L2 = np.einsum("ij,ij->i", seg, seg)
    rel = p - pa[:, None, :]
    u = np.einsum("isj,ij->is", rel, seg) / np.where(L2 > 0, L2, 1.0)[:, None]
    u = np.clip(np.where(L2[:, None] > 0, u, 0.0), 0.0, 1.0)
    return rel - u[..., None] * seg[:, None, :], u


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
    # On the surface where both ends are at different CC points; a reorientation about one CC point
    # (both ends at the same point) is split by blending its poses, as the orientation stage made it.
    moved = np.linalg.norm(path.points[b] - path.points[a], axis=1) > 1e-9
    on = np.all(np.isfinite(uv), axis=1) & moved
    floor = None if path.min_lead_rad is None else np.fmax(path.min_lead_rad[a], path.min_lead_rad[b])
    if np.any(on):
        p = orienter.pose(uv[on], feed[on]) if floor is None else orienter.pose(uv[on], feed[on], min_lead=floor[on])
        # Where the tip jumps between the ends (a flat end whose contact crosses its bottom as the
        # lead turns through zero), the surface pose's tip lands near one end and halving never
        # converges: there the new point is the middle of the straight CL move (blended axis), which
        # the CL path already makes, so joint interpolation converges onto it.
        half = 0.5 * np.linalg.norm(path.tips[b[on]] - path.tips[a[on]], axis=1)
        between = np.linalg.norm(p.tips - tips[on], axis=1) <= 0.5 * half + 1e-9
        rows = np.flatnonzero(on)[between]
        points[rows], normals[rows], feed[rows], tips[rows], axes[rows], lead[rows], tilt[rows] = (
            p.points[between], p.normals[between], p.feed[between], p.tips[between], p.axes[between],
            p.lead[between], p.tilt[between],
        )
    return {
        "uv": uv, "points": points, "normals": normals, "feed": feed, "tips": tips,
        "axes": axes, "lead_rad": lead, "tilt_rad": tilt, "kinds": path.kinds[b],
        "cells": np.full(len(seg), -1) if path.cells is None or path.cells.ndim == 1 else np.full((len(seg), path.cells.shape[1]), -1),
        "min_lead_rad": floor,
    }


def _insert_after(path: Toolpath, seg: NDArray[np.int_], rows: dict[str, FloatArray]) -> Toolpath:
    fields = {}
    for name, new in rows.items():
        old = getattr(path, name)
        if old is None or new is None:
            fields[name] = None
            continue
        fields[name] = np.insert(old, seg + 1, new.astype(old.dtype), axis=0)
    return Toolpath(info=dict(path.info), **fields)


def solve_joints(
    path: Toolpath, kin: Kinematics, cutter: Cutter | None = None, chord: float | None = None
) -> tuple[Toolpath, FloatArray, int]:
    """Joints of a CL path: the axes held near the singular direction (:mod:`csfc_core.stages.singularity`;
    a run of the cone ends at an air move), a continuous primary axis unwound in the cone's runs and
    at air moves. A ball end is re-tilted about its centre (it cuts the same sphere), any other
    cutter about its tip. The cone is :func:`singular_cone`. Returns the path with the tips and axes the machine takes, its joints
    and the number of poses whose axis was held."""
    direction = kin.singular_direction()
    cone = math.radians(singular_cone(kin, cutter, chord))
    breaks = air_breaks(path.kinds)
    if direction is None or cone <= 0:
        return path, kin.inverse(path.tips, path.axes, breaks=breaks), 0
    desired = path.axes
    axes, held = hold_near_singular(path.tips, desired, direction, cone, breaks=breaks)
    if not held.any():
        return path, kin.inverse(path.tips, path.axes, breaks=breaks), 0
    primary = _continuous_primary(kin)
    if primary is not None:  # turn further where that unwinds it: measured without the limit of its turns
        joints = _unlimited_turns(kin, lambda: kin.inverse(_pivoted(path.tips, desired, axes, cutter), axes,
                                                           breaks=breaks))
        inside, entry, exit_ = cone_runs(desired, direction, cone, breaks)
        sense = _primary_sense(kin, direction)
        half = unwinding_half_turns(np.radians(joints[:, primary]), entry, exit_, inside, sense, breaks=breaks)
        axes, held = hold_near_singular(path.tips, desired, direction, cone, half_turns=half, breaks=breaks)
    path = replace(path, axes=axes, tips=_pivoted(path.tips, desired, axes, cutter))
    return path, kin.inverse(path.tips, path.axes, breaks=breaks), int(held.sum())


def _is_ball(cutter: Cutter | None) -> bool:
    return cutter is not None and cutter.radius > 0 and cutter.corner_radius >= cutter.radius * (1 - 1e-9)


def _pivoted(tips: FloatArray, desired: FloatArray, axes: FloatArray, cutter: Cutter | None) -> FloatArray:
    """Tips of the poses turned from ``desired`` to ``axes``: about the ball's centre for a ball end
    (``tip + r (desired - axes)``), else about the tip (unchanged)."""
    if not _is_ball(cutter):
        return tips
    return tips + cutter.radius * (desired - axes)


#: Singular cone (deg) of a ball end: re-tilted about its centre it cuts the same sphere, so the
#: cone is not bounded by the chord tolerance; it is kept small because the tool above the ball does
#: move (3 deg moves a point 50 mm up the tool by 2.6 mm), which the verification judges.
BALL_SINGULAR_CONE_DEG = 3.0


def singular_cone(kin: Kinematics, cutter: Cutter | None, chord: float | None) -> float:
    """Half-angle (deg) of the singular cone: the machine's ``singular_cone`` when set; for a ball
    end :data:`BALL_SINGULAR_CONE_DEG` (re-tilted about its centre); else the lean whose change
    moves the cutter's rim by the chord tolerance, ``asin(chord / r)`` (the tip stays, so that bounds
    the gouge of a held pose); 0 without cutter and chord."""
    value = getattr(kin, "singular_cone_deg", None)
    if value is not None:
        return float(value)
    if cutter is None or chord is None or cutter.radius <= 0:
        return 0.0
    chord_cone = math.degrees(math.asin(min(1.0, chord / cutter.radius)))
    return max(chord_cone, BALL_SINGULAR_CONE_DEG) if _is_ball(cutter) else chord_cone


def _continuous_primary(kin: Kinematics) -> int | None:
    """Joint column of the primary rotary axis when it is continuous (no limits), else None."""
    letter = getattr(kin, "primary", None)
    letters = getattr(kin, "letters", None)
    axis = next((r for r in kin.machine.rotary if r.letter == letter), None)
    if letter is None or letters is None or axis is None or axis.limits_deg is not None:
        return None
    return 3 + list(letters).index(letter)


def _unlimited_turns(kin: Kinematics, solve):
    """``solve()`` with the continuous axes' turns unlimited (a first pass, to see the windup); nests
    (the axes are restored to what they were, not to the machine's)."""
    axes = getattr(kin, "_axes", None)
    if axes is None:
        return solve()
    saved = dict(axes)
    try:
        for letter, r in saved.items():
            if r.limits_deg is None and hasattr(r, "turns"):
                axes[letter] = replace(r, turns=1e9)
        return solve()
    finally:
        axes.update(saved)


def _primary_sense(kin: Kinematics, direction: FloatArray) -> float:
    """+1 or -1: how the primary angle turns when the tilt's azimuth about ``direction`` turns."""
    from csfc_core.stages.singularity import _frame

    e1, e2 = _frame(np.asarray(direction, dtype=float))
    az = np.radians([10.0, 20.0])
    tilt = math.radians(10.0)
    K = math.cos(tilt) * direction + math.sin(tilt) * (np.cos(az)[:, None] * e1 + np.sin(az)[:, None] * e2)
    col = _continuous_primary(kin)
    J = kin.inverse(np.zeros((2, 3)), K)
    return 1.0 if J[1, col] > J[0, col] else -1.0


#: Refinement aims at this share of the kinematic tolerance: its measure (``samples`` interior
#: points of a move) under-estimates a move's bulge, and the program the machine runs, read back and
#: measured densely (:mod:`csfc_core.stages.joint_space`), must still be within the tolerance
#: (Example 1's hilbert paths, refined to the full tolerance, ran 0.1010-0.1015 mm against 0.1 mm).
REFINE_SHARE = 0.95


#: Refinement aims at this share of the gouge tolerance for how far the joint-interpolated tool may
#: sink towards the surface (:func:`motion_error`): the poses themselves may gouge up to the rest,
#: :data:`csfc_core.stages.gouge_probe.POSE_SHARE` of it (the orientation's re-tilt stops there),
#: and the motion the machine executes is judged against the whole tolerance
#: (:mod:`csfc_core.stages.verdict`). Example 1 (harmonic CSFC, ``xyzac-trt``): 14,479 points
#: inserted at 0.3, 18,928 at 0.2, against 1,801 for the distance alone.
SINK_SHARE = 0.3


def limit_kinematic_error(
    path: Toolpath, kin: Kinematics, orienter: OrientationPolicy, tolerance: float, *, max_levels: int = 12,
    samples: int = 12, cutter: Cutter | None = None, chord: float | None = None, gouge_tolerance: float | None = None,
    bend: Callable[[Toolpath], FloatArray] | None = None,
) -> tuple[Toolpath, FloatArray, dict[str, Any]]:
    """Insert points until joint interpolation stays within ``tolerance`` (mm) of the straight
    CL moves and, with ``gouge_tolerance``, sinks towards the surface by no more than
    :data:`SINK_SHARE` of it (:func:`motion_error`, measured at the centre of the cutter's corner
    circle, its radius the reach of the axis's turn). ``bend`` gives, per point of a path, the
    surface's concave curvature there (:func:`concave_bend`), so that a sideways slip counts too.

    Returns the refined path, its joints and a report. Machines with TCP
    control interpolate the tip in part coordinates: for them only the tool
    axis's turn between the poses can sink the tool, and points are inserted
    for that alone.
    When ``max_levels`` of halving leave segments over the tolerance, the
    report names the worst (``segments_over_tolerance``, ``worst_segment``)
    and the verdict fails the run (:func:`csfc_core.stages.verdict.kinematic_reason`).
    """
    desired = path  # the CL path as oriented: the hold starts from it at every level
    path, joints, held = solve_joints(desired, kin, cutter, chord)
    report: dict[str, Any] = {"tolerance_mm": tolerance, "tcp": bool(kin.machine.tcp), "points_added": 0}
    if gouge_tolerance is not None:
        report.update(gouge_tolerance_mm=gouge_tolerance, sink_limit_mm=SINK_SHARE * gouge_tolerance)
    tcp = bool(kin.machine.tcp)
    if tcp and gouge_tolerance is None:  # the tip is interpolated in part coordinates: nothing to refine
        report.update(max_error_mm=0.0, segments_over_tolerance=0, levels=0,
                      **_held_report(singular_cone(kin, cutter, chord), held, desired.axes, path))
        return path, joints, report
    # The sink is measured at the corner circle's centre (a ball's centre, a flat end's tip) and the
    # axis's turn moves the circle by up to its radius.
    centre = 0.0 if cutter is None else min(float(cutter.corner_radius), float(cutter.radius))
    reach = 0.0 if cutter is None else float(cutter.radius) - centre
    sink_limit = np.inf if gouge_tolerance is None else SINK_SHARE * gouge_tolerance
    added = 0
    levels = 0
    while True:
        cutting = np.flatnonzero(path.kinds[1:] != MoveKind.RAPID)
        err, sink = np.zeros(len(path) - 1), np.zeros(len(path) - 1)
        normals = (path.normals[cutting], path.normals[cutting + 1]) if gouge_tolerance is not None else (None, None)
        slope = None if bend is None or gouge_tolerance is None else _segment_bend(bend(path), cutting)
        err[cutting], sink[cutting] = motion_error(kin, joints[cutting], joints[cutting + 1], samples, *normals,
                                                  reach=reach, tcp=tcp, centre=centre, bend=slope)
        bad = np.flatnonzero((err > REFINE_SHARE * tolerance) | (sink > sink_limit))
        if len(bad) == 0 or levels >= max_levels:
            break
        desired = _insert_after(desired, bad, _midpoints(desired, bad, orienter))
        path, joints, held = solve_joints(desired, kin, cutter, chord)
        added += len(bad)
        levels += 1
    # Within the tolerances, short of the targets: still a pass.
    bad = bad[(err[bad] > tolerance) | (sink[bad] > (np.inf if gouge_tolerance is None else gouge_tolerance))]
    report.update(
        points_added=added,
        levels=levels,
        max_error_mm=float(err.max(initial=0.0)),
        segments_over_tolerance=int(len(bad)),
        **_held_report(singular_cone(kin, cutter, chord), held, desired.axes, path),
    )
    if gouge_tolerance is not None:
        report["max_sink_mm"] = float(sink.max(initial=0.0))
    if len(bad):
        worst = int(bad[np.argmax(np.maximum(err[bad] - tolerance, sink[bad] - sink_limit))])
        report["worst_segment"] = {
            "index": worst,
            "error_mm": float(err[worst]),
            "sink_mm": float(sink[worst]),
            "uv": [float(x) for x in path.uv[worst]],
            "tip_mm": [float(x) for x in path.tips[worst]],
        }
    return path, joints, report


def _segment_bend(point_bend: FloatArray, cutting: NDArray[np.int64]) -> FloatArray:
    """Per cutting move, the larger bend of its ends (a point in the air, NaN, counts as flat)."""
    ends = np.nan_to_num(np.stack([point_bend[cutting], point_bend[cutting + 1]]), nan=0.0)
    return ends.max(axis=0)


def concave_bend(surface: Surface, path: Toolpath) -> FloatArray:
    """Per point, the largest principal curvature (1/mm) where the surface is concave towards the
    tool in some direction (0 where it is convex both ways, NaN in the air).

    A slip along a convex surface lifts the tool off it, so only a concave direction can make the
    slip sink the tool. The larger magnitude of the two curvatures is taken there (a saddle's
    convex slope counts as well as its concave one).
    """
    out = np.full(len(path), np.nan)
    on = np.all(np.isfinite(path.uv), axis=1)
    if not on.any():
        return out
    u, v = path.uv[on, 0], path.uv[on, 1]
    k1, k2, _, _ = surface.principal_curvatures(u, v)
    side = np.sign(np.einsum("ij,ij->i", surface.normal(u, v), path.normals[on]))  # the tool's side
    k1, k2 = side * k1, side * k2
    out[on] = np.where(np.maximum(k1, k2) > 0, np.maximum(np.abs(k1), np.abs(k2)), 0.0)
    return out


def _held_report(cone: float, held: int, desired: FloatArray, path: Toolpath) -> dict[str, Any]:
    """The singular cone, the poses held in it and the largest change of a tool axis it made (deg)."""
    cos = np.clip(np.einsum("ij,ij->i", desired, path.axes), -1.0, 1.0)
    return {
        "singular_cone_deg": cone,
        "held_poses": held,
        "max_held_axis_change_deg": float(np.degrees(np.arccos(cos)).max(initial=0.0)),
    }
