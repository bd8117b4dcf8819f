"""Cross-method comparison (validation.compare, validation.refine): the windowed-difference measures
on synthetic curves, and a small FV-against-FEM comparison of the two paper scenes.

The tolerances of the FV-FEM test are set from measurements, not tuned to pass: see the comments at
TOLERANCES for the measured numbers and the command that reproduces them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fvcell.parameters import Parameters
from validation import compare as cmp
from validation import refine as ref


# ---------------------------------------------------------------------------------------------
# Synthetic curves


def test_windowed_difference_relative_max_and_time():
    t = np.linspace(0, 2, 201)
    b = 2.0 + t                                   # reference, never zero
    a = b * (1 - 1e-3 * np.sin(np.pi * t / 2))    # relative deviation 1e-3 sin(pi t / 2), max at t = 1
    d = cmp.windowed_difference(t, a, b, (0.0, 2.0))
    assert d.relative
    assert d.value == pytest.approx(1e-3, rel=1e-12)
    assert d.t == pytest.approx(1.0)
    assert d.initial == pytest.approx(0.0, abs=1e-18)
    # a window that excludes the maximum sees only its own (at its right end)
    w = cmp.windowed_difference(t, a, b, (0.2, 0.6))
    assert w.value == pytest.approx(1e-3 * np.sin(0.3 * np.pi), rel=1e-12)
    assert w.t == pytest.approx(0.6)
    assert w.initial == pytest.approx(1e-3 * np.sin(0.1 * np.pi), rel=1e-12)


def test_windowed_difference_is_relative_pointwise_not_to_the_max():
    # |a - b| = 0.1 everywhere; relative to |b(t)| pointwise, the max is where |b| is smallest
    t = np.linspace(0, 1, 11)
    b = np.where(t < 0.5, 10.0, 1.0)
    a = b + 0.1
    assert cmp.windowed_difference(t, a, b, (0, 1)).value == pytest.approx(0.1)
    assert cmp.windowed_difference(t, a, b, (0, 0.4)).value == pytest.approx(0.01)


def test_windowed_difference_window_ends_included_and_vector_norm():
    t = np.arange(0, 1.0001, 0.1)                 # 0, 0.1, ..., 1.0 (with round-off)
    a = np.zeros((len(t), 2))
    b = np.zeros((len(t), 2))
    a[3] = (3e-4, 4e-4)                           # t = 0.3: distance 5e-4
    d = cmp.windowed_difference(t, a, b, (0.3, 0.3), relative=False)
    assert d.value == pytest.approx(5e-4) and d.t == pytest.approx(0.3) and not d.relative
    assert cmp.windowed_difference(t, a, b, (0.4, 1.0), relative=False).value == 0.0


def test_windowed_difference_errors():
    t = np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="share the times"):
        cmp.windowed_difference(t, np.ones(4), np.ones(4), (0, 1))
    with pytest.raises(ValueError, match="no recorded time"):
        cmp.windowed_difference(t, np.ones(5), np.ones(5), (2, 3))
    with pytest.raises(ValueError, match="empty"):
        cmp.windowed_difference(t, np.ones(5), np.ones(5), (1, 0))
    with pytest.raises(ValueError, match="zero"):
        cmp.windowed_difference(t, np.ones(5), np.zeros(5), (0, 1))


def test_conservation_drift():
    m = np.array([2.0, 2.0 + 1e-12, 2.0 - 3e-12, 2.0])
    assert cmp.conservation_drift(m) == pytest.approx(1.5e-12)


def test_refinement_measures_on_synthetic_orders():
    """Series with an error C dt^p at each level: successive differences and orders come out as p."""
    T, dt0, K = 1.0, 0.02, 4

    def series(dt, p):
        t = np.arange(0, round(T / dt) + 1) * dt
        exact = 3.0 + t
        q = exact * (1 + 0.5 * dt ** p * t)       # relative error 0.5 dt^p t, largest at t = T
        return {"t": t, "area": q, "actin_mass": q, "myosin_mass": np.full_like(t, 2.0),
                "centroid_x": dt ** p * t, "centroid_y": 0 * t}

    for p in (1, 2):
        lv = [series(dt0 / 2 ** i, p) for i in range(K)]
        d = [ref.diff(lv[i], lv[i + 1], "area", (0, T)) for i in range(K - 1)]
        orders = [ref.order(d[i], d[i + 1]) for i in range(K - 2)]
        assert orders == pytest.approx([p] * (K - 2), abs=0.02)
        dc = [ref.diff(lv[i], lv[i + 1], "centroid", (0, T)) for i in range(K - 1)]
        assert dc[0] == pytest.approx((dt0 ** p) * (1 - 2.0 ** -p) * T, rel=1e-12)


def test_restrict_rejects_unmatched_times():
    fine = {"t": np.arange(0, 11) * 0.1, "area": np.ones(11)}
    assert ref.restrict(fine, np.array([0.0, 0.2, 1.0]))["area"].shape == (3,)
    with pytest.raises(ValueError):
        ref.restrict(fine, np.array([0.05]))


def test_levels():
    assert ref.levels(3) == [ref.Level(1000, 2e-3), ref.Level(4000, 1e-3), ref.Level(16000, 5e-4)]
    assert [L.dt for L in ref.levels(3, 1000, 1e-3, "space")] == [1e-3] * 3
    assert [L.cells for L in ref.levels(3, 4000, 2e-3, "time")] == [4000] * 3


def test_cli_parses_subcommands():
    from validation.__main__ import SUBCOMMANDS, parser

    assert {"compare", "refine"} <= set(SUBCOMMANDS)
    a = parser().parse_args(["compare", "paper-uniform", "--cells", "1000", "--window", "0", "0.5",
                             "--set", "rho_tot=16", "--load", "paper-weak-form"])
    p, window = cmp.resolve(a, {"cells": a.cells, "dt": a.dt})
    assert window == (0.0, 0.5) and p.numerics.t_end == 0.5 and p.numerics.cells == 1000
    assert p.model.rho_tot == 16 and p.model.load == "paper-weak-form"
    a = parser().parse_args(["refine", "paper-polarized", "--levels", "4"])
    p, window = cmp.resolve(a, {})
    assert a.levels == 4 and window == (0.0, 2.0) and p.numerics.t_end == 2.0


# ---------------------------------------------------------------------------------------------
# FV against FEM, small (about 1000 cells, dt 1e-3, t <= 0.25)

# Measured max relative differences FV vs FEM over t in [0, 0.25] at target 1000 cells, dt 1e-3
# (FV 1020 cells, FEM 1018 triangles), reproduced by
#   python -m validation refine SCENE --mode space --cells 1000 --dt 1e-3 --levels 3 --t-end 0.25
# (level 0 of that study; the same study shows the differences shrinking under mesh refinement):
#   paper-uniform (total-stress): area 1.71e-4, actin_mass 1.84e-4
#   paper-polarized:              area 1.33e-4, actin_mass 1.55e-2 (the discontinuous initial rho_a,
#                                 sampled at cell centres by FV and at nodes by FEM: ~1.4e-2 at t = 0)
# Tolerances are 3x the measured values.
TOLERANCES = {
    "paper-uniform": {"area": 3 * 1.71e-4, "actin_mass": 3 * 1.84e-4},
    "paper-polarized": {"area": 3 * 1.33e-4, "actin_mass": 3 * 1.55e-2},
}


@pytest.mark.parametrize("scene", ["paper-uniform", "paper-polarized"])
def test_fv_matches_fem_small(scene, tmp_path):
    p = Parameters().with_overrides({"cells": 1000, "dt": 1e-3, "t_end": 0.25, "load": "total-stress"})
    c = cmp.compare(scene, p, (0.0, 0.25))
    md = cmp.write_report(c, tmp_path, "small", "python -m validation compare ...")
    text = md.read_text()
    assert (tmp_path / "small.png").stat().st_size > 10_000 and "![" in text
    assert f"| area (relative) | {cmp.fmt(c.diffs['area'].value)} |" in text
    assert len(c.t) == 251 and c.t[-1] == pytest.approx(0.25)
    for q, tol in TOLERANCES[scene].items():
        assert c.diffs[q].value < tol, (q, c.diffs[q])
    for m in ("fv", "fem"):
        assert c.drift[m] < 1e-12, (m, c.drift[m])
    assert math.isfinite(c.diffs["centroid"].value)
