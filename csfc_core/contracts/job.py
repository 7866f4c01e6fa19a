"""Job files: the public input format of csfc (TOML), parsed and validated.

A job names a surface, an optional region, a cutter, tolerances, and the
plugins that make the grid, the path and the programs. Every error names the
file, the field path and the reason (``job.toml: cutter.radius: must be > 0,
got -3``); unknown keys and sections are errors with a did-you-mean hint.
Sections that select a plugin (``[surface] kind``, ``[cutter] kind``,
``[grid] generator``, ``[path] strategy``, ``[machine] model``) also accept the
options that plugin declares, validated by the plugin's own schema.

The reference of every key (type, default, unit) in the docs is generated
from :data:`CORE_SECTIONS` and the plugins' schemas.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from csfc_core.contracts.errors import InputError, NotAvailableError
from csfc_core.contracts.registry import Registry
from csfc_core.contracts.schema import (
    BOOLEAN,
    INTEGER,
    LOOP,
    LOOPS,
    NUMBER,
    PATH,
    POINT2,
    REQUIRED,
    STRING,
    TABLE,
    ListOf,
    Option,
    Schema,
    _did_you_mean,
)

#: Largest job file accepted (bytes); a job is a few kB, inline loops included.
MAX_JOB_BYTES = 8 * 1024 * 1024
#: The default kinematic tolerance's share of the scallop tolerance. Where joint interpolation
#: lifts the tool off its straight CL move, the scallop there grows by as much, so the deviation
#: gets a share of the tolerance, not all of it (the saddle of the coverage tests with a ball
#: end at h = 0.05 mm: 0.047 mm of deviation took a CL path at 0.92 h to 1.13 h).
KINEMATIC_SHARE = 0.25


def _check_region(table: dict[str, Any]) -> None:
    if table["dxf"] is not None and (table["outer"] is not None or table["holes"]):
        raise InputError("give either dxf or outer/holes, not both", field="dxf")


def _check_orientation(table: dict[str, Any]) -> None:
    if table["lead"] >= 90 or table["lead"] < 0:
        raise InputError(f"must be in [0, 90) degrees, got {table['lead']:g}", field="lead")


@dataclass(frozen=True)
class Section:
    """A job-file section: its own keys and, if any, the key naming its plugin."""

    name: str
    doc: str
    schema: Schema
    plugin_key: str | None = None
    plugin_kind: str | None = None
    required: bool = False


CORE_SECTIONS: dict[str, Section] = {
    s.name: s
    for s in [
        Section(
            "surface",
            "The part surface S(u, v). `kind` selects the surface plugin; its options follow.",
            Schema([Option("kind", STRING, "Surface plugin name, e.g. `expression`.", REQUIRED)]),
            plugin_key="kind",
            plugin_kind="surface",
            required=True,
        ),
        Section(
            "region",
            "The part of the parametric domain to machine. Default: the whole domain "
            "(or the trimming loops of a CAD face).",
            Schema(
                [
                    Option("outer", LOOP, "Outer boundary: a loop of [u, v] points."),
                    Option("holes", LOOPS, "Keep-out loops (pockets, islands) inside the outer loop.", []),
                    Option("dxf", PATH, "A DXF file of closed loops in (u, v), instead of outer/holes."),
                    Option(
                        "open_holes",
                        BOOLEAN,
                        "Treat the holes as open air (through holes): tracks may cross them and the verifier does "
                        "not check them. Default: holes are keep-out, and no tool pose may finish their surface.",
                        False,
                    ),
                    Option(
                        "corners",
                        ListOf(POINT2, length=4),
                        "Four points of the outer loop where boundary-conforming grids put their corners "
                        "(default: the four sharpest turns).",
                    ),
                ],
                check=_check_region,
            ),
        ),
        Section(
            "cutter",
            "The milling cutter. `kind` selects the cutter plugin (flat, ball, bull...).",
            Schema([Option("kind", STRING, "Cutter plugin name: `flat`, `ball` or `bull`.", REQUIRED)]),
            plugin_key="kind",
            plugin_kind="cutter",
            required=True,
        ),
        Section(
            "tolerance",
            "Machining tolerances.",
            Schema(
                [
                    Option("scallop", NUMBER, "Largest allowed scallop height h.", REQUIRED, unit="mm", gt=0),
                    Option(
                        "strip",
                        STRING,
                        "How far apart neighbouring tracks may be: `swept` checks the local strip model "
                        "(the paper's, from the curvature at the contact point) against the tool swept along "
                        "a straight pass over the true surface and narrows it where the sweep cuts less; "
                        "`local` uses the local model alone.",
                        "swept",
                        choices=["swept", "local"],
                    ),
                    Option(
                        "chord",
                        NUMBER,
                        "Largest deviation of a straight tool move from the surface (default: scallop / 20). "
                        "The verifier accepts gouges up to this depth, which straight moves over convex "
                        "surfaces cause by design.",
                        unit="mm",
                        gt=0,
                    ),
                    Option(
                        "kinematic",
                        NUMBER,
                        "Largest deviation of the real tool-tip path from the straight CL segment "
                        "when the controller interpolates joints (default: a quarter of the scallop "
                        "tolerance: away from the surface it adds to the scallop); towards the surface "
                        "the gouge tolerance bounds it.",
                        unit="mm",
                        gt=0,
                    ),
                ]
            ),
            required=True,
        ),
        Section(
            "orientation",
            "Tool orientation relative to the local feed direction and surface normal. `policy` selects "
            "the orientation plugin (a dressup between path and post); its options follow.",
            Schema(
                [
                    Option("policy", STRING, "Orientation plugin name, e.g. `gouge-free`.", "gouge-free"),
                    Option(
                        "lead",
                        NUMBER,
                        "Default inclination (lead) angle lambda0 about the cross-feed axis. The tool leans "
                        "at max(lead, lambda_min) where lambda_min avoids gouging; the paper recommends a "
                        "small non-zero lead.",
                        1.0,
                        unit="deg",
                    ),
                    Option("tilt", NUMBER, "Tilt angle omega about the surface normal.", 0.0, unit="deg", gt=-90, lt=90),
                    Option(
                        "fixed_lead",
                        BOOLEAN,
                        "Use `lead` exactly everywhere (an error where it would gouge) instead of max(lead, lambda_min).",
                        False,
                    ),
                    Option(
                        "gouge_tolerance",
                        NUMBER,
                        "Deepest allowed penetration of the tool body into the surface: a pose may use 70 % "
                        "of it, the machine's interpolation between blocks the other 30 % (default: scallop / 20).",
                        unit="mm",
                        gt=0,
                    ),
                ],
                check=_check_orientation,
            ),
            plugin_key="policy",
            plugin_kind="orientation",
        ),
        Section(
            "grid",
            "The curvilinear grid of cutter-contact points. `generator` selects the grid plugin.",
            Schema(
                [
                    Option("generator", STRING, "Grid plugin name: `iso-parametric`, `winslow` or `harmonic`.", "harmonic"),
                    Option(
                        "shape",
                        ListOf(INTEGER, length=2),
                        "Fix the node count [n_u, n_v] (no adaptation of the count).",
                        ge=2,
                    ),
                ]
            ),
            plugin_key="generator",
            plugin_kind="grid",
        ),
        Section(
            "path",
            "The tool-path strategy. `strategy` selects the path plugin.",
            Schema([Option("strategy", STRING, "Path plugin name, e.g. `csfc` or `zigzag`.", "csfc")]),
            plugin_key="strategy",
            plugin_kind="path",
        ),
        Section(
            "machine",
            "The five-axis machine. `model` selects a machine plugin (or a machine TOML file).",
            Schema(
                [
                    Option(
                        "model",
                        STRING,
                        "Machine model name (`csfc plugins` lists them), or a machine TOML file "
                        '(short for `model = "file"`, `file = ...`).',
                        "xyzac-trt",
                    )
                ]
            ),
            plugin_key="model",
            plugin_kind="machine",
        ),
        Section(
            "post",
            "Programs to write and the process data they carry.",
            Schema(
                [
                    Option("formats", ListOf(STRING), "Postprocessor names, one program each.", ["linuxcnc"]),
                    Option("feed", NUMBER, "Cutting feed rate.", 1000.0, unit="mm/min", gt=0),
                    Option("plunge_feed", NUMBER, "Feed rate of plunge and retract moves.", 300.0, unit="mm/min", gt=0),
                    Option(
                        "rotary_feed",
                        NUMBER,
                        "Feed rate of moves that only turn the rotary axes.",
                        3600.0,
                        unit="deg/min",
                        gt=0,
                    ),
                    Option(
                        "rapid_feed",
                        NUMBER,
                        "Rapid traverse rate (G0) of the machine, for the machining-time estimate.",
                        10000.0,
                        unit="mm/min",
                        gt=0,
                    ),
                    Option(
                        "acceleration",
                        NUMBER,
                        "Largest path acceleration of the machine, for the machining-time estimate.",
                        500.0,
                        unit="mm/s^2",
                        gt=0,
                    ),
                    Option(
                        "corner_tolerance",
                        NUMBER,
                        "Largest distance of the blended path from a corner (junction deviation), for the "
                        "machining-time estimate: the speed through a corner is limited by the acceleration "
                        "on the blending arc; 0 stops at every corner.",
                        0.01,
                        unit="mm",
                        ge=0,
                    ),
                    Option("spindle", NUMBER, "Spindle speed.", 12000.0, unit="rpm", gt=0),
                    Option("units", STRING, "Length unit of the programs: `mm` (G21) or `inch` (G20).", "mm",
                           choices=["mm", "inch"]),
                    Option("work_offset", STRING, "Work offset (fixture) the programs select: G54 ... G59 "
                           "(Heidenhain: preset 1 ... 6 by `CYCL DEF 247`).", "G54",
                           choices=[f"G{n}" for n in range(54, 60)]),
                    Option("coolant", STRING, "Coolant: `flood` (M8), `mist` (M7) or `off`.", "flood",
                           choices=["flood", "mist", "off"]),
                    Option(
                        "smoothing_tolerance",
                        NUMBER,
                        "Path tolerance of the controller's smoothing mode (LinuxCNC `G64 P`, Heidenhain "
                        "`CYCL DEF 32`, Sinumerik `CYCLE832`, Fanuc `G05.1 Q1` when `fanuc_smoothing` is on); "
                        "default: the chord tolerance.",
                        unit="mm",
                        gt=0,
                    ),
                    Option("fanuc_smoothing", BOOLEAN, "Fanuc: AI contour control `G05.1 Q1` (off: G64 only).", False),
                    Option(
                        "approach",
                        STRING,
                        "How the tool reaches each cut from the rapid plane: rapid down to `approach_height` "
                        "above the entry, then a `ramp` (straight, at `ramp_angle`, along the cut's direction), "
                        "a tangent quarter `arc`, or a straight `plunge`, at the plunge feed.",
                        "ramp",
                        choices=["ramp", "arc", "plunge"],
                    ),
                    Option("approach_height", NUMBER, "Height above the entry point where the approach starts.",
                           2.0, unit="mm", gt=0),
                    Option("ramp_angle", NUMBER, "Descent angle of a ramp approach.", 30.0, unit="deg", gt=0, le=90),
                    Option("tool_number", INTEGER, "Tool number for the tool change.", 1, ge=0),
                    Option("program_number", INTEGER, "Program number (Fanuc O-word, Heidenhain name).", 1000, ge=0),
                ]
            ),
        ),
        Section(
            "verify",
            "Virtual machining of the result at the end of `csfc run` (and in `csfc verify`). "
            "`verifier` selects the verifier plugin; its options follow.",
            Schema(
                [
                    Option("verifier", STRING, "Verifier plugin name.", "nbuffer"),
                    Option("enabled", BOOLEAN, "Verify at the end of `csfc run` (same as omitting --no-verify).", True),
                    Option("joint_space", BOOLEAN, "Also machine the motion of the first machine program as its "
                           "controller makes it (joints interpolated linearly, mapped through the machine's forward "
                           "kinematics); the verdict includes its scallop, gouge and deviation.", True),
                ]
            ),
            plugin_key="verifier",
            plugin_kind="verifier",
        ),
        Section(
            "output",
            "What `csfc run` writes besides the tool path.",
            Schema(
                [
                    Option("name", STRING, "Base name of the written programs (default: the job file's stem)."),
                    Option("plots", BOOLEAN, "Write PNG plots of the grid and the path.", True),
                    Option("stl", BOOLEAN, "Also write `machined.stl`: the surface as virtual machining left it "
                           "(binary STL in mm, triangles over the region only, normals away from the material), "
                           "for a mesh viewer. Written by runs that verify; two 50-byte triangles per surface sample.",
                           False),
                ]
            ),
        ),
        Section(
            "limits",
            "The largest job csfc starts: estimated before the grid is made (grid nodes, CL poses, "
            "peak memory); a job over a limit is refused at once with the estimate.",
            Schema(
                [
                    Option("max_nodes", NUMBER, "Largest estimated grid-node count.", 5e6, gt=0),
                    Option("max_poses", NUMBER, "Largest estimated CL-pose count.", 2e7, gt=0),
                    Option(
                        "max_memory_mb",
                        NUMBER,
                        "Largest estimated peak memory (default: half of this machine's RAM).",
                        unit="MB",
                        gt=0,
                    ),
                ]
            ),
        ),
        Section(
            "compare",
            "The matrix `csfc compare` runs: every grid generator with every path strategy.",
            Schema(
                [
                    Option("grids", ListOf(STRING, min_length=1), "Grid generators (default: all installed)."),
                    Option("strategies", ListOf(STRING, min_length=1), "Path strategies (default: all installed)."),
                    Option("processes", INTEGER, "Cells run in parallel processes (default: one per core; 1: in this process).", ge=1),
                    Option(
                        "grid_options",
                        TABLE,
                        "Grid options per generator or per cell: a table of tables keyed by a generator name "
                        '(`harmonic = { direction = "v" }`) or a cell `"<grid>-<strategy>"` (wins over the '
                        "generator's). A cell's grid has these, plus the job's `[grid]` options when the job "
                        "names the same generator. Cells whose grids agree share one grid.",
                    ),
                    Option(
                        "path_options",
                        TABLE,
                        "Path options per strategy or per cell, like `grid_options` "
                        '(e.g. `zigzag = { direction = "v" }`).',
                    ),
                ]
            ),
        ),
    ]
}


def section_default(section: str, key: str) -> Any:
    """The default of a core job-file key, e.g. ``section_default("machine", "model")``.

    Plugins and stages that need a default read it here instead of repeating it.

    >>> section_default("post", "program_number")
    1000
    """
    return CORE_SECTIONS[section].schema.defaults()[key]


@dataclass
class Job:
    """A validated job: one dict of converted options per section."""

    source: str
    base_dir: Path
    name: str
    sections: dict[str, dict[str, Any]]
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.sections[section]

    def plugin_name(self, section: str) -> str:
        key = CORE_SECTIONS[section].plugin_key
        assert key is not None
        return self.sections[section][key]

    def plugin_options(self, section: str) -> dict[str, Any]:
        """The section's options without the core keys (what the plugin reads)."""
        core = set(CORE_SECTIONS[section].schema.names())
        return {k: v for k, v in self.sections[section].items() if k not in core}

    def with_overrides(self, registry: Registry, **sections: dict[str, Any]) -> "Job":
        """A new job with some sections' raw keys replaced (for compare/sweeps)."""
        raw = {k: dict(v) if isinstance(v, dict) else v for k, v in self.raw.items()}
        for name, values in sections.items():
            raw.setdefault(name, {}).update(values)
        return validate_job(raw, source=self.source, base_dir=self.base_dir, registry=registry, name=self.name)

    @property
    def scallop(self) -> float:
        return self.sections["tolerance"]["scallop"]

    @property
    def kinematic_tolerance(self) -> float:
        value = self.sections["tolerance"]["kinematic"]
        return value if value is not None else KINEMATIC_SHARE * self.scallop

    @property
    def gouge_tolerance(self) -> float:
        value = self.sections["orientation"]["gouge_tolerance"]
        return value if value is not None else self.scallop / 20.0

    @property
    def chord_tolerance(self) -> float:
        chord = self.sections["tolerance"]["chord"]
        return chord if chord is not None else self.scallop / 20.0


