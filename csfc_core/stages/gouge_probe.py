"""How deep a tool pose dips into the design surface: the gouge check's measure.

Points on the tool's lower surface (rings of a flat end's disc, the corner
torus or the ball) are measured against the surface along the normal at their
foot point, found by Gauss-Newton steps from a tangent-plane prediction. The
orientation stage re-tilts the poses this finds gouging, and the swept strip
model (:mod:`csfc_core.stages.gouge_free_lead`) predicts those leads with the
very same measure, so that the strip widths the grid is spaced for are the
widths of the poses the program runs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

#: Poses per batch of the gouge check: (batch x tool points) arrays of a few tens of MB.
POSE_CHUNK = 2048
#: Gauss-Newton steps of a foot point from its tangent-plane start.
FOOT_ITERATIONS = 3
#: A pose is taken as gouge-free when the probe finds it within this share of the gouge
#: tolerance. The rest is kept for what the probe does not see and the verification does: the
#: tool between its sampled points and between two poses (Example 1's iso-parametric CSFC,
#: re-tilted to the full tolerance, was measured 5.29 um deep against 5 um), and the machine's
#: joint interpolation, which the kinematics stage bounds to a share of its own
#: (:data:`csfc_core.stages.kinematic_error.SINK_SHARE`): the two shares add up to at most 1.
POSE_SHARE = 0.7


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class GougeProbe:
    """The gouge measure of poses over one surface, for one cutter.

    Parameters
    ----------
    surface : Surface
        The design surface (its normal points to the tool side).
    cutter : Cutter
        The tool: radius and corner radius set its lower surface.
    region : Region, optional
        Only its (u, v) box is sampled; beyond the box the surface is
        continued by its tangent plane at the box's edge.
    """

    def __init__(self, surface: Surface, cutter: Cutter, region: Region | None = None):
        self.surface = surface
        self._samples, self._uv, self._box = _surface_samples(surface, region, spacing=min(cutter.radius / 4.0, 1.0))
        self._tree = cKDTree(self._samples)
        self._pinv = _tangent_inverses(surface, self._uv)
        self._tool_points = self._bottom_points(cutter)

    def depth(self, tips: FloatArray, axes: FloatArray) -> FloatArray:
        """Deepest penetration of the tool's lower surface into the design surface at each pose (mm).

        Points on the tool's bottom (rings of the flat disc, the corner torus or
        the ball) are measured against the surface along the normal at their
        foot point - a thin rim crescent that a point-in-tool test on sparse
        samples would miss is caught this way. Poses are taken
        :data:`POSE_CHUNK` at a time, so memory stays bounded whatever the
        path's length.
        """
        out = np.empty(len(tips))
        for start in range(0, len(tips), POSE_CHUNK):
            part = slice(start, start + POSE_CHUNK)
            out[part] = self._depth_chunk(np.asarray(tips[part], float), np.asarray(axes[part], float))
        return out

    def _depth_chunk(self, tips: FloatArray, axes: FloatArray) -> FloatArray:
        """:meth:`depth` of one chunk of poses.

        The sheet of the surface a pose is measured against is the one of the
        surface sample nearest to its tip (one kd-tree query per pose, so a
        part of the surface that comes back near the tool counts). Each tool
        point starts its foot-point search at that sample's tangent-plane
        prediction ``uv_s + J_s^+ (P - S_s)`` instead of its own nearest
        sample: a 180-fold smaller kd-tree query, and a start within the
        second-order term of the sample's tangent plane.
        """
        e1 = _unit(np.cross(axes, np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])))
        e2 = np.cross(axes, e1)
        rho, z, cos_t, sin_t = self._tool_points
        P = (
            tips[:, None, :]
            + (rho * cos_t)[None, :, None] * e1[:, None, :]
            + (rho * sin_t)[None, :, None] * e2[:, None, :]
            + z[None, :, None] * axes[:, None, :]
        )
        _, nearest = self._tree.query(tips)
        offset = P - self._samples[nearest][:, None, :]
        uv = self._uv[nearest][:, None, :] + np.einsum("nij,nkj->nki", self._pinv[nearest], offset)
        d = self._distance_above(P.reshape(-1, 3), uv.reshape(-1, 2))
        return (-d).reshape(len(tips), -1).max(axis=1)

    def _distance_above(self, P: FloatArray, uv: FloatArray) -> FloatArray:
        """Signed distance of points above the surface, by Gauss-Newton foot points from ``uv``."""
        (u0, v0), (u1, v1) = self._box
        uv = uv.copy()
        for _ in range(FOOT_ITERATIONS):
            dv = self.surface.derivatives(uv[:, 0], uv[:, 1], order=1)
            r = P - dv.S
            E, F, G = (np.einsum("ij,ij->i", a, b) for a, b in ((dv.Su, dv.Su), (dv.Su, dv.Sv), (dv.Sv, dv.Sv)))
            a, b = np.einsum("ij,ij->i", r, dv.Su), np.einsum("ij,ij->i", r, dv.Sv)
            det = E * G - F * F
            uv[:, 0] += (G * a - F * b) / det
            uv[:, 1] += (E * b - F * a) / det
        # Beyond the part's edge the surface is continued by its tangent plane at the edge: a tool
        # that dips below that plane next to the edge would cut the edge itself.
        uv[:, 0] = np.clip(uv[:, 0], u0, u1)
        uv[:, 1] = np.clip(uv[:, 1], v0, v1)
        dv = self.surface.derivatives(uv[:, 0], uv[:, 1], order=1)
        return np.einsum("ij,ij->i", P - dv.S, _unit(np.cross(dv.Su, dv.Sv)))

    @staticmethod
    def _bottom_points(cutter: Cutter) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(rho, z, cos, sin) of points on the tool's lower surface, in the tool frame."""
        r, rc = cutter.radius, min(cutter.corner_radius, cutter.radius)
        flat = r - rc
        # The rim is where a tilted flat end gouges first; inner rings catch bumps under the disc.
        profile = [(flat * f, 0.0) for f in (0.5, 0.85, 1.0) if flat > 0]
        for phi in np.linspace(0.0, np.pi / 2, 6)[1:] if rc > 0 else []:
            profile.append((flat + rc * np.sin(phi), rc * (1 - np.cos(phi))))
        theta = np.linspace(0.0, 2 * np.pi, 61)[:-1]
        rho = np.repeat([p[0] for p in profile], len(theta))
        z = np.repeat([p[1] for p in profile], len(theta))
        t = np.tile(theta, len(profile))
        return rho, z, np.cos(t), np.sin(t)


