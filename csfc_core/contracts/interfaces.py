"""The plugin interfaces: one small abstract class per plugin kind.

csfc_core knows these interfaces and nothing else: every concrete surface,
cutter, grid generator, path strategy, orientation policy, machine,
postprocessor and verifier lives in a plugin package and is registered through
the ``csfc.plugins`` entry-point group (see :mod:`csfc_core.contracts.hookspecs`;
which hook registers which kind is the table :data:`csfc_core.contracts.kinds.KINDS`).

Every plugin class has a ``name`` (what a job file writes), a one-line
``description`` and an ``options`` :class:`~csfc_core.contracts.schema.Schema` that
declares and validates the keys it reads from its job-file section.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Mapping, Protocol

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.model import Cutter, Grid, Machine, Poses, Toolpath
from csfc_core.contracts.schema import Schema

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

#: ``progress(done, total, message)``; a no-op when nobody watches.
Progress = Callable[[float, float, str], None]


def no_progress(done: float, total: float, message: str = "") -> None:
    """A :data:`Progress` callback that ignores everything."""


class Plugin(ABC):
    """Common attributes of every plugin class."""

    #: The name a job file uses to select the plugin.
    name: ClassVar[str]
    #: One line shown by ``csfc plugins``.
    description: ClassVar[str]
    #: Keys the plugin reads from its section (besides the selecting key).
    options: ClassVar[Schema] = Schema()


# ------------------------------------------------------------------ surfaces
@dataclass(frozen=True)
class LoadContext:
    """Where a job came from: used to resolve files and name them in errors."""

    source: str
    base_dir: Path
    section: str = "surface"


class SurfaceLoader(Plugin):
    """Builds a :class:`~csfc_core.contracts.geometry.Surface` from the ``[surface]`` options."""

    @abstractmethod
    def load(self, options: dict[str, Any], context: LoadContext) -> Surface:
        """Return the surface; raise :class:`~csfc_core.contracts.errors.InputError` on bad input."""


# ------------------------------------------------------------------- cutters
class CutterModel(Plugin):
    """The machining physics of one cutter shape (flat, ball, bull, ...).

    A cutter model is built from the ``[cutter]`` options and answers the
    questions every grid and path is judged by. All angles are radians, all
    lengths millimetres, every method is vectorised over numpy arrays.
    """

    def __init__(self, cutter: Cutter):
        self.cutter = cutter

    @classmethod
    @abstractmethod
    def from_options(cls, options: dict[str, Any]) -> "CutterModel":
        """Build the model from the validated ``[cutter]`` options."""

    @abstractmethod
    def strip_halfwidths(
        self, kappa: FloatArray, scallop: float, lead: FloatArray, tilt: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Left and right machining-strip widths (mm) of one pass.

        ``kappa`` is the signed normal curvature of the surface across the
        feed (positive: concave, bending towards the tool), ``scallop`` the
        allowed scallop height, ``lead``/``tilt`` the inclination and tilt.
        """

    @abstractmethod
    def min_lead(self, k_max: FloatArray) -> FloatArray:
        """Smallest gouge-free inclination for the largest concave curvature
        ``k_max`` (NaN where no inclination avoids gouging)."""

    @abstractmethod
    def tool_pose(
        self, cc: FloatArray, normal: FloatArray, feed: FloatArray, lead: FloatArray, tilt: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """(tip, axis): the CL point (lowest point on the tool axis) and the
        unit tool axis (tip to spindle) for a CC point, normal and feed."""


# -------------------------------------------------------------- strip model
class StripModel(Protocol):
    """What grids, paths and orientation ask of the machining strip of one job.

    csfc builds one per job from the surface, the cutter model and the scallop
    tolerance (:class:`csfc_core.stages.strip.ScallopStrip`); plugins see only
    this protocol. Arguments are arrays that broadcast together; ``feed`` is a
    3-D direction (projected onto the tangent plane), ``uv_a``/``uv_b`` are
    ``(..., 2)`` parameter points. Lengths are mm, angles radians; widths are
    NaN where no gouge-free pose exists.
    """

    surface: Surface
    cutter: CutterModel
    scallop: float

    def orientation(self, u: Any, v: Any, feed: Any) -> tuple[FloatArray, FloatArray]:
        """(lead, tilt) of the tool at CC points for feed directions."""

    def pose(self, u: Any, v: Any, feed: Any) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(tips, axes, lead, tilt): CL points and unit tool axes at CC points."""

    def min_lead(self, u: Any, v: Any) -> FloatArray:
        """Smallest gouge-free lead at (u, v); NaN where none exists."""

    def check_gouge_free(self, u: Any, v: Any) -> FloatArray:
        """Raise InputError where the cutter must gouge; else return the leads."""

    def gouge_free_radius(self, u: Any, v: Any) -> FloatArray:
        """Largest cutter radius that fits the surface at (u, v)."""

    def halfwidths(self, u: Any, v: Any, feed: Any) -> tuple[FloatArray, FloatArray]:
        """Left and right strip widths of one pass."""

    def width(self, u: Any, v: Any, feed: Any) -> FloatArray:
        """Total strip width of one pass."""

    def width_uv(self, u: Any, v: Any, du: Any, dv: Any) -> FloatArray:
        """:meth:`width` for a feed given in parameter space, ``du Su + dv Sv``."""

    def pass_width_uv(self, u: Any, v: Any, du: Any, dv: Any, min_lead: float = 0.0) -> FloatArray:
        """:meth:`width_uv` as one pass cuts it: narrowed where the tool swept over the true surface cuts less;
        the tool leaning at least ``min_lead`` (rad)."""

    def chord(self, uv_a: Any, uv_b: Any) -> FloatArray:
        """Distance in space between two parameter points, ``|S(b) - S(a)|``."""

    def spacing_limit(self, uv_a: Any, uv_b: Any) -> FloatArray:
        """Largest allowed distance between the tracks through a and b (the paper's ``T(n, m)``)."""

    def footprint_reach(self, u: Any, v: Any) -> FloatArray:
        """Largest distance from a CC point at (u, v) at which the tool finishes the surface (any feed)."""

    def footprint_trail(self, u: Any, v: Any) -> tuple[FloatArray, FloatArray]:
        """How far behind the CC point a pass's left and right strip edges are cut."""

    def footprint_outline(self, u: Any, v: Any, feed: Any, directions: int = 32) -> FloatArray:
        """``(..., directions, 3)`` tangent offsets from the CC point whose convex polygon holds a pass's footprint for ``feed``."""

    def edge_offset(self, u: Any, v: Any, feed: Any, side: Any, edge_kappa: Any, clearance: float,
                    min_lead: float = 0.0, coarse: bool = False) -> tuple[FloatArray, FloatArray]:
        """How far from a boundary edge on ``side`` (+1 left) a pass fed along ``feed`` runs so that its footprint stops
        ``clearance`` short of it, and that footprint's trail; the tool leaning at least ``min_lead`` (rad);
        ``coarse``: faster, less precise, for comparing offsets sampled alike."""

    def best_direction(self, u: Any, v: Any, samples: int = 72) -> tuple[FloatArray, FloatArray]:
        """Unit feed giving the widest strip, and that width ``w_max``."""


# --------------------------------------------------------------------- grids
@dataclass
class GridRequest:
    """Everything a grid generator may use."""

    surface: Surface
    region: "Region"
    strip: StripModel
    options: dict[str, Any]
    shape: tuple[int, int] | None = None
    progress: Progress = no_progress
    source: str = "job"


class GridGenerator(Plugin):
    """Makes a curvilinear grid of CC points over the region."""

    @abstractmethod
    def generate(self, request: GridRequest) -> Grid:
        """Return the grid; its ``info`` dict carries the grid report."""


# --------------------------------------------------------------------- paths
@dataclass
class PathRequest:
    """Everything a path strategy may use."""

    surface: Surface
    region: "Region"
    grid: Grid
    strip: StripModel
    options: dict[str, Any]
    #: Largest allowed deviation of a straight segment from the surface (mm).
    chord_tolerance: float = 0.01
    progress: Progress = no_progress
    source: str = "job"


class PathStrategy(Plugin):
    """Orders CC points (cells or nodes of a grid) into one tool path."""

    @abstractmethod
    def plan(self, request: PathRequest) -> Toolpath:
        """Return the ordered tool path of CC points (orientation not yet set)."""

    def grid_direction(self, options: Mapping[str, Any]) -> str:
        """The grid families this path feeds along, as a grid generator's ``direction``.

        ``"both"`` (the default): the path crosses from track to track in both
        families, as a space-filling curve does, so neighbouring nodes of
        either family must lie within the strip width ``T`` of each other.
        ``"u"`` or ``"v"``: the path runs tracks along that family only; the
        strip width bounds the spacing across the tracks, and along them the
        chord tolerance does. The pipeline hands this to the grid generator
        when the job does not set ``[grid] direction``, and refuses a job
        whose grid direction contradicts it. ``options`` are the job's
        ``[path]`` options of this strategy, defaults filled in.
        """
        return "both"


# --------------------------------------------------------------- orientation
@dataclass
class OrientRequest:
    """A CC path with everything an orientation policy may use."""

    surface: Surface
    region: "Region"
    strip: StripModel
    cutter: CutterModel
    toolpath: Toolpath
    options: dict[str, Any]
    #: Deepest allowed penetration of the tool body into the surface (mm).
    gouge_tolerance: float
    progress: Progress = no_progress
    source: str = "job"


class OrientationPolicy(Plugin):
    """Turns a CC path into a CL path: tool tip and axis per point (a *dressup* between path and post).

    One instance serves one job: :meth:`orient` runs first, and :meth:`pose`
    then orients CC points that later stages add (the kinematic-error stage
    splits segments) exactly as :meth:`orient` would have.
    """

    @abstractmethod
    def orient(self, request: OrientRequest) -> Toolpath:
        """Return the path with ``tips``, ``axes``, ``lead_rad`` and ``tilt_rad`` for every point
        (it may insert points, e.g. to turn the axis gradually), leaning at least the path's
        ``min_lead_rad`` where it has one."""

    @abstractmethod
    def pose(self, uv: FloatArray, feed: FloatArray, min_lead: FloatArray | None = None) -> Poses:
        """Poses of CC points ``uv`` (N, 2) with 3-D feed directions (N, 3), after :meth:`orient`; the
        tool leaning at least ``min_lead`` (N,) rad where that is given and finite
        (:attr:`Toolpath.min_lead_rad`)."""


# ------------------------------------------------------------------ machines
class Kinematics(ABC):
    """Inverse and forward kinematics of one configured machine.

    Joint vectors are ``(X, Y, Z, R1, R2)`` in mm and degrees, with the rotary
    letters given by ``machine.rotary``.
    """

    #: Half-angle (deg) of the cone around :meth:`singular_direction` in which the primary rotary
    #: axis is held (interpolated between the cone's edges) instead of following the tool axis;
    #: 0: never; None: from the job's cutter and chord tolerance (``[machine] singular_cone``).
    singular_cone_deg: float | None = None

    def __init__(self, machine: Machine):
        self.machine = machine

    @abstractmethod
    def inverse(
        self, tips: FloatArray, axes: FloatArray, previous: FloatArray | None = None, breaks: NDArray | None = None
    ) -> FloatArray:
        """Joints for tool tips and unit axes in part coordinates, shape (N, 5);
        ``previous`` (5,) picks the solution branch nearest to it; at the points ``breaks``
        (moves in the air, see :func:`~csfc_core.contracts.model.air_breaks`) a continuous
        rotary axis is unwound by whole turns towards its start."""

    def singular_direction(self) -> FloatArray | None:
        """Unit tool axis (part coordinates) at which the primary rotary angle is undefined, or None."""
        return None

    @abstractmethod
    def forward(self, joints: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(tips, axes) in part coordinates for joints of shape (N, 5)."""


class MachineModel(Plugin):
    """A machine model: builds :class:`Kinematics` from ``[machine]`` options."""

    @abstractmethod
    def build(self, options: dict[str, Any], context: LoadContext) -> Kinematics:
        """Return the configured kinematics."""


# -------------------------------------------------------------- postprocessors
@dataclass
class PostRequest:
    """A CL path with everything a postprocessor may need."""

    toolpath: Toolpath
    cutter: Cutter
    kinematics: Kinematics | None
    post: dict[str, Any]
    job_name: str = "csfc"
    #: The job's clearance (mm, ``[path] safe_height``): the program starts and ends this far
    #: above the highest point the tool reaches.
    safe_height: float = 5.0


@dataclass(frozen=True)
class ProgramMotion:
    """The moves of a machine program as the controller reads them, for joint-space verification.

    ``positions`` (N, 6) are the modal X, Y, Z (mm) and A, B, C (degrees) after each move, NaN
    for a word the program has not written yet; ``rapid[k]`` is true when the move arriving at
    row ``k`` is a rapid; ``lines`` the 1-based source line of each row. Rows start at the first
    move whose X, Y and Z are all known; moves in machine coordinates (G53, G28 return home) end
    the program's part-coordinate motion there (they are not rows).
    """

    positions: FloatArray
    rapid: NDArray[np.bool_]
    lines: NDArray[np.int64]
    source: str = ""

    def __len__(self) -> int:
        return len(self.positions)

    def joints(self, letters: tuple[str, str]) -> FloatArray:
        """``(N, 5)`` X, Y, Z and the rotary words ``letters`` (a machine's, alphabetical).

        Raises InputError when the program moves a rotary axis the machine lacks or never
        writes one the machine has.
        """
        from csfc_core.contracts.errors import InputError

        column = {"A": 3, "B": 4, "C": 5}
        for letter in "ABC":
            if letter in letters:
                unknown = np.flatnonzero(np.isnan(self.positions[:, column[letter]]))
                if unknown.size:
                    raise InputError(f"line {int(self.lines[unknown[0]])}: {letter} has no value yet (the machine "
                                     f"has rotary axes {', '.join(letters)})", source=self.source)
            else:
                values = self.positions[:, column[letter]]
                moved = np.flatnonzero(np.isfinite(values) & (values != 0.0))
                if moved.size:
                    raise InputError(f"line {int(self.lines[moved[0]])}: {letter} is programmed but the machine has "
                                     f"rotary axes {', '.join(letters)}", source=self.source)
        return self.positions[:, [0, 1, 2, column[letters[0]], column[letters[1]]]].copy()


class Postprocessor(Plugin):
    """Writes a program (G-code, CLDATA, DXF...) for one controller dialect."""

    #: File-name suffix of the program, e.g. ``".ngc"``.
    extension: ClassVar[str]

    @abstractmethod
    def write(self, request: PostRequest) -> bytes:
        """Return the whole program; raise InputError for unreachable poses."""

    def read(self, data: bytes, source: str) -> Toolpath:
        """Read a program back as a CL path (tips, axes, kinds), for ``csfc verify``.

        Dialects that cannot be read back keep this default, which says so.
        """
        from csfc_core.contracts.errors import NotAvailableError

        raise NotAvailableError(f"the {self.name} postprocessor cannot read programs back", source=source)

    def read_motion(self, data: bytes, source: str) -> ProgramMotion:
        """Read a machine program back as the controller's moves (axis words per block), for
        joint-space verification. Dialects whose controller does not interpolate the program's
        axis words linearly (or that cannot be read) keep this default, which says so."""
        from csfc_core.contracts.errors import NotAvailableError

        raise NotAvailableError(f"the {self.name} postprocessor cannot read machine moves back", source=source)


# ----------------------------------------------------------------- verifiers
@dataclass
class VerifyRequest:
    """A CL path to check against the design surface."""

    surface: Surface
    region: "Region"
    cutter: Cutter
    toolpath: Toolpath
    scallop: float
    options: dict[str, Any] = field(default_factory=dict)
    progress: Progress = no_progress


class Verifier(Plugin):
    """Virtual machining: measures scallops, gouges and uncut area of a CL path."""

    @abstractmethod
    def verify(self, request: VerifyRequest) -> dict[str, Any]:
        """Return the verification report (JSON-serialisable)."""

    def machined_mesh(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The surface as the last :meth:`verify` machined it, for ``[output] stl``.

        Returns
        -------
        vertices : (n, 3) float array
            Points of the machined surface (mm).
        triangles : (m, 3) int array
            Vertex indices of triangles over the region only (holes open), each
            counter-clockwise seen from the tool side, so its normal points away
            from the material.

        Verifiers that do not model the machined surface keep this default, which says so.
        """
        from csfc_core.contracts.errors import NotAvailableError

        raise NotAvailableError(f"the {self.name} verifier does not model the machined surface", field="output.stl")


# ------------------------------------------------------------------ examples
@dataclass(frozen=True)
class ExampleJob:
    """A built-in job: ``text`` is the job TOML; ``files`` go beside it."""

    name: str
    description: str
    text: str
    files: dict[str, bytes] = field(default_factory=dict)
