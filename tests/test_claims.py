"""The claims study's machinery: the bracketing root finder and its smooth/jump verdict, the run
metrics (change(T), area peak, actin switch, centroid velocity) on series with known answers, and
the small study (both methods, coarse mesh, T = 0.5) on the local pool: its threshold searches
bracket a sign change and converge, and a fresh run on either side of the bracket confirms it."""
import csv
import math

import numpy as np
import pytest

from validation import claims as cl
from validation import claims_analysis as cla
from validation import claims_report as clr


# --- the root finder --------------------------------------------------------------------------

def test_smooth_zero_is_found_to_xtol_and_called_smooth():
    f = lambda x: 0.04 * (x - 8.3) + 0.002 * (x - 8.3) ** 2        # the sweep's slope, a smooth zero
    found = cl.bracket_root(f, 3.0, 18.0, xtol=0.005)
    assert abs(found["root"] - 8.3) < 0.005
    assert found["a"] <= 8.3 <= found["b"] and found["fa"] < 0 < found["fb"]
    kind, jump, slope = cl.classify(found, scale=0.04)
    assert kind == "smooth" and slope == pytest.approx(0.04, rel=0.05)
    assert len(found["evaluations"]) < 15                          # brentq, not bisection from 15 wide
    # five times steeper than the sweep, still continuous: not a jump either
    steep = dict(a=8.29, b=8.31, fa=-0.002, fb=0.002)              # slope 0.2 across a 0.02 bracket
    assert cl.classify(steep, scale=0.04)[0] == "smooth"


def test_jump_is_bracketed_and_its_size_reported():
    # a switch: −7.6 % below 8.47, +5 % above, each branch with a small slope
    f = lambda x: (-0.076 + 0.001 * (x - 8)) if x < 8.47 else (0.05 + 0.04 * (x - 8.47))
    found = cl.bracket_root(f, 8.0, 9.0, xtol=0.005)
    assert found["a"] < 8.47 <= found["b"] and found["b"] - found["a"] <= 2 * 0.005 + 1e-12
    kind, jump, slope = cl.classify(found, scale=0.04)
    assert kind == "jump" and jump == pytest.approx(0.126, abs=1e-3)


def test_no_sign_change_is_an_error_naming_the_values():
    with pytest.raises(ValueError, match="no sign change"):
        cl.bracket_root(lambda x: x + 1.0, 0.0, 1.0, xtol=1e-3)


def test_evaluations_are_reused():
    calls = []

    def f(x):
        calls.append(x)
        return x - 0.3

    ev = {0.0: -0.3, 1.0: 0.7}                                     # known: e.g. the sweep's points
    cl.bracket_root(f, 0.0, 1.0, xtol=1e-3, evaluations=ev)
    assert 0.0 not in calls and 1.0 not in calls and len(calls) == len(set(calls))


# --- the metrics of one run ---------------------------------------------------------------------

def test_metrics_of_a_known_series():
    t = cl.GRID * np.arange(401)
    area = np.pi * (1 + 0.1 * np.exp(-((t - 3.456) / 0.8) ** 2))    # peak at t = 3.456, height 1.1
    actin = 3.0 - 1.0 / (1 + np.exp(-(t - 3.6) / 0.05))            # fastest fall at t = 3.6
    cx, cy = 0.02 * t, -0.01 * t ** 2
    m = cl.metrics(t, area, actin, cx, cy, (1.0, 2.0, 4.0))
    assert m["change_4"] == pytest.approx(area[-1] / area[0] - 1, rel=1e-12)
    assert m["change_1"] == pytest.approx(area[100] / area[0] - 1, rel=1e-12)
    assert m["t_peak"] == pytest.approx(3.456, abs=2e-3)
    assert m["area_peak"] == pytest.approx(1.1 / (1 + 0.1 * np.exp(-(3.456 / 0.8) ** 2)), rel=1e-5)
    assert m["t_switch"] == pytest.approx(3.6, abs=cl.GRID)
    assert m["velocity_x"] == pytest.approx(0.02, rel=1e-9)        # second-order difference: exact
    assert m["velocity"] == pytest.approx(math.hypot(0.02, 0.08), rel=1e-9)


