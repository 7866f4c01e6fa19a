"""Benchmark of the ``nbuffer`` verifier on an Example-1-sized case.

Makhanov (2009) Example 1: x = 100u - 50, y = 100v - 50,
z = 10 exp(-40 (2u - 0.5 - v)^2) - 15 over the unit square (100 x 100 mm),
flat-end cutter r = 3 mm, scallop tolerance 0.1 mm. The CL path is a zig-zag
of parallel passes along v (x = const) about 5 mm apart, CL points every
0.01 in v, the tool axis along the surface normal and the tip on the CC point
(a flat end standing upright; no lead), linked by retract, rapid and plunge
moves 5 mm above the surface. The verifier runs at its default
sampling. Prints one JSON object: the verifier's report plus the case.

Run: ``python benchmarks/verify.py [--spacing MM] [--track MM]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import VerifyRequest
from csfc_core.contracts.model import Cutter, MoveKind, Toolpath
from csfc_core.contracts.region import Region
from csfc_verify.verifier import NBufferVerifier


class Unimodal(Surface):
    """The paper's Example 1 surface, with exact derivatives."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        g = 2.0 * u - 0.5 - v
        e = 10.0 * np.exp(-40.0 * g * g)
        dz_dg = -80.0 * g * e
        d2z_dg2 = (-80.0 + 6400.0 * g * g) * e
        o, hundred = np.zeros_like(u), np.full_like(u, 100.0)
        S = np.stack([100.0 * u - 50.0, 100.0 * v - 50.0, e - 15.0], -1)
        Su = np.stack([hundred, o, 2.0 * dz_dg], -1)
        Sv = np.stack([o, hundred, -dz_dg], -1)
        Suu = np.stack([o, o, 4.0 * d2z_dg2], -1)
        Suv = np.stack([o, o, -2.0 * d2z_dg2], -1)
        Svv = np.stack([o, o, d2z_dg2], -1)
        return Derivatives(S, Su, Sv, Suu, Suv, Svv)


def zigzag(surface: Surface, track_mm: float, point_step: float = 0.01, clearance: float = 5.0) -> Toolpath:
    """Passes along v at u = const; between passes the tool retracts by
    ``clearance`` along its axis, moves rapidly and plunges again."""
    n_tracks = int(round(100.0 / track_mm)) + 1
    us = np.linspace(0.0, 1.0, n_tracks)
    vs = np.linspace(0.0, 1.0, int(round(1.0 / point_step)) + 1)
    tips, axes, kinds = [], [], []
    for k, u in enumerate(us):
        track = np.column_stack([np.full_like(vs, u), vs if k % 2 == 0 else vs[::-1]])
        points = surface.point(track[:, 0], track[:, 1])
        normals = surface.normal(track[:, 0], track[:, 1])
        above = points[0] + clearance * normals[0]
        tips += [above, *points, points[-1] + clearance * normals[-1]]
        axes += [normals[0], *normals, normals[-1]]
        kinds += [MoveKind.RAPID, MoveKind.PLUNGE] + [MoveKind.FEED] * (len(vs) - 1) + [MoveKind.RETRACT]
    tips, axes = np.array(tips), np.array(axes)
    n = len(tips)
    return Toolpath(uv=np.full((n, 2), np.nan), points=tips, normals=axes, feed=np.zeros((n, 3)),
                    kinds=np.array(kinds, np.int8), axes=axes, tips=tips)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing", type=float, default=None, help="sample spacing (mm); default: the verifier's")
    parser.add_argument("--track", type=float, default=5.0, help="distance between passes (mm)")
    args = parser.parse_args()
    surface = Unimodal()
    path = zigzag(surface, args.track)
    options = {} if args.spacing is None else {"spacing": args.spacing}
    request = VerifyRequest(surface, Region.whole_domain(surface.domain), Cutter("flat", 3.0), path, 0.1, options)
    clock, cpu = time.perf_counter(), time.process_time()
    report = NBufferVerifier().verify(request)
    wall, cpu = time.perf_counter() - clock, time.process_time() - cpu
    case = {"case": "example1-zigzag", "track_mm": args.track, "cl_points": len(path), "wall_s": wall, "cpu_s": cpu}
    print(json.dumps({**case, **report}, indent=2))


if __name__ == "__main__":
    main()
