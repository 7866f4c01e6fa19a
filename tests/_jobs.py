"""Job texts shared by the tests."""

#: A small valid job (no [grid]/[path]: those use their defaults).
BASE_JOB = """\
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
"""

#: A quick end-to-end job: a 30 x 30 mm gentle bump, coarse tolerance, iso grid, zigzag
#: (a path that passes its verdict: every sample 0.5 mm inside cut within 1.1 h).
SMALL_JOB = """\
[surface]
kind = "expression"
x = "30*u"
y = "30*v"
z = "2*exp(-((u - 0.5)**2 + (v - 0.5)**2)/0.08)"

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = 0.2

[orientation]
lead = 2.0

[grid]
generator = "iso-parametric"

[path]
strategy = "zigzag"
"""

#: A 20 x 20 mm gentle bump, coarse tolerance, iso-parametric grid: a run takes about a second.
BUMP_JOB = """\
[surface]
kind = "expression"
x = "20*u"
y = "20*v"
z = "1.5*exp(-((u - 0.5)**2 + (v - 0.4)**2)/0.1)"
u = [0.0, 1.0]
v = [0.0, 1.0]

[cutter]
kind = "flat"
radius = 3.0

[tolerance]
scallop = 0.2

[orientation]
lead = 2.0

[grid]
generator = "iso-parametric"
"""

#: Zigzag tracks along v on an iso-parametric grid as coarse as W <= T allows across them
#: (30 x 30 mm bump, flat end, lead 10 degrees): the tracks are nearly a strip width apart,
#: so the verified scallop comes close to h (about 0.89 h) and measures the strip model.
TIGHT_ZIGZAG_JOB = (
    SMALL_JOB.replace("scallop = 0.2", "scallop = 0.1")
    .replace("lead = 2.0", "lead = 10.0")
    .replace('generator = "iso-parametric"', 'generator = "iso-parametric"\ndirection = "v"')
    .replace('strategy = "zigzag"', 'strategy = "zigzag"\ndirection = "v"')
)
