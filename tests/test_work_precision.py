"""The work-precision study's machinery (small and fast): the ladder, Richardson reference, errors,
outputs, single-threaded local workers, and the same study on a real Dask `LocalCluster`
(`distributed`, a dev dependency)."""
import csv
import math

import numpy as np
import pytest

from validation import work_precision as wp

TINY = dict(cells=[300, 450, 650], dts=[2e-3], methods=["fvcell", "fem"], repeats=2, repeat_budget=5.0,
            windows={"paper-uniform": 0.04})


def test_ladder_rules():
    c = wp.cases()
    keys = {(k["scene"], k["method"], k["cells"], k["dt"]) for k in c}
    # coarse meshes: every dt of the ladder; fine meshes only dt >= REF_DT, the stiff scheme its large steps
    assert ("paper-uniform", "fvcell", 500, 2.5e-4) in keys
    assert ("paper-uniform", "fvcell", 20000, 2.5e-4) not in keys
    assert ("paper-uniform", "fem", 20000, wp.REF_DT) in keys
    assert ("paper-uniform", "fvcell-stiff", 20000, 2e-2) in keys
    fixed = [k for k in c if k["method"] != "fvcell-adaptive"]
    assert all(abs(k["t_end"] / k["dt"] - round(k["t_end"] / k["dt"])) < 1e-9 for k in fixed)
    assert all(abs(wp.GRID / k["dt"] - round(wp.GRID / k["dt"])) < 1e-9 for k in fixed)  # error grid = steps
    assert {k["cells"] for k in c} == set(wp.CELLS)
    # the adaptive ladder: every rtol on the coarse meshes, RTOL_FINE on the fine ones
    ad = {(k["cells"], k["rtol"]) for k in c if k["method"] == "fvcell-adaptive" and k["scene"] == "paper-uniform"}
    assert (500, 1e-6) in ad and (20000, 1e-4) in ad and (20000, 1e-6) not in ad
    assert {rt for _, rt in ad} == set(wp.RTOLS)
    # paper-polarized's ladder: every rtol, on the meshes up to ADAPTIVE_MAX_CELLS only
    pol = {(k["cells"], k["rtol"]) for k in c if k["method"] == "fvcell-adaptive" and k["scene"] == "paper-polarized"}
    assert (500, 1e-6) in pol and (1000, 1e-6) in pol and not any(n > 1000 for n, _ in pol)
    full = wp.cases(full=True)
    assert len(full) > len(c)


def test_richardson_recovers_a_synthetic_limit():
    t = np.linspace(0, 1, 11)
    limit = 3.0 + 0.1 * t
    ns = [2000, 5000, 12000]
    curves = [limit + (1 + t) * n ** -1.0 for n in ns]
    q, s = wp._richardson(ns, curves)
    assert abs(s - 1.0) < 1e-6
    assert np.max(np.abs(q - limit)) < 1e-10


@pytest.mark.parametrize("order", [1.0, 0.5])
def test_self_convergence_recovers_the_tolerance_order(order):
    """Rungs whose error is C rtol^p (a p-dependent shape in t): the slope of the consecutive changes
    is p, with no reference; a ladder with a rung missing uses only the complete pairs."""
    t = np.linspace(0, 1, 51)
    rows = [dict(scene="s", method="fvcell-adaptive", target_cells=500, status="ok", rtol=rt,
                 curves={"area": 2 + 0.5 * t + 3.0 * rt ** order * np.sin(3 * t + 0.1)})
            for rt in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)]
    (cells, d, slope), = wp.self_convergence(rows, "s", "area")
    assert cells == 500 and sorted(d) == [1e-5, 1e-4, 1e-3] and abs(slope - order) < 0.01
    (_, d, slope), = wp.self_convergence([r for r in rows if r["rtol"] != 1e-4], "s", "area")
    assert sorted(d) == [1e-5] and math.isnan(slope)


def test_pareto_and_cheapest():
    rows = [dict(status="ok", wall_time=w, area_error=e) for w, e in [(1, 1e-2), (2, 5e-3), (3, 8e-3), (4, 1e-4)]]
    rows.append(dict(status="failed", wall_time=0.1, area_error=math.nan))
    assert [r["wall_time"] for r in wp.pareto(rows, "area")] == [1, 2, 4]
    assert wp.cheapest(rows, "area", 1e-3)["wall_time"] == 4
    assert wp.cheapest(rows, "area", 1e-5) is None


