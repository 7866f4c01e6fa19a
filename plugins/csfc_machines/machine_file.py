"""Machine TOML files: a five-axis machine described as data.

A machine file (see ``machines/*.toml`` for the built-ins)::

    name = "my-trunnion"
    description = "My A/C trunnion mill"
    chain = "xyzac-trt"          # xyzac-trt, xyzbc-trt, xyzab-trt or head-table-bc
    tcp = false                  # true: the controller runs tool-centre-point control
    pivot = [0.0, 0.0, 0.0]      # mm, a point on the primary rotary axis (LinuxCNC x/y/z-pivot)

    [offsets]                    # mm; table-table: dx, dy, dz (tilt axis = pivot + d);
    dy = 0.0                     # head-table: pivot_length (head pivot to spindle gauge line)
    dz = 0.0

    [[rotary]]
    letter = "A"                 # RS274: A about X, B about Y, C about Z (checked)
    about = "X"
    limits = [-90.0, 90.0]       # degrees; leave out for a continuous axis
    sense = 1                    # -1 if the axis turns the other way

    [[rotary]]
    letter = "C"
    about = "Z"
    turns = 1.0                  # continuous axis: stays within 1 turn of its start

    [travel]                     # mm, machine coordinates of the controlled point
    X = [-500.0, 500.0]
    Y = [-400.0, 400.0]
    Z = [-400.0, 300.0]

    [velocity]                   # largest axis speed: mm/min (X, Y, Z), deg/min (rotary)
    X = 20000.0
    Y = 20000.0
    Z = 15000.0
    A = 5400.0
    C = 10000.0

    [acceleration]               # largest axis acceleration: mm/s^2 (X, Y, Z), deg/s^2 (rotary)
    X = 3000.0
    Y = 3000.0
    Z = 2500.0
    A = 1800.0
    C = 3600.0

``travel``, ``velocity`` and ``acceleration`` are required for every axis of
the chain (the posts set each move's feed so that no axis exceeds its
velocity; the machining-time estimate uses both limits). Errors name the
file and the key (``my.toml: rotary[0].limits: ...``).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Machine, RotaryAxis
from csfc_core.contracts.schema import BOOLEAN, INTEGER, NUMBER, REQUIRED, STRING, TABLE, ListOf, Option, Schema

from .kinematics import CHAINS, LETTER_AXIS, HeadTable

#: Where the built-in machine files live (package data).
MACHINES_DIR = Path(__file__).parent / "machines"


@dataclass(frozen=True)
class TurningAxis(RotaryAxis):
    """A :class:`RotaryAxis` with its turning sense (+1: as the LinuxCNC trt formulas, -1: reversed)
    and, for a continuous axis, the turns it may wind from its start (``turns * 360`` degrees)."""

    sense: int = 1
    turns: float = 1.0


def _check_limits(table: dict[str, Any]) -> None:
    lim = table["limits"]
    if lim is not None and not lim[0] < lim[1]:
        raise InputError(f"lower limit must be below the upper one, got [{lim[0]:g}, {lim[1]:g}]", field="limits")
    if table["sense"] not in (-1, 1):
        raise InputError(f"must be 1 or -1, got {table['sense']}", field="sense")
    if LETTER_AXIS[table["letter"]] != table["about"]:
        raise InputError(
            f"{table['letter']} turns about {LETTER_AXIS[table['letter']]} in RS274, not {table['about']}", field="about"
        )


TOP = Schema(
    [
        Option("name", STRING, "Machine name.", REQUIRED),
        Option("description", STRING, "One line shown by `csfc plugins`.", ""),
        Option("chain", STRING, "Kinematic chain.", REQUIRED, choices=sorted(CHAINS)),
        Option("tcp", BOOLEAN, "The controller runs tool-centre-point control.", False),
        Option("pivot", ListOf(NUMBER, length=3), "A point on the primary rotary axis.", [0.0, 0.0, 0.0], unit="mm"),
        Option("offsets", TABLE, "Chain offsets (mm).", {}),
        Option("rotary", ListOf(TABLE, length=2), "The two rotary axes.", REQUIRED),
        Option("travel", TABLE, "Linear travel limits per axis (mm).", REQUIRED),
        Option("velocity", TABLE, "Largest speed per axis (mm/min linear, deg/min rotary).", REQUIRED),
        Option("acceleration", TABLE, "Largest acceleration per axis (mm/s^2 linear, deg/s^2 rotary).", REQUIRED),
        Option("assumption", STRING, "What the model assumes where the machine's chain is not published.", ""),
    ]
)

ROTARY = Schema(
    [
        Option("letter", STRING, "Axis letter.", REQUIRED, choices=["A", "B", "C"]),
        Option("about", STRING, "Machine axis it turns about.", REQUIRED, choices=["X", "Y", "Z"]),
        Option("limits", ListOf(NUMBER, length=2), "Travel limits (none: continuous).", None, unit="deg"),
        Option("sense", INTEGER, "Turning sense, 1 or -1.", 1),
        Option(
            "turns",
            NUMBER,
            "A continuous axis stays within this many turns of its angle at the program start (windup).",
            1.0,
            gt=0,
        ),
    ],
    check=_check_limits,
)

TRAVEL = Schema([Option(axis, ListOf(NUMBER, length=2), f"{axis} travel.", REQUIRED, unit="mm") for axis in "XYZ"])


def _rate_schema(letters: tuple[str, ...], what: str, linear: str, rotary: str) -> Schema:
    """``[velocity]`` or ``[acceleration]``: one positive number per axis of the chain, all required."""
    return Schema(
        [Option(a, NUMBER, f"{a} {what}.", REQUIRED, unit=linear if a in "XYZ" else rotary, gt=0) for a in letters]
    )


def _axis_rates(top: dict[str, Any], letters: tuple[str, ...], source: str) -> tuple[dict[str, float], dict[str, float]]:
    """The validated ``[velocity]`` and ``[acceleration]`` tables of a machine file."""
    axes = ("X", "Y", "Z", *letters)
    velocity = _rate_schema(axes, "largest speed", "mm/min", "deg/min").validate(
        top["velocity"], source=source, section="velocity"
    )
    acceleration = _rate_schema(axes, "largest acceleration", "mm/s^2", "deg/s^2").validate(
        top["acceleration"], source=source, section="acceleration"
    )
    return velocity, acceleration


def load_machine_file(path: str | Path, *, source: str | None = None) -> Machine:
    """Read and validate a machine TOML file.

    Examples
    --------
    >>> m = load_machine_file(MACHINES_DIR / "xyzac-trt.toml")
    >>> m.chain, [r.letter for r in m.rotary]
    ('xyzac-trt', ['A', 'C'])
    """
    p = Path(path)
    where = source or p.name
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError("machine file not found", source=where) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read machine file: {exc}", source=where) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", source=where) from None
    return machine_from_table(raw, source=where)


def machine_from_table(raw: dict[str, Any], *, source: str) -> Machine:
    """Validate a parsed machine table (the contents of a machine file)."""
    top = TOP.validate(raw, source=source, section="")
    cls = CHAINS[top["chain"]]
    carrier_of = {cls.primary: "head" if cls.primary in cls.head_axes else "table", cls.tilt: "head" if cls.tilt in cls.head_axes else "table"}
    axes = []
    for k, item in enumerate(top["rotary"]):
        r = ROTARY.validate(item, source=source, section=f"rotary[{k}]")
        if r["letter"] not in carrier_of:
            raise InputError(
                f"chain {cls.chain} has rotary axes {cls.primary} and {cls.tilt}, not {r['letter']}",
                source=source,
                field=f"rotary[{k}].letter",
            )
        limits = tuple(r["limits"]) if r["limits"] is not None else None
        axes.append(TurningAxis(r["letter"], r["about"], carrier_of[r["letter"]], limits, r["sense"], r["turns"]))
    letters = [a.letter for a in axes]
    if len(set(letters)) != 2:
        raise InputError(f"the two rotary axes must differ, got {letters}", source=source, field="rotary")
    offsets_schema = Schema([Option(key, NUMBER, f"Offset {key}.", 0.0, unit="mm") for key in cls.offset_keys])
    offsets = offsets_schema.validate(top["offsets"], source=source, section="offsets")
    if issubclass(cls, HeadTable) and offsets["pivot_length"] < 0:
        raise InputError("must be >= 0", source=source, field="offsets.pivot_length")
    travel = TRAVEL.validate(top["travel"], source=source, section="travel")
    for axis, lim in travel.items():
        if lim is not None and not lim[0] < lim[1]:
            raise InputError(f"lower limit must be below the upper one, got {lim}", source=source, field=f"travel.{axis}")
    velocity, acceleration = _axis_rates(top, tuple(sorted(letters)), source)
    description = top["description"]
    if top["assumption"]:
        description = f"{description} (assumed chain: {top['assumption']})" if description else top["assumption"]
    return Machine(
        name=top["name"],
        chain=top["chain"],
        rotary=tuple(sorted(axes, key=lambda a: a.letter)),
        linear_limits_mm={k: (v[0], v[1]) for k, v in travel.items()},
        pivot_mm=tuple(top["pivot"]),  # type: ignore[arg-type]
        offsets_mm=offsets,
        tcp=top["tcp"],
        description=description,
        velocity=velocity,
        acceleration=acceleration,
    )


def builtin_machine_files() -> list[Path]:
    """The machine files shipped with csfc, sorted by name."""
    return sorted(MACHINES_DIR.glob("*.toml"))
