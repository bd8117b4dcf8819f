"""The `fvcell` command: `fvcell run`, `fvcell mesh`, `fvcell scenes`, `fvcell benchmark`."""
from __future__ import annotations

import argparse
import logging
import sys

from .parameters import LOADS, SCHEMES, Numerics, Parameters
from .scenes import DEFAULT_SCENE, SCENES

_DEF = Numerics()


def _set(values):
    out = {}
    for item in values or []:
        if "=" not in item:
            raise SystemExit(f"fvcell: --set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fvcell", description="FiPy finite volumes for the viscous actin-myosin "
                                "cell-migration model on an evolving disk.")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene and write series.csv, run.json, fields (VTU/PVD) and PNG figures",
                       description="Run a scene. Defaults reproduce the paper's run (T = 4, tau = 1e-3, ~5000 cells).")
    r.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help=f"one of: {', '.join(SCENES)} (default {DEFAULT_SCENE})")
    r.add_argument("--t-end", type=str, default=None, help=f"end time T (default {_DEF.t_end})")
    r.add_argument("--dt", type=str, default=None, help=f"time step tau (default {_DEF.dt})")
    r.add_argument("--cells", type=str, default=None, help=f"target number of triangles (default {_DEF.cells})")
    r.add_argument("--load", choices=LOADS, default=None, help="active-stress load of D1 (default total-stress)")
    r.add_argument("--scheme", choices=SCHEMES, default=None,
                   help=f"time scheme: {', '.join(SCHEMES)} (sbdf2 = the paper's 2-SBDF, eq 3.38)")
    r.add_argument("--every", type=str, default=None, help=f"field output every N steps (default {_DEF.output_every})")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="any parameter by name: " + ", ".join(sorted(Parameters.names())))
    r.add_argument("--out", default=None, help="output folder (default runs/latest, or the --resume folder)")
    r.add_argument("--mesh", default=None, help="use this triangle mesh file (any meshio format) instead of a generated disk")
    r.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint.npz (options given here, e.g. --t-end, override)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    m = sub.add_parser("mesh", help="write a unit-disk mesh to a file meshio reads (.vtu, .msh, .xdmf, ...)")
    m.add_argument("--cells", type=int, default=_DEF.cells)
    m.add_argument("--l", type=float, default=0.8, help="radius of the vertex ring (periphery, D4)")
    m.add_argument("--out", default="disk.vtu")
    sub.add_parser("scenes", help="list the scenes")
    b = sub.add_parser("benchmark", help="time the default run's steps; write the per-step split to JSON")
    b.add_argument("--cells", type=int, default=_DEF.cells)
    b.add_argument("--steps", type=int, default=200)
    b.add_argument("--out", default="results/benchmarks/step.json")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    if args.cmd == "scenes":
        for s in SCENES.values():
            print(f"{s.name:18s} {s.description}")
        return 0
    if args.cmd == "mesh":
        from .mesh import quality, write_mesh, disk_mesh

        d = disk_mesh(args.cells, l=args.l)
        write_mesh(args.out, d)
        q = quality(d.points, d.triangles)
        print(f"wrote {args.out}: {d.n_cells} triangles, {len(d.points)} vertices, min angle {q.min_angle_deg:.1f} deg, "
              f"max angle {q.max_angle_deg:.1f} deg, min quality {q.min_quality:.3f}, {d.seconds:.2f} s")
        return 0
    if args.cmd == "benchmark":
        from .benchmark import step_benchmark

        print(step_benchmark(args.cells, args.steps, args.out))
        return 0
    from .simulation import RunError, run

    over = _set(args.set)
    for name, val in (("t_end", args.t_end), ("dt", args.dt), ("cells", args.cells), ("load", args.load),
                      ("scheme", args.scheme), ("output_every", args.every)):
        if val is not None:
            over[name] = val
    out = args.out if args.out is not None else (args.resume or "runs/latest")
    try:
        res = run(args.scene, out=out, progress=not args.quiet, command="fvcell " + " ".join(argv or sys.argv[1:]),
                  mesh=args.mesh, resume=args.resume, **over)
    except (KeyError, ValueError, FileNotFoundError) as err:
        print(f"fvcell: error: {err.args[0] if err.args else err}", file=sys.stderr)
        return 2
    except RunError as err:
        print(f"fvcell: {err}", file=sys.stderr)
        return 1
    s = res.series
    print(f"done: {len(s['t']) - 1} steps to t = {s['t'][-1]:g} in {res.wall_time:.1f} s; area {s['area'][0]:.5f} -> "
          f"{s['area'][-1]:.5f}; outputs in {out}")
    return 0