def test_peak_followed_by_regrowth_is_still_the_peak():
    # the 1k-cell fvcell run at ρtot = 10: a peak near 3.52, a shallow dip, growth again past it by T = 4
    t = cl.GRID * np.arange(401)
    area = 1 + 0.028 * t - 0.03 * np.maximum(t - 3.52, 0) + 0.06 * np.maximum(t - 3.7, 0) ** 2
    m = cl.metrics(t, area, np.ones_like(t), 0 * t, 0 * t, (4.0,))
    assert m["t_peak"] == pytest.approx(3.52, abs=cl.GRID) and m["after_peak"] > 0


def test_monotone_area_has_no_peak():
    t = cl.GRID * np.arange(401)
    m = cl.metrics(t, np.pi * (1 - 0.02 * t), np.full_like(t, 0.1), 0 * t, 0 * t, (4.0,))
    assert math.isnan(m["t_peak"]) and math.isnan(m["t_switch"])


# --- the small study ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    with cl.default_executor(2) as ex:
        res = cl.study(cl.QUICK, executor=ex, cache_path=out / "cache.jsonl", progress=None)
    clr.report(cla.analyse(res), out, "python -m validation claims --quick")
    return res, out


def test_quick_study_thresholds_bracket_and_converge(quick):
    res, _ = quick
    th = res["thresholds"]
    assert {m for m, _ in th} == {"fvcell", "fem"}
    for (m, T), d in th.items():
        for lab, r in d["per_res"].items():
            assert r["status"] == "ok", (m, lab, r["message"])
            # the final bracket holds a sign change and has shrunk to the tolerance (brentq's stop)
            assert r["fa"] < 0 < r["fb"], (m, lab)
            assert r["a"] <= r["root"] <= r["b"] and r["b"] - r["a"] <= 2 * cl.QUICK.xtol + 1e-9, (m, lab)
            assert 6.0 < r["root"] < 12.0
    # the two methods' thresholds agree within the sum of their refinement error bars
    a, b = th[("fvcell", 0.5)], th[("fem", 0.5)]
    assert abs(a["root"] - b["root"]) <= a["error_bar"] + b["error_bar"]


def test_quick_study_fresh_runs_confirm_the_bracket(quick):
    res, _ = quick
    r = res["thresholds"][("fem", 0.5)]["per_res"]["base"]
    base = cl.QUICK.base
    lo = cl.evaluate(cl.spec("fem", base, rho_tot=r["a"] - 0.05, t_end=0.5), (0.5,))
    hi = cl.evaluate(cl.spec("fem", base, rho_tot=r["b"] + 0.05, t_end=0.5), (0.5,))
    assert lo["change_0.5"] < 0 < hi["change_0.5"]


def test_quick_study_outputs(quick):
    res, out = quick
    for name in ("claims.md", "claims.csv", "claims.json", "expansion.png", "threshold.png", "eta1.png"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(out / "claims.csv")))
    assert len(rows) == len(res["evaluations"]) and all(r["status"] == "ok" for r in rows)
    text = (out / "claims.md").read_text()
    assert "python -m validation claims --quick" in text and "| 0.5 |" in text
    # D1: with the paper's weak form the ρtot = 6 cell grows, with the total-stress load it shrinks
    for m in ("fvcell", "fem"):
        ex = res["expansion"]
        assert ex[(m, "paper-weak-form")]["change"][0] > 0 > ex[(m, "total-stress")]["change"][0]
    # the boundary point at 2 × η1 lies right of the threshold at 1 × η1 (more contraction needs more actin)
    bd = res["boundary"]
    for m in ("fvcell", "fem"):
        assert bd[(m, 2.0)]["status"] == "ok" and bd[(m, 2.0)]["root"] > res["thresholds"][(m, 0.5)]["root"]


def test_cache_replays_without_running(quick, tmp_path):
    res, out = quick
    again = cl.study(cl.QUICK, executor=None, cache_path=out / "cache.jsonl", progress=None, report_only=True)
    cla.analyse(again)
    for k, d in res["thresholds"].items():
        assert again["thresholds"][k]["root"] == d["root"]