def read_toml_file(path: str | Path, what: str = "job file") -> tuple[dict[str, Any], str]:
    """Read and parse a TOML input file: (table, source); errors name ``path`` as the user wrote it."""
    source = str(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{what} not found", source=source) from None
    except IsADirectoryError:
        raise InputError(f"is a folder, not a {what}", source=source) from None
    except OSError as exc:
        raise InputError(f"cannot read {what}: {exc.strerror}", source=source) from None
    return parse_toml(data, source=source, what=what), source


def parse_toml(data: bytes | str, *, source: str, what: str = "job file") -> dict[str, Any]:
    """Parse TOML text, with the size limit and one-line errors of every csfc input."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    if len(data) > MAX_JOB_BYTES:
        raise InputError(f"{what} is larger than {MAX_JOB_BYTES // (1024 * 1024)} MiB", source=source)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text", source=source) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", source=source) from None


def load_job(path: str | Path, registry: Registry) -> Job:
    """Read and validate a job file; errors name ``path`` as the user wrote it."""
    raw, source = read_toml_file(path)
    p = Path(path)
    return validate_job(raw, source=source, base_dir=p.resolve().parent, registry=registry, name=p.stem)


def load_job_text(data: bytes | str, *, source: str, base_dir: Path, registry: Registry, name: str = "job") -> Job:
    """Parse and validate job TOML given as text or bytes."""
    raw = parse_toml(data, source=source)
    return validate_job(raw, source=source, base_dir=base_dir, registry=registry, name=name)


def validate_job(raw: dict[str, Any], *, source: str, base_dir: Path, registry: Registry, name: str = "job") -> Job:
    """Validate parsed TOML against the core sections and the plugins' schemas."""
    for key, value in raw.items():
        if key not in CORE_SECTIONS:
            hint = _did_you_mean(key, CORE_SECTIONS)
            raise InputError(f"unknown section{hint}", source=source, field=key)
        if not isinstance(value, dict):
            raise InputError(f"must be a table ([{key}]), got {type(value).__name__}", source=source, field=key)
    _refuse_removed_keys(raw, source)
    sections: dict[str, dict[str, Any]] = {}
    for section in CORE_SECTIONS.values():
        table = raw.get(section.name)
        if table is None:
            if section.required:
                raise InputError(f"section [{section.name}] is required", source=source, field=section.name)
            table = {}
        sections[section.name] = _validate_section(section, table, source, base_dir, registry, present=section.name in raw)
    _check_formats(sections["post"]["formats"], registry, source)
    output = sections["output"]
    job_name = output["name"] or name
    return Job(source=source, base_dir=base_dir, name=job_name, sections=sections, raw=raw)


#: Keys removed from the job file: (section, key) -> what to write instead.
REMOVED_KEYS = {
    ("post", "safe_height"): "removed: the one clearance is `[path] safe_height` (the rapid plane between "
    "path pieces and the start and end of every program)",
}


def _refuse_removed_keys(raw: dict[str, Any], source: str) -> None:
    for (section, key), why in REMOVED_KEYS.items():
        if isinstance(raw.get(section), dict) and key in raw[section]:
            raise InputError(why, source=source, field=f"{section}.{key}")


def _check_formats(formats: list[str], registry: Registry, source: str) -> None:
    """Every ``[post] formats`` entry names an installed postprocessor (checked before any stage runs)."""
    known = registry.names("post")
    for k, name in enumerate(formats):
        if name not in known:
            hint = _did_you_mean(name, known)
            raise InputError(
                f"no postprocessor named {name!r}{hint} (available: {', '.join(known)})",
                source=source,
                field=f"post.formats[{k}]",
            )


def _validate_section(
    section: Section, table: dict[str, Any], source: str, base_dir: Path, registry: Registry, *, present: bool
) -> dict[str, Any]:
    schema = section.schema
    if section.name == "machine" and str(table.get("model", "")).endswith(".toml"):
        # A machine file named directly: the `file` machine plugin reads it.
        table = {**table, "model": "file", "file": table["model"]}
    if section.plugin_key is not None and section.plugin_kind is not None:
        selector = schema.validate(
            {k: v for k, v in table.items() if k == section.plugin_key},
            source=source,
            section=section.name,
        )[section.plugin_key]
        plugin_cls = _plugin_or_none(section, selector, registry, source, explicit=present)
        if plugin_cls is not None and section.plugin_kind != "example":
            schema = schema + plugin_cls.options
    return schema.validate(table, source=source, section=section.name, base_dir=base_dir)


def _plugin_or_none(section: Section, name: str, registry: Registry, source: str, *, explicit: bool) -> Any:
    """The plugin class a section selects; None when the section is absent and
    no such plugin is installed (its stage will say so if it is reached)."""
    assert section.plugin_kind is not None
    try:
        return registry.load(section.plugin_kind, name)
    except NotAvailableError as exc:
        if not explicit:
            return None
        hint = _did_you_mean(name, registry.names(section.plugin_kind))
        raise InputError(exc.reason + hint, source=source, field=f"{section.name}.{section.plugin_key}") from None