def test_same_step_ratios_recover_known_accuracy_and_cost():
    # error = C N^-1 with C_fv = 2, C_fem = 1 (FEM twice as accurate per cell), cost = k N with k_fv = 0.25,
    # k_fem = 1: at equal error fvcell needs 2x the cells, so its cost is 2 * 0.25 = 0.5 of FEM's
    def row(method, n, c, k, dt=wp.REF_DT):
        return dict(scene="s", method=method, status="ok", dt=dt, cells=n, target_cells=n, wall_time=k * n,
                    area_error=c / n)
    rows = [row("fvcell", n, 2.0, 0.25) for n in (500, 1000, 2000, 5000)] + [row("fem", n, 1.0, 1.0)
                                                                              for n in (500, 1000, 2000, 5000)]
    rows += [row("fvcell", 500, 50.0, 0.01, dt=1e-3), dict(row("fem", 1000, 1e-9, 1e-3), status="failed")]
    out = wp.same_step_ratios(rows, "area", levels=(1e-3, 1e-4))
    v = out[("s", 1e-3)]
    assert abs(v["cells"] - 2.0) < 1e-12 and abs(v["cost"] - 0.5) < 1e-12
    assert abs(v["fv"][0] - 2000) < 1e-9 and abs(v["fem"][0] - 1000) < 1e-9
    assert ("s", 1e-4) not in out          # FEM's ladder reaches 2e-4 at most: not bracketed, no ratio
    assert wp.step_cost_ratios(rows)[("s", 1000)] == 0.25  # the same mesh size, the cost of a step alone
    assert wp._at_error(wp._ladder(rows, "s", "fem", wp.REF_DT), "area", 3e-4)[0] == pytest.approx(1e3 / 0.3)


def test_tiny_study_on_local_single_thread_pool(tmp_path):
    with wp.default_executor(2) as ex:
        rows, refs = wp.study(["paper-uniform"], executor=ex, **TINY)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    # the workers were spawned with one BLAS/OpenMP thread, before numpy was imported
    assert {r["threads"] for r in rows} == {"1"}
    assert not any(r["numpy_preloaded"] for r in rows)
    assert all(1 <= r["repeats"] <= 2 and r["wall_time"] > 0 for r in rows)
    ref = refs["paper-uniform"]
    assert set(ref["methods"]) == {"fvcell", "fem"}
    assert all(r["area_error"] < 2e-2 and r["actin_mass_error"] < 5e-2 for r in rows)
    # errors shrink with the mesh for each method
    for m in ("fvcell", "fem"):
        e = [r["area_error"] for r in sorted(rows, key=lambda r: r["cells"]) if r["method"] == m]
        assert e[0] > e[-1]
    path = wp.report(rows, tmp_path, "python -m validation work-precision (test)", refs)
    assert path.exists() and (tmp_path / "work-precision.png").stat().st_size < 200_000
    with open(tmp_path / "work-precision.csv") as f:
        got = list(csv.DictReader(f))
    assert len(got) == 6 and set(wp.CSV_COLUMNS) == set(got[0])
    text = path.read_text()
    assert "## Finding" in text and "Richardson" in text


def test_a_failed_run_is_a_row_not_a_crash():
    row = wp.run_case(dict(scene="paper-polarized", method="fvcell", cells=300, dt=4e-3, t_end=0.02, repeats=1,
                           repeat_budget=1.0))
    assert row["status"] == "failed" and "step" in row["message"] and "t =" in row["message"]


def test_same_study_on_a_dask_cluster():
    import distributed   # a dev dependency: missing, this fails rather than skips
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        rows, refs = wp.study(["paper-uniform"], executor=client.get_executor(), **TINY)
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert {r["threads"] for r in rows} == {"1"}
    with wp.default_executor(2) as ex:
        local, _ = wp.study(["paper-uniform"], executor=ex, **TINY)
    for a, b in zip(rows, local):  # the same numbers whatever ran them
        assert (a["method"], a["cells"]) == (b["method"], b["cells"])
        assert a["area_T"] == pytest.approx(b["area_T"], rel=1e-12)
