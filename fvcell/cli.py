"""The `fvcell` command: `fvcell run`, `fvcell sweep`, `fvcell movie`, `fvcell mesh`, `fvcell scenes`."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .parameters import LOADS, MAX_CELLS, MIN_CELLS, PAPER_STEPPING, SCHEMES, Numerics, Parameters, parse_assignments
from .scenes import DEFAULT_SCENE, SCENES

_DEF = Numerics()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fvcell", description="FiPy finite volumes for the viscous actin-myosin "
                                "cell-migration model on an evolving disk.")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene and write series.csv, run.json, fields (VTU/PVD) and PNG figures",
                       description="Run a scene: the paper's (T = 4, ~5000 cells) by default, with error-controlled "
                       "time steps (rtol 1e-3, scheme sbdf2-newton): the best accuracy per second measured on both "
                       "paper scenes. --paper-stepping takes the paper's fixed step instead.")
    r.add_argument("scene", nargs="?", default=None, help=f"one of: {', '.join(SCENES)} (default {DEFAULT_SCENE}; "
                   "with --resume, the run's own)")
    r.add_argument("--t-end", type=str, default=None, help=f"end time T (default {_DEF.t_end:g})")
    r.add_argument("--cells", type=str, default=None, help=f"target number of triangles, {MIN_CELLS} to {MAX_CELLS} "
                   f"(default {_DEF.cells}); a doubling of cells costs about 1.9x a step up to 20000 and 2.2-2.6x "
                   "above (docs/performance.md), and the spatial error falls as 1/cells")
    r.add_argument("--load", choices=LOADS, default=None, help="active-stress load (decision D1 of docs/model.md; "
                   "default total-stress)")
    r.add_argument("--rtol", type=str, default=None,
                   help=f"relative tolerance of the error-controlled steps, 1e-10 to 0.1 (default {_DEF.rtol:g}); a "
                   "tenth of it costs about 2-3x the steps; 0: fixed steps of --dt")
    r.add_argument("--dt", type=str, default=None, help=f"the fixed step tau with --rtol 0 or --paper-stepping; with "
                   f"error-controlled steps the first step's cap (default {_DEF.dt:g})")
    r.add_argument("--paper-stepping", action="store_true",
                   help="the paper's time stepping: its 2-SBDF (sbdf2, eqs 3.38-3.40) at the fixed step --dt "
                   f"(default {_DEF.dt:g}); on the paper's scene about 4x the default's wall time for twice its area "
                   "error (docs/performance.md)")
    r.add_argument("--scheme", choices=SCHEMES, default=None,
                   help=f"time scheme (default {_DEF.scheme}): sbdf2 = the paper's 2-SBDF, reactions explicit, stable "
                   "only below tau ~ 2e-3; sbdf2-stiff: decay and G-actin coupling implicit; sbdf2-newton: also the "
                   "feedback linearised, the only one accurate at the steps the controller takes")
    r.add_argument("--atol", type=str, default=None, help=f"absolute tolerance of error-controlled steps (default "
                   f"{_DEF.atol:g})")
    r.add_argument("--dt-max", type=str, default=None, help=f"largest error-controlled step (default {_DEF.dt_max:g}: "
                   "larger steps in the slow phase move the later switch of the periphery's actin; 0.1 leaves the "
                   "actin mass ~4x further off)")
    r.add_argument("--every", type=str, default=None, help=f"field output every N steps (default {_DEF.output_every})")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="any parameter by name: " + ", ".join(sorted(Parameters.names())))
    r.add_argument("--out", default=None, help="output folder (default: a new folder runs/SCENE-DATE-TIME, with "
                   "runs/latest pointing to it; with --resume, the run's folder). A folder holding another run's "
                   "files is refused unless --overwrite")
    r.add_argument("--overwrite", action="store_true",
                   help="remove the files of the run already in --out (only fvcell's own files) before starting")
    r.add_argument("--mesh", default=None, help="use this triangle mesh file (any meshio format) instead of a generated "
                   "disk; it must pass the step's shape check (quality >= 0.05) at t = 0")
    r.add_argument("--smooth-mesh", action="store_true", help="with --mesh: move its interior vertices (boundary "
                   "kept) to improve badly shaped cells before the run")
    r.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint.npz; only --t-end (not shorter), --every and "
                   "--set checkpoint_every=N may change")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--no-figures", action="store_true", help="write no PNG figures (they take ~2 s at the end)")
    m = sub.add_parser("mesh", help="write a unit-disk mesh to a file meshio reads (.vtu, .vtk, .msh, ...)")
    m.add_argument("--cells", type=str, default=str(_DEF.cells),
                   help=f"target number of triangles, {MIN_CELLS} to {MAX_CELLS} (default {_DEF.cells})")
    m.add_argument("--l", type=str, default="0.8", help="radius of the vertex ring (periphery, D4), 0.05 <= l <= 1 - h/2 "
                   "(h the mesh spacing: 0.98 at 5000 cells)")
    m.add_argument("--out", default="disk.vtu", help="output file; the format follows the extension (meshio: .vtu, "
                   ".vtk, .msh, ...; .xdmf needs h5py)")
    sub.add_parser("scenes", help="list the scenes")
    from .movie import add_command as add_movie_command

    add_movie_command(sub)   # `fvcell movie RUN` (fvcell/movie.py)
    from .sweep_cli import add_parser as add_sweep   # `fvcell sweep`: its options live in fvcell/sweep_cli.py

    add_sweep(sub)
    return p


class InputError(ValueError):
    """Bad command-line input: printed as one line, exit status 2."""


def _number(option, text, kind=float):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{option} {text!r}: not a number") from None
    if kind is int:
        if not (v == v and abs(v) != float("inf")) or v != int(v):
            raise InputError(f"{option} {text!r}: not an integer")
        return int(v)
    return v


def _check_mesh_out(path) -> str:
    """`fvcell mesh --out PATH`: the folder must exist and be writable, the extension one meshio writes."""
    import os
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        raise InputError(f"--out {path}: is a folder; give a file name such as {p / 'disk.vtu'}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise InputError(f"--out {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise InputError(f"--out {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"--out {path}: folder {parent} is not writable")
    from .mesh import check_writable_format

    try:
        check_writable_format(p, source=f"--out {path}")
    except ValueError as err:
        raise InputError(str(err)) from None
    return str(p)


def _mesh_cmd(args) -> int:
    from .mesh import disk_mesh, quality, ring_range, write_mesh

    cells = _number("--cells", args.cells, int)
    if not (MIN_CELLS <= cells <= MAX_CELLS):
        raise InputError(f"--cells {args.cells}: out of range: allowed {MIN_CELLS} <= cells <= {MAX_CELLS}")
    ell = _number("--l", args.l)
    lo, hi = ring_range(cells)
    if not (lo <= ell <= hi):
        raise InputError(f"--l {args.l}: out of range for {cells} cells: allowed {lo:g} <= l <= {hi:.4f} "
                         "(1 - h/2, h the mesh spacing)")
    out = _check_mesh_out(args.out)
    d = disk_mesh(cells, l=ell)
    write_mesh(out, d)
    q = quality(d.points, d.triangles)
    print(f"wrote {out}: {d.n_cells} triangles, {len(d.points)} vertices, min angle {q.min_angle_deg:.1f} deg, "
          f"max angle {q.max_angle_deg:.1f} deg, min quality {q.min_quality:.3f}, {d.seconds:.2f} s")
    return 0


# The options of `fvcell run` that set a parameter: parameter -> (option, argparse destination).
_OPTIONS = {"t_end": ("--t-end", "t_end"), "dt": ("--dt", "dt"), "cells": ("--cells", "cells"),
            "load": ("--load", "load"), "scheme": ("--scheme", "scheme"), "output_every": ("--every", "every"),
            "rtol": ("--rtol", "rtol"), "atol": ("--atol", "atol"), "dt_max": ("--dt-max", "dt_max")}


def _run_overrides(args) -> dict:
    """The parameters `fvcell run`'s options and --set give, each from one place only: a name set
    twice (an option and --set, --set twice, or --paper-stepping and what it fixes) is refused,
    naming both."""
    over = parse_assignments(args.set)
    given = {k: f"--set {k}={v}" for k, v in over.items()}
    for name, (option, dest) in _OPTIONS.items():
        val = getattr(args, dest)
        if val is None:
            continue
        if name in over:
            raise InputError(f"{option} {val} and {given[name]}: the parameter {name!r} is given twice; give it once")
        over[name], given[name] = val, f"{option} {val}"
    if args.paper_stepping:
        for name, val in PAPER_STEPPING.items():
            if name in over:
                raise InputError(f"--paper-stepping and {given[name]}: --paper-stepping sets {name} = {val}")
            over[name] = val
    return over


def _check_mesh_file(path):
    """`--mesh PATH`: readable, triangles only, a disk-like triangulation (before any work)."""
    from .mesh import read_mesh, validate_triangulation

    src = f"--mesh {path}"
    validate_triangulation(*read_mesh(path, source=src), source=src)


def main(argv=None) -> int:
    try:
        return _main(argv)
    except InputError as err:
        print(f"fvcell: error: {err}", file=sys.stderr)
        return 2


def _main(argv=None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    if args.cmd == "scenes":
        for s in SCENES.values():
            print(f"{s.name:18s} {s.description}")
        return 0
    if args.cmd == "mesh":
        return _mesh_cmd(args)
    if args.cmd == "movie":
        from .movie import command

        return command(args)
    if args.cmd == "sweep":
        from .sweep_cli import main as sweep_main

        return sweep_main(args, argv)
    from . import output
    from .simulation import RunError, run

    link = None
    try:
        over = _run_overrides(args)
        if args.scene is not None and args.scene not in SCENES:
            from .scenes import get_scene

            get_scene(args.scene)   # KeyError with the closest name
        if args.mesh is not None and args.resume is None:
            if "cells" in over:
                raise InputError(f"--cells with --mesh {args.mesh}: the mesh file fixes the cells; give one of them")
            _check_mesh_file(args.mesh)
        elif args.smooth_mesh:
            raise InputError("--smooth-mesh without --mesh: it improves a mesh file; generated disks need none")
        if args.resume is not None:
            out = args.out   # None: the run's own folder; anything else is refused by run()
        elif args.out is not None:
            out = args.out
        else:
            link = Path("runs") / "latest"
            out = output.new_run_folder("runs", args.scene or DEFAULT_SCENE)
        res = run(args.scene, out=out, progress=not args.quiet, command="fvcell " + " ".join(argv or sys.argv[1:]),
                  mesh=args.mesh, smooth_mesh=args.smooth_mesh, resume=args.resume, overwrite=args.overwrite,
                  link_latest=link, figures=not args.no_figures, **over)
    except (KeyError, ValueError, FileNotFoundError) as err:
        print(f"fvcell: error: {err.args[0] if err.args else err}", file=sys.stderr)
        return 2
    except RunError as err:
        print(f"fvcell: {err}", file=sys.stderr)
        return 1
    s, st = res.series, res.stepping
    rej = f" ({st['rejected']} rejected, {st['failed']} failed and retried)" if st.get("adaptive") else ""
    print(f"done: {len(s['t']) - 1} steps{rej} to t = {s['t'][-1]:g} in {res.wall_time:.1f} s; area {s['area'][0]:.5f} -> "
          f"{s['area'][-1]:.5f}; outputs in {res.out}" + (f" ({link} points there)" if link else ""))
    return 0
