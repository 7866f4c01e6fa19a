"""The built-in example jobs: the three examples of Makhanov (2009).

``unimodal`` is the paper's Example 1 exactly. The paper gives no data for
Examples 2 and 3, so ``pocket`` and ``blade`` are jobs of the same kind,
defined here from closed-form curves (loops are written out as TOML arrays so
the job a user prints is the job that runs).
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon, box

from csfc_core.contracts.interfaces import ExampleJob


def _loop_toml(points: np.ndarray) -> str:
    rows = ", ".join(f"[{u:.5f}, {v:.5f}]" for u, v in points)
    return f"[{rows}]"


UNIMODAL = """\
# Makhanov (2009), Example 1: a unimodal surface with an exponential ridge along
# the line 2u - 0.5 - v = 0. Flat-end cutter r = 3 mm, scallop tolerance 0.1 mm.
[surface]
kind = "expression"
x = "100*u - 50"
y = "100*v - 50"
z = "10*exp(-40*(2*u - 0.5 - v)**2) - 15"
u = [0.0, 1.0]
v = [0.0, 1.0]

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = 0.1

[orientation]
lead = 1.0      # deg; the paper does not state its default inclination
tilt = 0.0

[grid]
generator = "harmonic"

[path]
strategy = "csfc"

# The paper's Table 1 (iso-parametric and harmonic grids x vertical zigzag and
# CSFC) plus the other built-in generators and strategies, iso-scallop (tracks
# offset by the local strip width, not a grid's lines) the baseline to beat. Each grid follows
# its path: a zigzag's (tracks along v, the paper's "vertical") is constrained
# across its tracks only, a space-filling curve's in both families.
[compare]
grids = ["iso-parametric", "harmonic", "winslow"]
strategies = ["zigzag", "csfc", "adaptive-sfc", "spiral", "hilbert", "iso-scallop"]

[compare.path_options]
zigzag = { direction = "v" }
"iso-scallop" = { direction = "v" }
"""


def _pocket_text() -> str:
    t = np.linspace(0.0, 2.0 * np.pi, 97)[:-1]
    radius = 0.40 + 0.05 * np.sin(3 * t) + 0.03 * np.cos(5 * t + 0.4)
    blob = Polygon(np.column_stack([0.5 + radius * np.cos(t), 0.5 + radius * np.sin(t)]))
    outer = blob.intersection(box(0.0, 0.0, 0.84, 1.0))  # the straight cut-off
    outer_pts = np.asarray(outer.exterior.coords)[:-1]
    s = np.linspace(0.0, 2.0 * np.pi, 33)[:-1]
    island1 = np.column_stack([0.36 + 0.08 * np.cos(s), 0.58 + 0.06 * np.sin(s)])
    c, d = np.cos(0.6), np.sin(0.6)
    ex, ey = 0.06 * np.cos(s), 0.09 * np.sin(s)
    island2 = np.column_stack([0.60 + c * ex - d * ey, 0.36 + d * ex + c * ey])
    return f"""\
# Makhanov (2009), Example 2 kind: pocket milling of a freeform surface with a
# curved irregular boundary, a straight cut-off and two islands.
# Flat-end cutter r = 3 mm, scallop tolerance 0.05 mm.
[surface]
kind = "expression"
x = "120*u - 60"
y = "100*v - 50"
z = "6*sin(3*u)*cos(2.5*v) + 4*exp(-8*((u - 0.6)**2 + (v - 0.4)**2)) - 20"

[region]
outer = {_loop_toml(outer_pts)}
holes = [
  {_loop_toml(island1)},
  {_loop_toml(island2)},
]

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = 0.05

[grid]
generator = "harmonic"

[path]
strategy = "csfc"
"""


def _blade_text() -> str:
    u = np.linspace(0.0, 1.0, 41)
    fracture = 0.60 + 0.05 * np.sin(3.0 * np.pi * u) + 0.04 * u  # the broken edge
    outer = np.vstack([np.column_stack([u, fracture]), [[1.0, 1.0], [0.0, 1.0]]])
    return f"""\
# Makhanov (2009), Example 3 kind: restoring the broken tip of a twisted,
# cambered impeller blade. The region is bounded by the fracture line.
# Ball-end cutter r = 3 mm, scallop tolerance 0.05 mm.
[surface]
kind = "expression"
# chord 50 mm, span 80 mm, camber 6 mm decreasing to 4.2 mm at the tip, 0.5 rad twist
x = "(50*u - 25)*cos(0.5*v) - 6*sin(pi*u)*(1 - 0.3*v)*sin(0.5*v)"
y = "80*v"
z = "(50*u - 25)*sin(0.5*v) + 6*sin(pi*u)*(1 - 0.3*v)*cos(0.5*v)"

[region]
outer = {_loop_toml(outer)}

[cutter]
kind = "ball"
radius = 3.0

[tolerance]
scallop = 0.05

[grid]
generator = "harmonic"

[path]
strategy = "csfc"
"""


EXAMPLES = [
    ExampleJob("unimodal", "Paper's Example 1: exponential ridge, flat r=3 mm, h=0.1 mm (Table 1).", UNIMODAL),
    ExampleJob("pocket", "Example 2 kind: curved boundary, cut-off, two islands; flat r=3, h=0.05.", _pocket_text()),
    ExampleJob("blade", "Example 3 kind: twisted blade tip repair region; ball r=3, h=0.05.", _blade_text()),
]
