"""`python -m validation SUBCOMMAND ...`: cross-method validation studies.

    python -m validation compare SCENE [--cells N] [--dt DT] [--t-end T] [--window T0 T1] [--load L]
                                       [--set NAME=VALUE ...] [--out DIR]
    python -m validation refine SCENE [--levels K] [--t-end T] [--window T0 T1] [--load L] [--out DIR]

Sub-commands live in SUBCOMMANDS: name -> (help, add_arguments(parser), main(args, argv) -> int).
To add one (e.g. `work-precision`, `stability`), write a module with those two functions and add a
line to SUBCOMMANDS (or call `register`); nothing else here needs to change. Building the parser
imports each module, so keep their top-level imports light (the solvers are imported inside
functions).
"""
from __future__ import annotations

import sys


def _compare():
    from . import compare

    return compare


def _refine():
    from . import refine

    return refine


def _work_precision():
    from . import work_precision

    return work_precision


def _stability():
    from . import stability

    return stability


def _error_budget():
    from . import error_budget

    return error_budget


def _claims():
    from . import claims_cli

    return claims_cli


# name -> (one-line help, loader returning a module with add_arguments(parser) and main(args, argv))
SUBCOMMANDS = {
    "compare": ("FV against FEM at matched settings: windowed curve differences, Markdown report, PNG",
                _compare),
    "refine": ("both methods at 3-4 resolutions (h and dt refined together): observed orders, FV-FEM gap",
               _refine),
    "work-precision": ("error of area and actin mass against wall time over a mesh x dt ladder, fvcell and FEM "
                       "(parallel runs through a concurrent.futures Executor)", _work_precision),
    "stability": ("largest stable tau by bisection for rho_tot 5/10/16 and each time scheme, beside the D7 "
                  "prediction", _stability),
    "claims": ("the paper's claims as numbers, both methods: expansion against rho_tot, the shrink threshold (brentq), "
               "contraction against eta1, the events after t = 2, the polarized speed", _claims),
    "error-budget": ("the area rate's error at t = 0 against the exact solution, split into the boundary vertices' "
                     "reconstruction and the solve, with a quadratic-boundary what-if", _error_budget),
}


def register(name: str, help: str, loader) -> None:
    """Add a sub-command: `loader()` returns an object with add_arguments(parser) and main(args, argv)."""
    if name in SUBCOMMANDS:
        raise ValueError(f"sub-command {name!r} already registered")
    SUBCOMMANDS[name] = (help, loader)


def parser():
    import argparse

    p = argparse.ArgumentParser(prog="python -m validation",
                                description="Cross-method validation of fvcell against the FEM reference.")
    sub = p.add_subparsers(dest="cmd", required=True)
    for name, (help, loader) in SUBCOMMANDS.items():
        mod = loader()
        sp = sub.add_parser(name, help=help, description=(mod.__doc__ or help).split("\n\n")[0])
        mod.add_arguments(sp)
        sp.set_defaults(_main=mod.main)
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser().parse_args(argv)
    try:
        return int(args._main(args, argv) or 0)
    except (KeyError, ValueError) as err:   # bad input (a parameter, an option): one line, exit 2
        print(f"python -m validation: error: {err.args[0] if err.args else err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
