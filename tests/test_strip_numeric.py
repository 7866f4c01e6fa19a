"""Independent brute-force check of the strip widths in 3-D.

Nothing here uses the cutter code except the analytic widths being checked
(and, separately, ``tool_pose``): the tool solid is sampled densely in its own
coordinates (axis +z, tip at the origin), rotated by ``Rz(om) Ry(lam)``
written out here, and lowered onto a surface section (a plane, or a circular
trough or ridge extruded along the feed x) so that its lowest point touches the
section at the origin, where the normal is +z. Sweeping it along the feed
sweeps its points' projections onto the (y, z) plane. The scallop is measured
along the section's normals: on a plane per vertical line, on a circle per ray
from its centre (the material left between the surface and the nearest tool
point on that ray). Going outwards from the contact point, the strip edge is
the first line or ray where it exceeds h or that the tool does not reach; its
arc length on the section is compared with the analytic half-widths to 1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from csfc_core.contracts.model import Cutter
from csfc_cutters.ball import BallCutter
from csfc_cutters.bull import BullCutter
from csfc_cutters.flat import FlatCutter

H = 0.1
BIN = 0.001  # mm across the feed (arc length on curved sections)


def rotation(lam, om):
    c, s = math.cos(lam), math.sin(lam)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    c, s = math.cos(om), math.sin(om)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry


def tool_points(kind, radius, corner=0.0, shank=2.0, n=1_500_000, seed=1):
    """Random points on the boundary of the tool solid near its end (tool
    coordinates). Random rather than on a parameter grid, so that no ring of
    samples lines up with the bins across the feed."""
    rng = np.random.default_rng(seed)
    parts = []

    def disc(rho_max, count):
        rho = rho_max * np.sqrt(rng.random(count))
        a = rng.uniform(0.0, 2 * np.pi, count)
        return np.stack([rho * np.cos(a), rho * np.sin(a), 0 * rho], -1)

    if kind == "flat":
        parts.append(disc(radius, n))  # the bottom face, rim included below
        ring, z0 = radius, 0.0
    else:
        ring = radius - corner  # circle of corner centres, at height `corner`
        a = rng.uniform(0.0, 2 * np.pi, n)
        b = rng.uniform(0.0, np.pi / 2, n)  # from straight down to the equator
        rad = ring + corner * np.sin(b)
        parts.append(np.stack([rad * np.cos(a), rad * np.sin(a), corner - corner * np.cos(b)], -1))
        if ring > 0:
            parts.append(disc(ring, n // 3))
        ring, z0 = radius, corner
    a = rng.uniform(0.0, 2 * np.pi, n // 3)
    rim = np.stack([ring * np.cos(a), ring * np.sin(a), 0 * a + z0], -1)  # the edge itself
    count = n // 3 if shank else 0
    z = rng.uniform(z0, z0 + shank, count)
    a = rng.uniform(0.0, 2 * np.pi, count)
    parts += [rim, np.stack([ring * np.cos(a), ring * np.sin(a), z], -1)]  # and the shank
    parts.append(np.zeros((1, 3)))  # the tip: the ball's pole, the centre of a flat bottom
    return np.concatenate(parts)


def brute_force(kind, radius, corner, lam, om, surface, Rs, h, shank=2.0):
    pts = tool_points(kind, radius, corner, shank) @ rotation(lam, om).T
    lowest = pts[np.argmin(pts[:, 2])]
    pts = pts - lowest  # touch the section at the origin
    tip = -lowest  # the tool's origin (its tip) after the move
    y, z = pts[:, 1], pts[:, 2]
    if surface == "plane":
        # Normals are vertical: per line y = const, the lowest tool point.
        position, height, scale = y, z, 1.0
    else:
        # Normals are rays from the centre (0, Rs) above or (0, -Rs) below:
        # per ray (polar angle), the material between the circle and the tool.
        sign = 1.0 if surface == "concave" else -1.0
        position = np.arctan2(y, sign * (sign * Rs - z))  # angle from the ray through the origin
        dist = np.hypot(y, z - sign * Rs)
        height = sign * (Rs - dist)  # >= 0 outside the material, h at the tolerance
        scale = Rs
    step = BIN / scale
    edges = np.arange(position.min() - step, position.max() + 2 * step, step)
    k = np.digitize(position, edges) - 1
    gap = np.full(len(edges) - 1, np.inf)
    np.minimum.at(gap, k, height)  # nearest tool point along each line or ray
    centre = 0.5 * (edges[:-1] + edges[1:])
    covered = np.isfinite(gap)
    assert np.all(gap[covered] >= -1e-3)  # gouge-free pose: the tool never cuts into the surface
    start = np.argmin(np.abs(centre))
    widths = []
    for direction in (1, -1):
        j = start
        while covered[j + direction] and gap[j + direction] <= h:
            j += direction
        nxt = j + direction
        if covered[nxt]:  # the scallop reaches h between j and nxt
            t = (h - gap[j]) / (gap[nxt] - gap[j])
            edge = centre[j] + t * (centre[nxt] - centre[j])
        else:  # the tool does not reach beyond j
            edge = centre[j] + 0.5 * direction * step
        widths.append(abs(edge) * scale)
    return widths[0], widths[1], tip  # left (+y), right (-y)


CASES = [
    # cutter, radius, corner, lead, tilt, section, section radius, scallop
    ("flat", 3.0, 0.0, 10.0, 0.0, "plane", None, H),
    ("flat", 3.0, 0.0, 10.0, 20.0, "plane", None, H),
    ("flat", 3.0, 0.0, 1.0, 0.0, "plane", None, H),
    ("flat", 3.0, 0.0, 15.0, -10.0, "concave", 15.0, H),
    ("flat", 3.0, 0.0, 5.0, 10.0, "convex", 10.0, H),
    # The rays from the centre stop meeting the bottom before the edge. (The
    # shank, leaning far to this side, would cut further: the model leaves
    # flank cutting out, which only underestimates the strip.)
    ("flat-bottom", 3.0, 0.0, 55.0, 68.0, "convex", 1.0, 0.5),
    ("ball", 3.0, 3.0, 0.0, 0.0, "plane", None, H),
    ("ball", 3.0, 3.0, 10.0, 20.0, "concave", 20.0, H),
    ("ball", 3.0, 3.0, 5.0, 0.0, "convex", 5.0, H),
    ("ball", 3.0, 3.0, 0.0, 0.0, "concave", 5.0, H),
    ("ball", 3.0, 3.0, 0.0, 0.0, "convex", 2.0, 3.0),  # the cusp is beyond the ball's tangent point
    ("bull", 3.0, 1.0, 5.0, 0.0, "plane", None, H),
    ("bull", 3.0, 1.0, 10.0, 15.0, "concave", 25.0, H),
    ("bull", 3.0, 1.0, 3.0, -20.0, "convex", 8.0, H),
    ("bull", 3.0, 1.0, 20.0, 30.0, "convex", 3.0, 0.3),
]


def model(kind, radius, corner):
    if kind == "flat":
        return FlatCutter(Cutter("flat", radius))
    if kind == "ball":
        return BallCutter(Cutter("ball", radius, radius))
    return BullCutter(Cutter("bull", radius, corner))


@pytest.mark.parametrize("case", CASES, ids=[f"{c[0]}-{c[3]:g}-{c[4]:g}-{c[5]}-{c[7]:g}" for c in CASES])
def test_widths_match_brute_force_in_3d(case):
    kind, radius, corner, lead, tilt, surface, Rs, h = case
    shank = 0.0 if kind.endswith("-bottom") else 2.0
    kind = kind.removesuffix("-bottom")
    lam, om = math.radians(lead), math.radians(tilt)
    kappa = 0.0 if surface == "plane" else (1 / Rs if surface == "concave" else -1 / Rs)
    cutter = model(kind, radius, corner)
    wl, wr = (float(w) for w in cutter.strip_halfwidths(kappa, h, lam, om))
    bl, br, tip = brute_force(kind, radius, corner, lam, om, surface, Rs, h, shank)
    assert wl == pytest.approx(bl, rel=0.01)
    assert wr == pytest.approx(br, rel=0.01)
    # The tool pose agrees with where the brute force put the tool (frame: x feed, z normal).
    if not (kind != "ball" and lead == 0.0):  # a flat bottom has no unique lowest point
        tip_model, axis = cutter.tool_pose(np.zeros(3), [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], lam, om)
        np.testing.assert_allclose(tip_model, tip, atol=0.01)
        np.testing.assert_allclose(axis, rotation(lam, om)[:, 2], atol=1e-12)
