"""Cross-method comparison (validation.compare, validation.refine): the windowed-difference measures
on synthetic curves, and a small FV-against-FEM comparison of the two paper scenes.

The tolerances of the FV-FEM test are set from measurements, not tuned to pass: see the comments at
TOLERANCES for the measured numbers and the command that reproduces them.
"""
from __future__ import annotations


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


def test_run_cache_keys_fem_runs_without_fvcell_only_fields(tmp_path):
    # The FEM reference does not read boundary_velocity: both values give one cached FEM run, while
    # fvcell's runs are keyed (and checked) by it.
    plane, quad = (Parameters().with_overrides(dict(boundary_velocity=b, cells=200)) for b in ("plane", "quadratic"))
    assert cmp.run_key("fem", "paper-uniform", plane) == cmp.run_key("fem", "paper-uniform", quad)
    assert cmp.run_key("fv", "paper-uniform", plane) != cmp.run_key("fv", "paper-uniform", quad)
    for method in ("fem", "fv"):
        cmp.save_run(cmp.Run(method, "paper-uniform", plane, {"t": np.zeros(2)}, 1.0, 10), tmp_path)
    assert cmp.load_run("fem", "paper-uniform", quad, tmp_path) is not None
    assert cmp.load_run("fv", "paper-uniform", quad, tmp_path) is None
    assert cmp.load_run("fv", "paper-uniform", plane, tmp_path) is not None
    other = plane.with_overrides(dict(dt=2e-3))       # a field FEM does read still tells runs apart
    assert cmp.load_run("fem", "paper-uniform", other, tmp_path) is None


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
# FV against FEM, small (about 2000 cells, dt 1e-3, t <= 0.25)

# Measured FV against FEM, t in [0, 0.25], dt 1e-3, load total-stress, at target 1000 / 2000 / 4000
# cells (FV 1020 / 2020 / 3828 cells), each method's own error shrinking with the mesh
# (python -m validation refine SCENE --mode space --cells 1000 --dt 1e-3 --levels 3 --t-end 0.25
# gives the same runs; the numbers below are from those runs, issue 16):
#   area growth g = A/A0 - 1, max_W |g_FV - g_FEM| / max_W |g_FEM|:
#       paper-uniform   1.48e-2 / 7.2e-3 / 3.1e-3   (g(0.25) = 7.0e-3; FV's own change 2k -> 4k: 5.7e-3)
#       paper-polarized 1.46e-2 / 8.5e-4 / 4.4e-3   (g(0.25) = 4.4e-3; the 2k value is a crossing)
#   centroid displacement c(t) - c(0), max_W |dc_FV - dc_FEM| / |dc_FEM(0.25)|:
#       paper-uniform   0.18 / 0.066 / 1.1e-3       (|dc| = 3.9e-6: the drift of the perturbed state)
#       paper-polarized 2.6e-2 / 1.2e-2 / 1.0e-2    (|dc| = 4.2e-3: the migration)
#   actin mass for t in [0.1, 0.25] (after the initial transient), max relative difference:
#       paper-uniform   1.84e-4 / 5.4e-5 / 1.9e-5
#       paper-polarized 1.40e-2 / 5.5e-3 / 3.0e-3   (first order: the discontinuous initial rho_a is
#                                                    sampled at cell centres by FV and at nodes by FEM)
# Tolerances at 2000 cells: growth 1 % of the growth (1.4x the uniform measurement), centroid 2 %
# (polarized, 1.7x) and 20 % (uniform drift, 3x) of the FEM displacement, actin mass 1e-4 (1.9x) and
# 8e-3 (1.45x). At 1000 cells the growth differs by 1.5 %, within the methods' own errors, so
# the 1 % bound needs 2000 cells.
TOLERANCES = {
    "paper-uniform": {"growth": 1e-2, "centroid": 0.2, "actin_mass": 1e-4},
    "paper-polarized": {"growth": 1e-2, "centroid": 2e-2, "actin_mass": 8e-3},
}


def displacement(series):
    c = cmp.centroid(series)
    return c - c[0]


@pytest.mark.parametrize("scene", ["paper-uniform", "paper-polarized"])
def test_fv_matches_fem_small(scene, tmp_path):
    """FV against FEM at 2000 cells to t = 0.25: area growth relative to itself, the centroid
    displacement (the migration of the half-disk cell, the drift of the near-uniform one), and the
    actin mass after t = 0.1, each within a tolerance from the measurements above (TOLERANCES)."""
    p = Parameters().with_overrides({"cells": 2000, "dt": 1e-3, "t_end": 0.25, "load": "total-stress"})
    c = cmp.compare(scene, p, (0.0, 0.25))
    assert len(c.t) == 251 and c.t[-1] == pytest.approx(0.25)
    fv, fem = c.fv.series, c.fem.series
    tol = TOLERANCES[scene]
    growth = c.diffs["area_growth"].value
    dfv, dfe = displacement(fv), displacement(fem)
    cen = float(np.linalg.norm(dfv - dfe, axis=1).max() / np.linalg.norm(dfe[-1]))
    late = np.asarray(c.t) >= 0.1 - 1e-9
    mass = float(np.max(np.abs(np.asarray(fv["actin_mass"])[late] / np.asarray(fem["actin_mass"])[late] - 1)))
    print(f"\n{scene}: growth {fv['area'][-1] / fv['area'][0] - 1:.4e} vs {fem['area'][-1] / fem['area'][0] - 1:.4e} "
          f"(diff/growth {growth:.2e}); displacement {np.linalg.norm(dfv[-1]):.4e} vs {np.linalg.norm(dfe[-1]):.4e} "
          f"(diff {cen:.2e}); actin mass t >= 0.1 {mass:.2e}")
    assert growth <= tol["growth"]
    assert cen <= tol["centroid"]
    assert mass <= tol["actin_mass"]
    if scene == "paper-polarized":
        assert dfv[-1, 0] > 4e-3 and dfe[-1, 0] > 4e-3   # both migrate toward +x
    for m in ("fv", "fem"):
        assert c.drift[m] < 1e-12, (m, c.drift[m])
    md = cmp.write_report(c, tmp_path, "small", "python -m validation compare ...")
    assert (tmp_path / "small.png").stat().st_size > 10_000 and "![" in md.read_text()