def _tangent_inverses(surface: Surface, uv: FloatArray) -> FloatArray:
    """Per sample the pseudo-inverse ``(J^T J)^-1 J^T`` (2x3) of ``J = [S_u S_v]``: it maps a 3-D offset
    from the sample to the parameter offset of its projection on the sample's tangent plane."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    E, F, G = (np.einsum("ij,ij->i", a, b) for a, b in ((d.Su, d.Su), (d.Su, d.Sv), (d.Sv, d.Sv)))
    det = E * G - F * F
    det = np.where(np.abs(det) > 0, det, np.inf)  # a degenerate sample predicts no offset
    row_u = (G[:, None] * d.Su - F[:, None] * d.Sv) / det[:, None]
    row_v = (E[:, None] * d.Sv - F[:, None] * d.Su) / det[:, None]
    return np.stack([row_u, row_v], axis=1)


def _surface_samples(surface: Surface, region: Region | None, spacing: float):
    """Points, their (u, v) and the (u, v) box of a grid about ``spacing`` mm apart over the region's box."""
    (u0, u1), (v0, v1) = surface.domain
    if region is not None:
        u0, v0, u1, v1 = region.bounds
    probe_u, probe_v = np.meshgrid(np.linspace(u0, u1, 17), np.linspace(v0, v1, 17), indexing="ij")
    P = surface.point(probe_u, probe_v)
    du = np.linalg.norm(np.diff(P, axis=0), axis=-1).max() * 16
    dv = np.linalg.norm(np.diff(P, axis=1), axis=-1).max() * 16
    nu = int(np.clip(np.ceil(du / spacing), 16, 1500)) + 1
    nv = int(np.clip(np.ceil(dv / spacing), 16, 1500)) + 1
    U, V = np.meshgrid(np.linspace(u0, u1, nu), np.linspace(v0, v1, nv), indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    return surface.point(uv[:, 0], uv[:, 1]), uv, ((u0, v0), (u1, v1))
