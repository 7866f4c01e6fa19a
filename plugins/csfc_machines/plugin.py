"""Registers csfc's built-in machine models.

Every ``machines/*.toml`` file shipped with the package becomes a machine
plugin named after its ``name`` key (``xyzac-trt``, ``xyzbc-trt``,
``maho600e``, ``head-table-bc``); adding a file adds a machine. A user's own
machine file is selected with the ``file`` plugin::

    [machine]
    model = "file"
    file = "machines/my-mill.toml"     # relative to the job file

When a job has no ``[machine]`` section the job schema's default model
(``xyzac-trt``) is used. Every machine plugin accepts ``tcp``
(override the file's tool-centre-point flag) and ``tool_length`` (mm, used by
head chains, whose pivot-to-tip lever includes the tool).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

from csfc_core import hookimpl
from csfc_core.contracts.interfaces import LoadContext, MachineModel
from csfc_core.contracts.model import Machine
from csfc_core.contracts.schema import BOOLEAN, NUMBER, PATH, REQUIRED, Option, Schema

from .kinematics import RotaryKinematics, kinematics_for
from .machine_file import builtin_machine_files, load_machine_file

COMMON_OPTIONS = [
    Option(
        "tcp",
        BOOLEAN,
        "Override the machine file's tool-centre-point flag: true writes part coordinates (the controller "
        "interpolates the tip), false writes joint coordinates (kinematic error applies).",
        None,
    ),
    Option(
        "singular_cone",
        NUMBER,
        "Half-angle of the cone around the machine's singular tool axis (the primary rotary axis, e.g. "
        "C of an A/C table) inside which the primary axis is held - turned smoothly between the cone's "
        "edges - instead of following the tool axis' azimuth; the tool axis then moves by less than "
        "this angle (the verifier judges the result). Default: the lean that moves the cutter's rim by "
        "the chord tolerance, asin(chord / radius); 0 turns it off.",
        None,
        unit="deg",
        ge=0,
        lt=30,
    ),
    Option(
        "tool_length",
        NUMBER,
        "Tool length from the spindle gauge line to the tip; enters head chains only (table chains "
        "position the tip with G43).",
        0.0,
        unit="mm",
        ge=0,
    ),
]


def configure(machine: Machine, options: dict[str, Any]) -> RotaryKinematics:
    """Apply the ``tcp`` / ``tool_length`` options to a machine and build its kinematics."""
    if options.get("tcp") is not None:
        machine = replace(machine, tcp=bool(options["tcp"]))
    tool_length = options.get("tool_length") or 0.0
    if tool_length:
        machine = replace(machine, offsets_mm={**machine.offsets_mm, "tool_length": float(tool_length)})
    kin = kinematics_for(machine)
    cone = options.get("singular_cone")
    kin.singular_cone_deg = None if cone is None else float(cone)  # None: from the cutter and chord
    return kin


class BuiltinMachine(MachineModel):
    """A machine read from one of the package's machine files."""

    machine_file: ClassVar[Path]
    options = Schema(COMMON_OPTIONS)

    def build(self, options: dict[str, Any], context: LoadContext | None = None) -> RotaryKinematics:
        return configure(load_machine_file(self.machine_file), options)


class FileMachine(MachineModel):
    """A machine described by the user's own machine TOML file."""

    name = "file"
    description = 'Your own machine TOML file: model = "file", file = "my-machine.toml" (see the built-in ones)'
    options = Schema([Option("file", PATH, "The machine TOML file (relative to the job file).", REQUIRED), *COMMON_OPTIONS])

    def build(self, options: dict[str, Any], context: LoadContext | None = None) -> RotaryKinematics:
        path = Path(options["file"])
        if context is not None and not path.is_absolute():
            path = context.base_dir / path
        return configure(load_machine_file(path, source=options["file"]), options)


def _builtin_class(path: Path) -> type[BuiltinMachine]:
    machine = load_machine_file(path)
    class_name = "Machine_" + re.sub(r"\W", "_", machine.name)
    return type(
        class_name,
        (BuiltinMachine,),
        {
            "name": machine.name,
            "description": machine.description,
            "machine_file": path,
            "__module__": __name__,
            "__doc__": f"{machine.description}.\n\nRead from the built-in machine file ``machines/{path.name}``.",
        },
    )


#: name -> plugin class of every built-in machine file.
BUILTIN_MACHINES: dict[str, type[BuiltinMachine]] = {cls.name: cls for cls in map(_builtin_class, builtin_machine_files())}


def builtin_kinematics(name: str, **options: Any) -> RotaryKinematics:
    """Kinematics of the built-in machine ``name``.

    Examples
    --------
    >>> builtin_kinematics("xyzac-trt").letters
    ('A', 'C')
    """
    return BUILTIN_MACHINES[name]().build(options)


@hookimpl
def csfc_register_machines(registry):
    for cls in BUILTIN_MACHINES.values():
        registry.add(cls)
    registry.add(FileMachine)
