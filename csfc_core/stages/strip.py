"""The machining strip of one surface, cutter and scallop tolerance (paper §2.4-2.5).

:class:`ScallopStrip` answers, at cutter-contact points ``S(u, v)`` and feed
directions, the questions every grid and path is judged by: how the tool
leans (:meth:`ScallopStrip.orientation`), how wide a strip one pass machines
(:meth:`ScallopStrip.width`), which feed gives the widest strip
(:meth:`ScallopStrip.best_direction`) and how far apart two neighbouring tracks
may be (:meth:`ScallopStrip.spacing_limit`, the paper's ``T(n, m)``).

The physics is the cutter plugin's (:class:`~csfc_core.contracts.interfaces.CutterModel`);
this module supplies the surface side: the local frame (``x_l`` = feed
projected onto the tangent plane, ``z_l`` = normal, ``y_l = z_l x x_l``), the
signed normal curvature across the feed (in ``y_l``; positive = concave) and
the largest concave principal curvature ``k_max = max(k1, 0)`` that sets the
gouge-free inclination ``lam_min = cutter.min_lead(k_max)`` (``asin(r k_max)``
for a flat end). The lead is ``max(lead0, lam_min)`` unless it is fixed; the
swept model raises it, per feed direction, where the tool's heel needs more
(:mod:`csfc_core.stages.gouge_free_lead`). Widths are arc lengths on the surface, as the cutter plugins define them.
Large batches are split into chunks run on ``CSFC_THREADS`` threads
(:mod:`csfc_core.stages.batches`); a surface that cannot be evaluated from
several threads at once sets ``thread_safe = False``.

Examples
--------
A plane and a flat-end cutter of radius 3 mm at 5 degrees lead: the strip is
``2 r sqrt(1 - s^2)`` with ``s = 1 - h / (r sin lam)``.

>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> from csfc_core.contracts.model import Cutter
>>> from csfc_core.contracts.registry import default_registry
>>> FlatCutter = default_registry().load("cutter", "flat")
>>> class Plane(Surface):
...     domain = ((0.0, 100.0), (0.0, 100.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         o, l = np.zeros_like(u), np.ones_like(u)
...         S = np.stack([u, v, o], -1)
...         Z = np.stack([o, o, o], -1)
...         return Derivatives(S, np.stack([l, o, o], -1), np.stack([o, l, o], -1), Z, Z, Z)
>>> strip = ScallopStrip(Plane(), FlatCutter(Cutter("flat", 3.0)), 0.1, lead_deg=5.0)
>>> round(float(strip.width(50.0, 50.0, [1.0, 0.0, 0.0])), 3)
4.719
>>> feed, w = strip.best_direction(50.0, 50.0)
>>> round(float(w), 3)
4.719
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import LocalGeometry, Surface

from .batches import in_chunks as _in_chunks
from .footprint import edge_offset, footprint_outline, footprint_reach, footprint_trail

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.interfaces import CutterModel

FloatArray = NDArray[np.float64]

#: Golden-section iterations refining the sampled best feed angle (bracket x 0.618^n).
GOLDEN_ITERATIONS = 16
_GOLD = (math.sqrt(5.0) - 1.0) / 2.0
#: Points per work item of a large batch, and the batch size worth threading.
#: numpy releases the GIL in its loops, so threads use every core. A surface
#: whose evaluation is not thread-safe sets ``thread_safe = False``.
CHUNK_POINTS = 32768
BEST_CHUNK = 2048


def _at_least(lead: FloatArray, min_lead: float) -> FloatArray:
    """``lead`` raised to ``min_lead`` where it is below; NaN (no gouge-free pose) stays NaN."""
    return np.where(lead < min_lead, min_lead, lead) if min_lead > 0 else lead


def _unit(a: FloatArray) -> FloatArray:
    length = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(length > 1e-300, length, np.nan)


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...i,...i->...", a, b)


def principal_curvatures(g: LocalGeometry) -> tuple[FloatArray, FloatArray]:
    """``(k1, k2) = H +- sqrt(H^2 - K)`` (1/mm), ``k1 >= k2``; positive where the surface is concave."""
    det_i = g.E * g.G - g.F * g.F
    H = (g.E * g.N - 2 * g.F * g.M + g.G * g.L) / (2 * det_i)
    K = (g.L * g.N - g.M * g.M) / det_i
    root = np.sqrt(np.maximum(H * H - K, 0.0))
    return H + root, H - root


def largest_curvature(g: LocalGeometry) -> FloatArray:
    """The larger principal curvature ``k1 = H + sqrt(H^2 - K)`` (1/mm)."""
    return principal_curvatures(g)[0]


class ScallopStrip:
    """Scallop-driven machining strip for one surface, cutter and tolerance.

    Widths are NaN where no gouge-free pose exists; stages that plan or
    orient tool paths call :meth:`check_gouge_free` on their points, which
    turns that into an error naming the place and a tool radius that fits.

    Parameters
    ----------
    surface : Surface
        The part surface; its normal points to the tool side.
    cutter : CutterModel
        The cutter physics (flat, ball, bull or a third-party plugin).
    scallop : float
        Largest allowed scallop height ``h`` (mm), > 0.
    lead_deg : float
        Default inclination ``lam0`` in degrees, in [0, 90). The paper
        recommends a small non-zero lead; the job default is 1 degree.
    tilt_deg : float
        Tilt ``om`` about the normal in degrees, in (-90, 90); default 0,
        which gives the widest flat-end strip.
    fixed_lead : bool
        Use ``lam0`` everywhere instead of ``max(lam0, lam_min)``. Where that
        gouges, widths are NaN and :meth:`check_gouge_free` raises.
    swept : bool
        Narrow :meth:`spacing_limit` where the tool swept along a straight pass
        over the true surface cuts a narrower strip than the local model
        (:class:`~csfc_core.stages.swept_strip.SweptCorrection`), and raise
        the lead where the whole tool needs more than the local rule's to
        clear the surface (:class:`~csfc_core.stages.gouge_free_lead.GougeFreeLead`).
        Off by default here; jobs turn it on (``[tolerance] strip = "swept"``).
    gouge_tolerance : float
        How deep (mm) the tool may dip into the surface (the job's
        ``[orientation] gouge_tolerance``); used by the swept model's lead.
    source : str, optional
        The job file named in error messages.
    """

    def __init__(
        self,
        surface: Surface,
        cutter: "CutterModel",
        scallop: float,
        lead_deg: float = 1.0,
        tilt_deg: float = 0.0,
        fixed_lead: bool = False,
        swept: bool = False,
        *,
        gouge_tolerance: float = 0.005,
        source: str | None = None,
    ):
        if not (math.isfinite(scallop) and scallop > 0):
            raise InputError(f"must be > 0, got {scallop:g}", source=source, field="tolerance.scallop")
        if not (0.0 <= lead_deg < 90.0):
            raise InputError(f"must be in [0, 90) degrees, got {lead_deg:g}", source=source, field="orientation.lead")
        if not (-90.0 < tilt_deg < 90.0):
            raise InputError(f"must be in (-90, 90) degrees, got {tilt_deg:g}", source=source, field="orientation.tilt")
        self.surface = surface
        self.cutter = cutter
        self.scallop = float(scallop)
        self.lead0_rad = math.radians(lead_deg)
        self.tilt_rad = math.radians(tilt_deg)
        self.fixed_lead = bool(fixed_lead)
        self.swept = bool(swept)
        self.gouge_tolerance = float(gouge_tolerance)
        self._correction = None
        self._lead_field = None
        self._lattice = None
        self.source = source
        self._threads = bool(getattr(surface, "thread_safe", True))

    def __repr__(self) -> str:
        return (
            f"ScallopStrip({type(self.cutter).__name__}(r={self.cutter.cutter.radius:g}), h={self.scallop:g}, "
            f"lead={math.degrees(self.lead0_rad):g} deg{' fixed' if self.fixed_lead else ''}, "
            f"tilt={math.degrees(self.tilt_rad):g} deg)"
        )

    # ------------------------------------------------------------ geometry
    def geometry(self, u: ArrayLike, v: ArrayLike) -> LocalGeometry:
        """Derivatives, normal and fundamental forms at (u, v) (one evaluation)."""
        return self.surface.fundamental_forms(u, v)

    def local_lead(self, g: LocalGeometry, *, for_strip: bool = True) -> FloatArray:
        """The local rule's lead ``max(lam0, lam_min)`` (``lam0`` if fixed) at each point. With
        ``for_strip`` a fixed lead that would gouge gives NaN, so no width is ever computed for
        a gouging pose."""
        k = largest_curvature(g)
        lam_min = self.cutter.min_lead(np.maximum(k, 0.0))
        if not self.fixed_lead:
            return np.maximum(self.lead0_rad, lam_min)  # NaN where no lead avoids gouging
        ok = np.isfinite(k)
        if for_strip:
            ok &= lam_min <= self.lead0_rad + 1e-12
        return np.where(ok, self.lead0_rad, np.nan)

    def _lead_from(self, g: LocalGeometry, u: ArrayLike, v: ArrayLike, feed: FloatArray | None = None, *,
                   for_strip: bool = True, sense: bool = False) -> FloatArray:
        """The lead at each point: the local rule's, raised where the swept model found that the
        tool's heel needs more (:class:`~csfc_core.stages.gouge_free_lead.GougeFreeLead`) for
        the feed ``feed`` (3-D vectors) run in its own sense (``sense``) or in either (a width
        for the grid, whose tracks may run either way); for every feed where ``feed`` is None."""
        lead = self.local_lead(g, for_strip=for_strip)
        field = self._lead_field
        if field is None:
            return lead
        if feed is None:
            heel = field(u, v)
        else:
            theta = self._feed_angle(g, feed)
            heel = field(u, v, theta)
            if not sense:
                heel = np.maximum(heel, field(u, v, theta + np.pi))
        return np.where(np.isfinite(lead), np.maximum(lead, heel), lead)

    @staticmethod
    def _feed_angle(g: LocalGeometry, feed: FloatArray) -> FloatArray:
        """Feed angle (rad) from ``e_u = Su / |Su|`` towards ``e_v = n x e_u``."""
        e_u = _unit(g.d.Su)
        return np.arctan2(_dot(feed, np.cross(g.n, e_u)), _dot(feed, e_u))

    def _ensure_lead_field(self) -> None:
        """Measure the whole tool's gouge-free lead once, before any width or pose uses it
        (outside the chunked batches: they must not start batches of their own)."""
        if self.swept and not self.fixed_lead and self._lead_field is None:
            from csfc_core.stages.gouge_free_lead import GougeFreeLead

            self._lead_field = GougeFreeLead(self, self.lattice(), self.gouge_tolerance)

    def lattice(self):
        """The swept model's lattice (:func:`~csfc_core.stages.swept_strip.correction_lattice`), made once."""
        if self._lattice is None:
            from csfc_core.stages.swept_strip import correction_lattice

            self._lattice = correction_lattice(self)
        return self._lattice

    def _halfwidths_from(self, g: LocalGeometry, feed: FloatArray, lead: FloatArray):
        x = feed - _dot(feed, g.n)[..., None] * g.n
        y = np.cross(g.n, _unit(x))
        kappa = g.normal_curvature_3d(y)
        return self.cutter.strip_halfwidths(kappa, self.scallop, lead, np.full_like(lead, self.tilt_rad))

    @staticmethod
    def _broadcast(u: ArrayLike, v: ArrayLike, vec: ArrayLike):
        vec = np.asarray(vec, dtype=float)
        u, v, _ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), vec[..., 0])
        return u, v, np.broadcast_to(vec, u.shape + (3,))

    # ----------------------------------------------------------- orientation
    def min_lead(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Gouge-free inclination ``lam_min`` (rad) at (u, v); NaN where none exists."""
        g = self.geometry(u, v)
        return self.cutter.min_lead(np.maximum(largest_curvature(g), 0.0))

    def orientation(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(lead, tilt) in radians: ``lead = max(lam0, lam_min)`` (``lam0`` if fixed).

        The local rule's lead does not depend on the feed (``k_max`` is the
        largest curvature over all directions); the swept model's heel lead
        does, and is taken for ``feed`` in its own sense.
        """
        u, v, _ = self._broadcast(u, v, feed)
        self._ensure_lead_field()
        lead = self._lead_from(self.geometry(u, v), u, v, feed, for_strip=False, sense=True)
        return lead, np.full_like(lead, self.tilt_rad)

    def pose(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(tips, axes, lead, tilt): the CL points and unit tool axes for CC points and feeds."""
        u, v, feed = self._broadcast(u, v, feed)
        self._ensure_lead_field()
        g = self.geometry(u, v)
        lead = self._lead_from(g, u, v, feed, for_strip=False, sense=True)
        tilt = np.full_like(lead, self.tilt_rad)
        tips, axes = self.cutter.tool_pose(g.d.S, g.n, feed, lead, tilt)
        return tips, axes, lead, tilt

    def gouge_free_radius(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Largest cutter radius that fits the surface at (u, v): ``1 / k_max`` (inf if convex)."""
        k = largest_curvature(self.geometry(u, v))
        with np.errstate(divide="ignore"):
            return np.where(k > 0, 1.0 / np.where(k > 0, k, 1.0), np.inf)

    def check_gouge_free(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Raise :class:`InputError` where the cutter must gouge; else return the leads (rad).

        Gouging is unavoidable where the concave radius is not larger than the
        cutter's (``cutter.min_lead`` is NaN), and with ``fixed_lead`` wherever
        ``lam0 < lam_min``. The message names the first such (u, v), how many
        points are affected, and a tool radius that would fit.
        """
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        g = self.geometry(u, v)
        k = largest_curvature(g)
        known = np.isfinite(k)
        lam_min = self.cutter.min_lead(np.maximum(k, 0.0))
        radius = self.cutter.cutter.radius
        impossible = known & np.isnan(lam_min)
        if impossible.any():
            where = np.flatnonzero(impossible.ravel())
            worst = where[np.argmax(k.ravel()[where])]
            first = where[0]
            raise InputError(
                f"the cutter gouges at (u, v) = ({u.ravel()[first]:.6g}, {v.ravel()[first]:.6g}) whatever its "
                f"inclination: the surface is concave there with radius {1.0 / k.ravel()[first]:.4g} mm, not larger "
                f"than the cutter radius {radius:g} mm ({where.size} of {u.size} points; tightest radius "
                f"{1.0 / k.ravel()[worst]:.4g} mm at ({u.ravel()[worst]:.6g}, {v.ravel()[worst]:.6g})); use a tool "
                f"radius below {1.0 / k.ravel()[worst]:.4g} mm",
                source=self.source,
                field="cutter.radius",
            )
        if self.fixed_lead:
            short = known & (lam_min > self.lead0_rad + 1e-12)
            if short.any():
                where = np.flatnonzero(short.ravel())
                first = where[0]
                need = np.degrees(np.nanmax(lam_min.ravel()[where]))
                raise InputError(
                    f"the fixed lead of {math.degrees(self.lead0_rad):g} degrees gouges at (u, v) = "
                    f"({u.ravel()[first]:.6g}, {v.ravel()[first]:.6g}), which needs "
                    f"{math.degrees(lam_min.ravel()[first]):.3g} degrees ({where.size} of {u.size} points, up to "
                    f"{need:.3g} degrees); set fixed_lead = false, a lead of at least {need:.3g} degrees, or use a "
                    f"smaller tool",
                    source=self.source,
                    field="orientation.lead",
                )
        self._ensure_lead_field()
        return self._lead_from(g, u, v, for_strip=False)

    # ----------------------------------------------------------------- widths
    def halfwidths(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Left (+y_l) and right strip widths (mm) for 3-D feed vectors."""
        u, v, feed = self._broadcast(u, v, feed)
        self._ensure_lead_field()
        shape = u.shape
        wl, wr = _in_chunks(
            self._halfwidths_flat, u.size, CHUNK_POINTS, u.ravel(), v.ravel(), feed.reshape(-1, 3), threads=self._threads
        )
        return wl.reshape(shape), wr.reshape(shape)

    def _halfwidths_flat(self, u: FloatArray, v: FloatArray, feed: FloatArray) -> tuple[FloatArray, FloatArray]:
        g = self.geometry(u, v)
        return self._halfwidths_from(g, feed, self._lead_from(g, u, v, feed))

    def width(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike) -> FloatArray:
        """Total strip width ``w = w_l + w_r`` (mm); ``feed`` (..., 3) is projected
        onto the tangent plane (a feed along the normal gives NaN)."""
        wl, wr = self.halfwidths(u, v, feed)
        return wl + wr

    def width_uv(self, u: ArrayLike, v: ArrayLike, du: ArrayLike, dv: ArrayLike, min_lead: float = 0.0) -> FloatArray:
        """:meth:`width` for the feed ``du Su + dv Sv`` given in parameter space, the tool leaning
        at least ``min_lead`` (rad; a pass that asks for more lead than the strip's own)."""
        u, v, du, dv = np.broadcast_arrays(*(np.asarray(a, float) for a in (u, v, du, dv)))
        self._ensure_lead_field()
        (w,) = _in_chunks(
            lambda *a: self._width_uv_flat(*a, min_lead=min_lead), u.size, CHUNK_POINTS,
            u.ravel(), v.ravel(), du.ravel(), dv.ravel(), threads=self._threads,
        )
        return w.reshape(u.shape)

    def _width_uv_flat(self, u, v, du, dv, min_lead: float = 0.0) -> tuple[FloatArray]:
        g = self.geometry(u, v)
        feed = du[..., None] * g.d.Su + dv[..., None] * g.d.Sv
        wl, wr = self._halfwidths_from(g, feed, _at_least(self._lead_from(g, u, v, feed), min_lead))
        return (wl + wr,)

    def pass_width_uv(self, u: ArrayLike, v: ArrayLike, du: ArrayLike, dv: ArrayLike, min_lead: float = 0.0) -> FloatArray:
        """The strip one pass cuts for the feed ``du Su + dv Sv``: :meth:`width_uv`, narrowed by
        the swept model's factor (:meth:`swept_factor`) where the job uses it, as
        :meth:`spacing_limit` narrows the tracks' spacing. Passes placed by their own strip (contour
        passes along a loop, rest passes) need it: the local model takes the curvature across the
        feed only, and a flat end's disc, trailing the contact point, also meets the surface's bend
        along the feed (on a saddle crossed along its convex direction it cuts up to a fifth less).
        ``min_lead`` as for :meth:`width_uv` (the factor is the strip's own lead's: a larger lead
        lifts the heel, so the factor can only be nearer 1)."""
        w = self.width_uv(u, v, du, dv, min_lead)
        if not self.swept:
            return w
        u, v, du, dv = np.broadcast_arrays(*(np.asarray(a, float) for a in (u, v, du, dv)))
        g = self.geometry(u, v)
        feed = du[..., None] * g.d.Su + dv[..., None] * g.d.Sv
        return w * self.swept_factor(u, v, feed, g)

    def chord(self, uv_a: ArrayLike, uv_b: ArrayLike) -> FloatArray:
        """``W(n, m) = |S(a) - S(b)|`` (mm) for (..., 2) parameter arrays."""
        a, b = np.asarray(uv_a, float), np.asarray(uv_b, float)
        return np.linalg.norm(self.surface.point(b[..., 0], b[..., 1]) - self.surface.point(a[..., 0], a[..., 1]), axis=-1)

    def spacing_limit(self, uv_a: ArrayLike, uv_b: ArrayLike) -> FloatArray:
        """The paper's ``T(n, m)``: strip width at the parametric midpoint of a and b
        for the feed perpendicular (in the tangent plane there) to the chord
        ``S(b) - S(a)``, i.e. the largest allowed distance between the tracks
        through a and b. NaN for coincident nodes."""
        a, b = np.asarray(uv_a, float), np.asarray(uv_b, float)
        chord = self.surface.point(b[..., 0], b[..., 1]) - self.surface.point(a[..., 0], a[..., 1])
        m = 0.5 * (a + b)
        self._ensure_lead_field()
        g = self.geometry(m[..., 0], m[..., 1])
        feed = np.cross(g.n, chord)  # tangent and perpendicular to the chord
        wl, wr = self._halfwidths_from(g, feed, self._lead_from(g, m[..., 0], m[..., 1], feed))
        if not self.swept:
            return wl + wr
        return (wl + wr) * self.swept_factor(m[..., 0], m[..., 1], feed, g)

    def swept_factor(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike, g: LocalGeometry | None = None) -> FloatArray:
        """How much narrower (<= 1) the swept tool's strip between neighbouring tracks is than the
        local model's, for 3-D feed vectors (:class:`~csfc_core.stages.swept_strip.SweptCorrection`)."""
        from csfc_core.stages.swept_strip import SweptCorrection, tangent_frame

        u, v, feed = self._broadcast(u, v, feed)
        self._ensure_lead_field()
        if self._correction is None:
            self._correction = SweptCorrection(self, self.lattice())
        g = self.geometry(u, v) if g is None else g
        e_u, e_v = tangent_frame(g)
        theta = np.arctan2(_dot(feed, e_v), _dot(feed, e_u))
        return self._correction(u, v, theta).reshape(u.shape)

    def swept_summary(self) -> dict | None:
        """What the swept strip did (for report.json): None unless it was measured."""
        c = self._correction
        if c is None:
            return None
        return {
            "model": "swept",
            "lattice": [len(c.u), len(c.v)],
            "sweeps": int(c.sweeps),
            "nodes_swept_share": float(np.mean(~c.screened)),
            "nodes_narrowed_share": float(np.mean(c.measured.min(axis=-1) < 0.999)),
            "smallest_factor": float(c.measured.min()),
            **({"lead": self._lead_field.summary()} if self._lead_field is not None else {}),
        }

    # ----------------------------------------------------------- footprint
    def footprint_reach(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Largest distance (mm) from a CC point at (u, v) at which the tool
        finishes the surface, over every feed direction
        (:func:`csfc_core.stages.footprint.footprint_reach`): the lead is this
        strip's smallest (``max(lam0, lam_min)``; a re-tilt only shortens a
        flat end's footprint), the surface rises as its largest concave
        curvature allows in every direction. NaN where no gouge-free pose exists.
        """
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        g = self.geometry(u, v)
        lead = self.local_lead(g, for_strip=False)
        cutter = self.cutter.cutter
        corner = float(cutter.corner_radius)
        reach = footprint_reach(float(cutter.radius) - corner, corner, np.nan_to_num(lead), self.tilt_rad, largest_curvature(g), self.scallop)
        return np.where(np.isfinite(lead), reach, np.nan)

    def footprint_trail(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """How far behind the CC point (mm) the pass's left and right strip edges
        are cut (:func:`csfc_core.stages.footprint.footprint_trail`, on the tangent plane)."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        lead = self.local_lead(self.geometry(u, v), for_strip=False)
        cutter = self.cutter.cutter
        corner = float(cutter.corner_radius)
        left, right = footprint_trail(float(cutter.radius) - corner, corner, np.nan_to_num(lead), self.tilt_rad, self.scallop)
        return left, right

    def edge_offset(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike, side: ArrayLike, edge_kappa: ArrayLike,
                    clearance: float, min_lead: float = 0.0, coarse: bool = False) -> tuple[FloatArray, FloatArray]:
        """How far from a boundary edge (mm) a pass fed along ``feed`` (3-D, with its sense) at
        (u, v) runs so that its footprint stops ``clearance`` short of the edge, the edge on the
        ``side`` (+1: left, ``n x feed``; -1: right) and curving by ``edge_kappa`` (1/mm, > 0 round
        a convex island); and how far behind the CC point its footprint is widest that way
        (:func:`csfc_core.stages.footprint.edge_offset`, posed as :meth:`pose` poses the tool, on
        the surface's own second fundamental form in the pass's frame), the tool leaning at least
        ``min_lead`` (rad); ``coarse``: four times faster and less precise, for comparing offsets
        sampled alike (what a pass finishes, not where it may run)."""
        u, v, feed = self._broadcast(u, v, feed)
        self._ensure_lead_field()
        g = self.geometry(u, v)
        lead = _at_least(self._lead_from(g, u, v, feed, for_strip=False, sense=True), min_lead)  # NaN (no pose): NaN offset
        t = feed - _dot(feed, g.n)[..., None] * g.n
        t = t / np.linalg.norm(t, axis=-1, keepdims=True)
        left = np.cross(g.n, t)
        kff, kll = g.normal_curvature_3d(t), g.normal_curvature_3d(left)
        kfl = 0.5 * (g.normal_curvature_3d(t + left) - g.normal_curvature_3d(t - left))
        cutter = self.cutter.cutter
        corner = float(cutter.corner_radius)
        return edge_offset(float(cutter.radius) - corner, corner, lead, self.tilt_rad, (kff, kfl, kll), self.scallop,
                           edge_kappa, clearance, side, coarse)

    def footprint_outline(self, u: ArrayLike, v: ArrayLike, feed: ArrayLike, directions: int = 32) -> FloatArray:
        """The footprint of a pass fed along ``feed`` at (u, v): ``(..., directions, 3)``
        offsets (mm) from the CC point in the tangent plane, the convex polygon through
        which holds it (:func:`csfc_core.stages.footprint.footprint_outline`; the lead
        as in :meth:`footprint_reach`). NaN where no gouge-free pose exists."""
        u, v, feed = self._broadcast(u, v, feed)
        g = self.geometry(u, v)
        lead = self.local_lead(g, for_strip=False)
        cutter = self.cutter.cutter
        corner = float(cutter.corner_radius)
        local = footprint_outline(float(cutter.radius) - corner, corner, np.nan_to_num(lead), self.tilt_rad, largest_curvature(g), self.scallop, directions)
        t = feed - np.einsum("...i,...i->...", feed, g.n)[..., None] * g.n
        t = t / np.linalg.norm(t, axis=-1, keepdims=True)
        left = np.cross(g.n, t)
        out = local[..., :1] * t[..., None, :] + local[..., 1:] * left[..., None, :]
        return np.where(np.isfinite(lead)[..., None, None], out, np.nan)

    # ----------------------------------------------------------- best feed
    def best_direction(self, u: ArrayLike, v: ArrayLike, samples: int = 72) -> tuple[FloatArray, FloatArray]:
        """Feed direction giving the widest strip, and that width ``w_max`` (mm).

        The feed angle is sampled at ``samples`` angles over half a turn
        (``w`` has period pi: reversing the feed swaps left and right),
        plus both principal directions; the best candidate is refined by a
        golden-section search over one sampling step on either side.
        Returns the unit 3-D feed (..., 3) and ``w_max`` (...).
        """
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        self._ensure_lead_field()
        feed, w_best = _in_chunks(
            lambda a, b: self._best_flat(a, b, samples), u.size, BEST_CHUNK, u.ravel(), v.ravel(), threads=self._threads
        )
        return feed.reshape(u.shape + (3,)), w_best.reshape(u.shape)

    def _best_flat(self, u: FloatArray, v: FloatArray, samples: int) -> tuple[FloatArray, FloatArray]:
        g = self.geometry(u, v)
        n = g.n
        e1 = _unit(g.d.Su)
        e2 = np.cross(n, e1)
        # Second fundamental form in the orthonormal tangent basis (e1, e2).
        a = g.normal_curvature_3d(e1)
        c = g.normal_curvature_3d(e2)
        b = g.normal_curvature_3d(e1 + e2) - 0.5 * (a + c)
        lead = self.local_lead(g)
        tilt = np.full_like(lead, self.tilt_rad)
        # Principal directions: tan(2 phi) = -2b / (c - a) extremises kappa across the feed.
        phi_p = 0.5 * np.arctan2(-2.0 * b, c - a)
        phis = np.concatenate(
            [np.broadcast_to(np.arange(samples) * (np.pi / samples), (len(lead), samples)),
             np.stack([phi_p, phi_p + 0.5 * np.pi], -1)],
            axis=1,
        )

        field = self._lead_field

        def w(phi: FloatArray) -> FloatArray:
            s, co = np.sin(phi), np.cos(phi)
            kappa = a[:, None] * s * s - 2.0 * b[:, None] * s * co + c[:, None] * co * co
            lam = np.broadcast_to(lead[:, None], phi.shape)
            if field is not None:  # the heel's lead for this feed, run either way
                heel = np.maximum(field(u[:, None], v[:, None], phi), field(u[:, None], v[:, None], phi + np.pi))
                lam = np.where(np.isfinite(lam), np.maximum(lam, heel), lam)
            wl, wr = self.cutter.strip_halfwidths(kappa, self.scallop, lam, np.broadcast_to(tilt[:, None], phi.shape))
            return np.where(np.isnan(wl + wr), -np.inf, wl + wr)

        values = w(phis)
        best = np.argmax(values, axis=1)
        rows = np.arange(len(lead))
        phi_best, w_best = phis[rows, best], values[rows, best]
        # Golden section on [phi - step, phi + step].
        step = np.pi / samples
        lo, hi = phi_best - step, phi_best + step
        x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
        f1, f2 = w(x1[:, None])[:, 0], w(x2[:, None])[:, 0]
        for _ in range(GOLDEN_ITERATIONS):
            left = f1 >= f2
            lo, hi = np.where(left, lo, x1), np.where(left, x2, hi)
            x_new = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
            f_new = w(x_new[:, None])[:, 0]
            x1, x2, f1, f2 = (
                np.where(left, x_new, x2),
                np.where(left, x1, x_new),
                np.where(left, f_new, f2),
                np.where(left, f1, f_new),
            )
        for x, f in ((x1, f1), (x2, f2)):
            better = f > w_best
            phi_best, w_best = np.where(better, x, phi_best), np.where(better, f, w_best)
        feed = np.cos(phi_best)[:, None] * e1 + np.sin(phi_best)[:, None] * e2
        return feed, np.where(np.isfinite(w_best), w_best, np.nan)
