"""Every value is checked wherever it comes from: the options, --set, fvcell.run(**overrides) and a
resumed run.json; a run either completes with finite series, or is refused (exit 2) or stops (exit 1)
with one line naming what is wrong; none ends in a traceback."""
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fvcell
from fvcell.cli import main
from fvcell.parameters import BOUNDS, CHOICES, PAPER_STEPPING, Parameters

# Values a user might type for any parameter: junk, the edges of double precision, signs.
NASTY = ["-1", "0", "1", "0.5", "2", "1e-3", "1e308", "-1e308", "nan", "inf", "-inf", "abc", "", "1e3.5", "True",
         "5000", "0x10", " 3 "]
NAMES = sorted(Parameters.names())
# What keeps a run cheap, unless the drawn parameter is one of these (300 cells, 3 fixed steps).
CHEAP = {"cells": "300", "t_end": "3e-4", "dt": "1e-4", "rtol": "0"}
# Valid values of the size parameters that still run in a second.
CHEAP_RANGES = {"cells": (200, 400), "t_end": (1e-4, 1e-3), "dt": (1e-4, 3e-4), "output_every": (1, 5),
                "checkpoint_every": (0, 5), "output_dt": (0.0, 3e-4), "dt_max": (1e-5, 1.0), "rtol": (1e-4, 0.1)}


def _long(name, v) -> bool:
    """True for a NASTY value of t_end that is valid and makes the run long: t_end = 5000 at the cheap
    dt is 5e7 steps, accepted (below MAX_FIXED_STEPS) and hours long, a hang rather than a test."""
    try:
        x = float(v)
    except ValueError:
        return False
    return name == "t_end" and BOUNDS[name].holds(x) and x > CHEAP_RANGES[name][1]


def _value(name):
    """A drawn value for parameter `name`: one of NASTY (but a valid t_end that would run long), or a
    valid one (a choice, or a number in its bound, the size parameters kept cheap)."""
    nasty = [v for v in NASTY if not _long(name, v)]
    if name in CHOICES:
        valid = st.sampled_from(CHOICES[name])
    elif name in CHEAP_RANGES:
        lo, hi = CHEAP_RANGES[name]
        valid = st.integers(lo, hi).map(str) if isinstance(lo, int) else st.floats(lo, hi).map(repr)
    else:
        b = BOUNDS[name]
        valid = st.floats(float(b.lo), float(min(b.hi, 1e6)), allow_nan=False).map(repr)
    return st.one_of(st.sampled_from(nasty), valid)


@st.composite
def assignments(draw):
    names = draw(st.lists(st.sampled_from(NAMES), min_size=1, max_size=2, unique=True))
    return {n: draw(_value(n)) for n in names}


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(assignments())
def test_any_value_of_any_parameter_runs_or_is_refused_in_one_line(tmp_path_factory, capsys, values):
    out = tmp_path_factory.mktemp("run")
    base = {k: v for k, v in CHEAP.items() if k not in values}
    if "rtol" in values and "t_end" not in values:
        base["t_end"] = "3e-4"
    sets = [f"{k}={v}" for k, v in {**base, **values}.items()]
    argv = ["run", "--quiet", "--no-figures", "--out", str(out / "r")] + [a for s in sets for a in ("--set", s)]
    code = main(argv)   # an exception escaping main is the traceback this test forbids
    err = capsys.readouterr().err
    if code == 0:
        info = json.loads((out / "r" / "run.json").read_text())
        assert info["status"] == "completed"
        rows = (out / "r" / "series.csv").read_text().splitlines()[1:]
        assert rows and all(math.isfinite(float(v)) for r in rows for v in r.split(",")), values
    else:
        assert code in (1, 2) and len(err.strip().splitlines()) == 1, (values, err)
        assert err.startswith("fvcell: "), (values, err)
        if code == 2:   # refused before any work: the message names a parameter or an option
            assert any(n in err for n in values) or "--set" in err, (values, err)
            assert not (out / "r").exists()


@pytest.mark.parametrize("argv, message", [
    (["--cells", "300", "--set", "cells=400"], "--cells 300 and --set cells=400: the parameter 'cells' is given twice"),
    (["--dt", "1e-3", "--set", "dt=abc"], "--dt 1e-3 and --set dt=abc: the parameter 'dt' is given twice"),
    (["--t-end", "1", "--set", "t_end=-1"], "--t-end 1 and --set t_end=-1: the parameter 't_end' is given twice"),
    (["--set", "rho_tot=5", "--set", "rho_tot=6"], "--set rho_tot=5 and --set rho_tot=6: the parameter 'rho_tot'"),
    (["--paper-stepping", "--rtol", "1e-3"], "--paper-stepping and --rtol 1e-3: --paper-stepping sets rtol = 0.0"),
    (["--paper-stepping", "--set", "scheme=sbdf2-stiff"],
     "--paper-stepping and --set scheme=sbdf2-stiff: --paper-stepping sets scheme = sbdf2"),
])
def test_a_parameter_given_twice_is_refused_naming_both(tmp_path, capsys, argv, message):
    code = main(["run", "--quiet", "--out", str(tmp_path / "r"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def test_the_defaults_are_error_controlled_and_paper_stepping_is_one_option(tmp_path, capsys):
    """`fvcell run` and `fvcell.run` take the same (error-controlled) defaults; --paper-stepping is
    the paper's 2-SBDF at the fixed step; run.json and the progress line say which."""
    p = Parameters().numerics
    assert (p.rtol, p.dt_max, p.scheme, p.explicit_order) == (1e-3, 2e-2, "sbdf2-newton", "linear")
    r = fvcell.run("paper-uniform", cells=300, t_end=0.003, figures=False)
    assert r.params.numerics == Parameters().with_overrides({"cells": 300, "t_end": 0.003}).numerics
    assert r.stepping["adaptive"] and r.series["t"][1] < 1e-4   # the first step: sqrt(rtol) / (e + k3 + k4)
    for extra, stepping in (([], "error-controlled steps: rtol 0.001"),
                            (["--paper-stepping"], "fixed steps: dt 0.001 (3 steps), scheme sbdf2")):
        out = tmp_path / ("paper" if extra else "default")
        code = main(["run", "--cells", "300", "--t-end", "0.003", "--out", str(out), *extra])
        err = capsys.readouterr().err
        assert code == 0 and err.splitlines()[0].startswith("fvcell: paper-uniform, ") and stepping in err, err
        assert json.loads((out / "run.json").read_text())["stepping_mode"].startswith(stepping)
    fixed = fvcell.run("paper-uniform", cells=300, t_end=0.003, figures=False, **PAPER_STEPPING)
    assert len(fixed.series["t"]) == 4 and fixed.params.numerics.scheme == "sbdf2"


def test_a_resumed_run_json_is_checked_like_any_input(tmp_path):
    """A run.json edited by hand (a value out of range) is refused on resume, naming the parameter."""
    out = tmp_path / "r"
    fvcell.run("paper-uniform", cells=300, t_end=0.002, out=out, figures=False, **PAPER_STEPPING)
    path = out / "checkpoint.npz"
    d = dict(np.load(path, allow_pickle=False))
    m = json.loads(str(d["meta"]))
    m["parameters"]["model"]["rho_tot"] = -5.0
    d["meta"] = np.array(json.dumps(m))
    np.savez(path, **d)
    with pytest.raises(ValueError, match=r"checkpoint.npz there holds a parameter fvcell refuses: parameter 'rho_tot' "
                                         r"= -5.0 is out of range: allowed 0 < rho_tot"):
        fvcell.run(resume=out, t_end=0.004)
