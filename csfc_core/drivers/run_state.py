"""What a run carries from stage to stage: the job's setup, each stage's value, the report and the files.

Every stage of :data:`csfc_core.drivers.pipeline.STAGES` reads the fields the
stages before it filled and fills its own; nothing is written to disk until
the caller commits :attr:`RunState.outputs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.interfaces import CutterModel, Kinematics, OrientationPolicy, Progress, StripModel, no_progress
from csfc_core.contracts.job import Job
from csfc_core.contracts.model import Grid, Toolpath
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import Registry
from csfc_core.output.files import OutputSet

if TYPE_CHECKING:  # pragma: no cover
    from numpy.typing import NDArray


@dataclass
class Setup:
    """Surface, region, cutter and strip model of one job: what the grid and path stages need.

    ``csfc compare`` builds it once and hands it to every cell of the same job.
    """

    job: Job
    surface: Surface
    region: Region
    cutter: CutterModel
    strip: StripModel


@dataclass
class RunState:
    """One run of a job through the stages; ``report`` becomes report.json, ``outputs`` the files."""

    job: Job
    registry: Registry
    progress: Progress = no_progress
    plots: bool = True
    verify: bool = True
    #: One-line notices for the user (the job's size estimate), shown on a terminal or under --debug.
    notify: Callable[[str], None] = field(default=lambda message: None, repr=False)
    surface: Surface | None = None
    region: Region | None = None
    cutter: CutterModel | None = None
    strip: StripModel | None = None
    grid: Grid | None = None
    #: The CC path after ``path``; the CL path (tips and axes) after ``orient``.
    path: Toolpath | None = None
    #: The job's orientation policy, after ``orient`` (later stages orient the points they add with it).
    orientation: OrientationPolicy | None = None
    kinematics: Kinematics | None = None
    joints: "NDArray | None" = None
    #: The kinematics stage will run, and redraw toolpath.png: the path stage need not draw it.
    redraws_path: bool = False
    report: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    outputs: OutputSet = field(default_factory=OutputSet)

    @property
    def setup(self) -> Setup:
        """The job's :class:`Setup` (after the ``strip`` stage)."""
        if self.strip is None:
            raise RuntimeError("the run has not reached the strip stage")
        return Setup(self.job, self.surface, self.region, self.cutter, self.strip)

    def adopt(self, setup: Setup) -> None:
        """Take surface, region, cutter and strip model from a setup built before."""
        self.surface, self.region, self.cutter, self.strip = setup.surface, setup.region, setup.cutter, setup.strip
