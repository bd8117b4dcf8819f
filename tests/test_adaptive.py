"""Issue 13: variable steps and the step controller (`fvcell.schemes.Scheme.at`, `fvcell.adaptive`).

- On a fixed disk, where the answer is known (the semi-discrete diffusion by the matrix
  exponential, the uniform actin ODE by a tight DOP853), the variable-step 2-SBDF converges at
  second order along a smoothly varying step sequence; the constant-step coefficients at ω = 1
  would not (first order), so a wrong ω formula fails.
- On the moving cell, `extrapolation = "linear"` makes the whole step second order in τ (area,
  actin mass, ρm and the vertices; self-convergence from a state past the start's transient), and
  "lagged" (the paper's eqs 3.38a, 3.42) is first order.
- Myosin is conserved to 1e-12 with variable steps; a resumed adaptive run equals an uninterrupted
  one to 1e-12, also where the growth bound (`fvcell.growth`) sets the steps; the solve tolerances
  tied to rtol move the series far less than rtol; a failed step is retried smaller; the period-2
  check works at variable steps.
"""
import json

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp
from scipy.sparse.linalg import expm_multiply

from fvcell import checkpoint, control, growth
from fvcell.cli import main
from fvcell.geometry import Topology
from fvcell.kinetics import reaction, rho_cyt
from fvcell.mesh import disk_mesh
from fvcell.parameters import Model, Numerics
from fvcell.simulation import run
from fvcell.checks import CheckFailed
from fvcell.stepper import Flow, Stepper
from fvcell.terms import diffusion_matrix


def still(level):
    """A prescribed zero flow: the disk does not move."""
    return Flow(beta=np.zeros((len(level.rho_a), 2)), vertex=np.zeros_like(level.points))


def step_times(T, N):
    """N steps on [0, T] with smoothly growing sizes, t_k = T φ(k/N), φ(u) = (u + 2u²)/3: the last
    step 5x the first, ratios above 1 throughout (so the errors of a wrong ω formula do not cancel
    between growing and shrinking steps); halving τ keeps the profile."""
    u = np.linspace(0, 1, N + 1)
    return T * (u + 2 * u**2) / 3


def run_steps(st, times, record=None):
    """Step through `times`; `record(level)` at each new level (values collected in a list)."""
    got = []
    for t in times[1:]:
        lev = st.accept(st.attempt(t_new=float(t)))
        if record is not None:
            got.append(record(lev))
    return st.level, got


@pytest.fixture(scope="module")
def disk():
    d = disk_mesh(400)
    return d, Topology.from_triangles(d.triangles)


def orders(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def test_variable_step_formula_is_second_order_for_diffusion(disk):
    """Myosin with a = 0 is pure diffusion, V dρ/dt = K ρ on the fixed disk: exact answer
    expm(t V⁻¹K) ρ0. Variable steps, 12/24/48/96 of them to T = 0.2, error at T: observed order 2."""
    d, topo = disk
    model = Model(a=0.0)
    c = d.points[d.triangles].mean(1)
    rho0 = 1 + 0.5 * np.cos(2.0 * c[:, 0]) * c[:, 1]
    T = 0.2
    errs = []
    for N in (12, 24, 48, 96):
        st = Stepper.start(topo, d.points, np.ones(len(c)), rho0, model, T / N, still, scheme="sbdf2-stiff")
        g = st.level.geom
        A = sp.diags(1 / g.volumes) @ diffusion_matrix(g, np.ones(topo.n_faces))
        lev, _ = run_steps(st, step_times(T, N))
        assert abs(lev.t - T) < 1e-15
        errs.append(np.max(np.abs(lev.rho_m - expm_multiply(A * T, rho0))))
    p = orders(errs)
    print("\ndiffusion, variable steps: errors", ", ".join(f"{e:.2e}" for e in errs), "orders", np.round(p, 2))
    assert np.all(p[1:] > 1.9) and errs[-1] < 2e-5


@pytest.mark.parametrize("scheme", ["sbdf2", "sbdf2-stiff", "sbdf2-newton"])
def test_variable_step_formula_is_second_order_for_the_actin_kinetics(disk, scheme):
    """A uniform actin state on the fixed disk follows the kinetics ODE dρ/dt = f(ρ, ρcyt(ρ)) (eq 3.1b,
    ρcyt = (ρtot − |Ω|ρ)/|Ω|); mild rates so the explicit sbdf2 is stable. Both the explicit
    extrapolation r (sbdf2) and the frozen-coefficient extrapolation x (sbdf2-stiff) at ω ≠ 1."""
    d, topo = disk
    model = Model(k3=8.0, k4=1.0, e=6.0, rho_tot=10.0)
    nc = topo.n_cells
    st0 = Stepper.start(topo, d.points, np.full(nc, 0.5), np.ones(nc), model, 0.1, still, scheme=scheme)
    area = st0.level.geom.volumes.sum()
    T = 0.5

    def f(t, y):
        return reaction(y, rho_cyt(area * y, area, model.rho_tot), model)

    exact = solve_ivp(f, (0, T), [0.5], method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True).sol
    errs = []
    for N in (10, 20, 40, 80):
        st = Stepper.start(topo, d.points, np.full(nc, 0.5), np.ones(nc), model, T / N, still, scheme=scheme)
        lev, _ = run_steps(st, step_times(T, N))
        errs.append(abs(lev.rho_a.mean() - exact(T)[0]))
        assert np.ptp(lev.rho_a) < 1e-10   # stays uniform (to the solves' tolerance at steps up to 0.05: 1.2e-11 measured)
    p = orders(errs)
    print(f"\n{scheme} kinetics, variable steps: errors", ", ".join(f"{e:.2e}" for e in errs), "orders", np.round(p, 2))
    assert np.all(p[1:] > 1.8)


def smooth_ladder(scene, dts, extrapolation, cells=300):
    """End states (Level) of fixed-step sbdf2-newton runs of `scene`, one per τ in `dts`, each over
    0.4 from the same state past the start's transient (t = 0.3, reached at τ = 5e-3)."""
    from fvcell.simulation import ForceBalanceFlow, initial_stepper, make_setup

    setup = make_setup(scene, cells=cells, scheme="sbdf2-newton", dt=5e-3, rtol=0)
    st = initial_stepper(setup)
    for _ in range(60):
        st.step()
    smooth, model = st.level, setup.params.model
    ends = []
    for dt in dts:
        s = Stepper.start(setup.topo, smooth.points, smooth.rho_a, smooth.rho_m, model, dt,
                          ForceBalanceFlow(setup.topo, model, setup.delta0, boundary=setup.params.numerics.boundary_velocity),
                          scheme="sbdf2-newton",
                          extrapolation=extrapolation)
        for _ in range(round(0.4 / dt)):
            s.step()
        ends.append(s.level)
    return ends


def test_linear_extrapolation_makes_the_moving_cell_second_order():
    """Full model on the moving cell (paper-uniform, the paper's kinetics, 300 cells, sbdf2-newton):
    fixed steps 2e-2 … 2.5e-3 from a state past the start's transient (`smooth_ladder`). The
    self-convergence order of the area and of the actin mass is 2 with extrapolation "linear" (AB2
    move, extrapolated Γm; measured 2.008, 2.004) and 1 with the paper's lagged motion and myosin
    coefficient (0.998, 0.999); the AB2 weights halved give 1.06, 1.03. Started at t = 0 instead, the
    same ladder mixes in the transient's error, which is not yet asymptotic at these steps
    (rates ≈ 500, τλ ≥ 1): that is what made full runs look first order (docs/numerics.md, variable
    steps; `benchmarks/time_order.py`)."""
    got = {}
    for ex in ("lagged", "linear"):
        ends = [(lev.geom.volumes.sum(), lev.geom.volumes @ lev.rho_a)
                for lev in smooth_ladder("paper-uniform", (2e-2, 1e-2, 5e-3, 2.5e-3), ex)]
        diffs = np.abs(np.diff(np.array(ends), axis=0))
        got[ex] = np.array([orders(diffs[:, 0]), orders(diffs[:, 1])])
        print(f"\n{ex}: orders area", np.round(got[ex][0], 3), "actin mass", np.round(got[ex][1], 3))
    assert np.all(np.abs(got["linear"] - 2) < 0.1)
    assert np.all(np.abs(got["lagged"] - 1) < 0.1)


def test_extrapolated_myosin_coefficient_keeps_myosin_second_order():
    """The myosin diffusivity Γm(ρa) extrapolated to tⁿ⁺¹ (linear in log Γm) is what keeps ρm second
    order where ρa moves (paper-polarized; in the uniform scene ρa is near its steady state and it
    does not show): max|Δρm| between consecutive τ = 1e-2 … 1.25e-3 from a smooth state
    (`smooth_ladder`) falls at orders 2.26, 1.94 (the first pair, at τ = 1e-2, not yet asymptotic;
    1.98, 1.95 with P's planes at the boundary); with Γm frozen at ρaⁿ (the mesh still AB2) it was
    1.44, 0.98. The vertices are second order with it (2.28, 1.93)."""
    ends = smooth_ladder("paper-polarized", (1e-2, 5e-3, 2.5e-3, 1.25e-3), "linear")
    dm = [np.max(np.abs(b.rho_m - a.rho_m)) for a, b in zip(ends, ends[1:])]
    dx = [np.max(np.abs(b.points - a.points)) for a, b in zip(ends, ends[1:])]
    print("\nrho_m changes", ", ".join(f"{d:.2e}" for d in dm), "orders", np.round(orders(dm), 3),
          "| x orders", np.round(orders(dx), 3))
    assert np.all(orders(dm) > 1.85) and abs(orders(dm)[-1] - 2) < 0.1
    assert np.all(orders(dx) > 1.85)


@pytest.fixture(scope="module")
def adaptive_run():
    """dt_max 0.1 (not the default 2e-2, which caps these runs' steps so that the rtol 1e-3 run is as
    accurate as the reference below): the controller alone chooses the steps."""
    return run("paper-uniform", cells=300, t_end=0.5, rtol=1e-4, dt_max=0.1, scheme="sbdf2-stiff", figures=False)


def test_adaptive_run_conserves_myosin_and_varies_its_steps(adaptive_run):
    r = adaptive_run
    s, st = r.series, r.stepping
    dts = np.diff(s["t"])
    drift = np.max(np.abs(s["myosin_mass"] / s["myosin_mass"][0] - 1))
    print(f"\n{st['steps']} steps ({st['rejected']} rejected), dt {dts.min():.2e} … {dts.max():.2e}, "
          f"myosin drift {drift:.1e}")
    assert drift <= 1e-12
    assert st["adaptive"] and st["steps"] == len(s["t"]) - 1 == st["accepted"]
    assert dts.max() / dts.min() > 100                 # the transient's steps, then large ones
    assert np.all(dts[1:] / dts[:-1] <= control.RATIO[1] * (1 + 1e-9))
    assert abs(s["t"][-1] - 0.5) < 1e-14 and np.any(np.abs(s["t"] - 0.25) < 1e-14)   # lands on T/2 and T


def test_adaptive_error_follows_the_tolerance(adaptive_run):
    """At rtol 1e-3 and 1e-4 the area and actin-mass error at T = 0.5 against a fixed τ = 2.5e-4
    linear run (second order: its own error ~1e-7) falls with the tolerance."""
    ref = run("paper-uniform", cells=300, t_end=0.5, dt=2.5e-4, rtol=0, scheme="sbdf2-stiff", extrapolation="linear",
              figures=False).series
    coarse = run("paper-uniform", cells=300, t_end=0.5, rtol=1e-3, dt_max=0.1, scheme="sbdf2-stiff",
                 figures=False).series
    err = {}
    for name, s in (("1e-3", coarse), ("1e-4", adaptive_run.series)):
        err[name] = [abs(s[k][-1] / ref[k][-1] - 1) for k in ("area", "actin_mass")]
    print("\nerrors at T (area, actin mass):", err)
    assert all(e4 < e3 / 3 for e3, e4 in zip(err["1e-3"], err["1e-4"]))
    assert max(err["1e-4"]) < 1e-3


@pytest.mark.parametrize("cells, t_end, rtol, scheme, every, kill", [
    ("300", "0.3", "1e-4", "sbdf2-stiff", 20, 47),
    ("1000", "3.25", "1e-3", "sbdf2-newton", 101, 207)])
def test_resumed_adaptive_run_equals_an_uninterrupted_one(tmp_path, monkeypatch, cells, t_end, rtol, scheme, every,
                                                          kill):
    """A run killed after its checkpoint at step `every` or 2·every (no failure handling: a
    KeyboardInterrupt) and resumed continues with the same steps as the run that was never stopped.
    In the second run (243 steps with the default dt_max) the growth estimate (`fvcell.growth`) is
    live (the pre-switch drift), and the checkpoint at step 202 falls between two of its sweeps
    (age 2, asserted; at step 200 a sweep was due, age 0), so the estimate's vector, λ and age must
    all be restored."""
    args = ["run", "--cells", cells, "--t-end", t_end, "--rtol", rtol, "--scheme", scheme, "--quiet",
            "--set", f"checkpoint_every={every}"]
    assert main([*args, "--out", str(tmp_path / "whole")]) == 0
    real = Stepper.attempt

    def dies(self, *a, **k):
        if self.level.n == kill:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(Stepper, "attempt", dies)
    with pytest.raises(KeyboardInterrupt):
        main([*args, "--out", str(tmp_path / "cut")])
    monkeypatch.setattr(Stepper, "attempt", real)
    if scheme == "sbdf2-newton":   # the premise: the checkpoint lies between two sweeps of a live estimate
        kept = checkpoint.policy_state(checkpoint.load(tmp_path / "cut")[0])
        assert 0 < int(kept["growth_age"]) < growth.REFRESH and np.isfinite(kept["growth_lam"])
    assert main(["run", "--resume", str(tmp_path / "cut"), "--quiet"]) == 0
    a = np.loadtxt(tmp_path / "whole" / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "cut" / "series.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape and a.shape[0] > 60
    diff = np.max(np.abs(a - b) / np.maximum(np.abs(a).max(0), 1.0))   # columns near 0 (torque): absolute
    print(f"\n{a.shape[0] - 1} steps; resumed vs uninterrupted: max relative difference {diff:.1e}")
    assert diff <= 1e-12
    info = json.loads((tmp_path / "cut" / "run.json").read_text())
    whole = json.loads((tmp_path / "whole" / "run.json").read_text())
    assert info["stepping"]["accepted"] == whole["stepping"]["accepted"] == a.shape[0] - 1
    assert info["stepping"]["rejected"] == whole["stepping"]["rejected"]
    assert [sg["from_step"] for sg in info["segments"]] == [0, kill // every * every]


def test_a_failed_step_is_retried_smaller(monkeypatch):
    """A step that fails (here: a tangled-mesh error injected once at step 5) is retried at τ/4
    and the run goes on; the count is in `stepping`."""
    from fvcell import checks

    real = checks.shape
    calls = {"n": 0}

    def once(pts, tri, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 5:
            raise checks.CheckFailed("shape", "injected")
        return real(pts, tri, *a, **kw)

    monkeypatch.setattr(checks, "shape", once)
    r = run("paper-uniform", cells=300, t_end=0.05, rtol=1e-3, scheme="sbdf2-stiff", figures=False)
    assert r.stepping["failed"] == 1 and abs(r.series["t"][-1] - 0.05) < 1e-15
    dts = np.diff(r.series["t"])
    assert dts[4] <= 0.5 * dts[3] * (1 + 1e-9)    # 1/4 of a proposal of at most 2x the step before


def test_controller_gives_up_with_a_clear_message():
    c = control.Controller(rtol=1e-6, atol=0.0, dt_max=1.0, dt_next=1e-3)
    with pytest.raises(control.StepSizeError, match=r"13 steps rejected in a row .*rtol = 1e-06"):
        for _ in range(20):
            c.reject(100.0, c.dt_next)


def test_a_collapsing_cell_stops_with_the_step_size_message(tmp_path):
    """η1 = 0.4 (20 × Table 2): the contracting cell collapses near t ≈ 3.05 (200 cells; 2.8 with P's
    planes at the boundary; 3.03 at 1k, where the FEM reference inverts triangles at the same time). The steps shrink towards zero; the run must
    stop at DT_MIN with the step and time, not divide by equal times in the period-2 check, and keep
    the series written so far."""
    from fvcell.simulation import RunError

    with pytest.raises(RunError, match=r"check 'step size' failed at step \d+, t = [23]\.\d+: the step .* fell below "
                                       r"DT_MIN = 1e-10") as err:
        run("paper-uniform", cells=200, t_end=4.0, rtol=1e-3, scheme="sbdf2-newton", eta1=0.4, figures=False,
            out=tmp_path / "run")
    rows = (tmp_path / "run" / "series.csv").read_text().splitlines()
    assert len(rows) > 100 and float(rows[-1].split(",")[0]) > 2.5, err.value


def test_solve_tolerances_tied_to_rtol_stay_below_the_time_error(monkeypatch):
    """At rtol 1e-3 the linear solves work to 1e-7 (viscous) and 1e-9 (transport) instead of 1e-10
    and 1e-12 (`solvers.solve_tolerances`); the series at T moves by far less than the tolerance
    (measured here 2e-11 relative; the paper's run at 5k cells: 7e-9 in area, 3.3e-7 in actin mass) and myosin stays
    conserved, since `solvers.balance` restores the global balance whatever the tolerance."""
    from fvcell import solvers

    kw = dict(cells=300, t_end=0.3, rtol=1e-3, scheme="sbdf2-newton", figures=False)
    tied = run("paper-uniform", **kw)
    monkeypatch.setattr(solvers, "VISCOUS_PER_RTOL", 0.0)
    monkeypatch.setattr(solvers, "TRANSPORT_PER_RTOL", 0.0)
    tight = run("paper-uniform", **kw)
    assert tied.stepping["solves"]["viscous_rtol"] == pytest.approx(1e-7)
    assert tied.stepping["solves"]["transport_rtol"] == pytest.approx(1e-9)
    assert tight.stepping["solves"]["viscous_rtol"] == solvers.RTOL
    a, b = tied.series, tight.series
    diff = {k: abs(a[k][-1] / b[k][-1] - 1) for k in ("area", "actin_mass", "rho_cyt")}
    print(f"\n{len(a['t']) - 1} / {len(b['t']) - 1} steps; tied against tight at T: {diff}")
    assert max(diff.values()) <= 1e-3 * kw["rtol"]
    assert np.max(np.abs(a["myosin_mass"] / a["myosin_mass"][0] - 1)) <= 1e-12


def test_bad_tolerances_are_refused_naming_the_parameter():
    with pytest.raises(ValueError, match=r"'rtol' = 0.5 is out of range: allowed rtol = 0 \(fixed step dt\) or 1e-10"):
        Numerics(rtol=0.5)
    with pytest.raises(ValueError, match="'dt_max'"):
        Numerics(rtol=1e-3, dt_max=0.0)
    assert Numerics(rtol=1e-3, t_end=0.3337).adaptive   # any T: no whole number of steps needed
    with pytest.raises(ValueError, match="no step count"):
        Numerics(rtol=1e-3).steps


@pytest.mark.parametrize("mass, stops", [
    (lambda n: 1 + 0.05 * (-1.0) ** n, True),
    (lambda n: 1 + 0.005 * (-1.0) ** n, False),
    (lambda n: 1.0 + 0.0 * n, False),
])
def test_period_two_check_at_variable_steps(mass, stops):
    """The amplitude is the same at any steps: random ratios in [0.5, 2] and a smooth decay pass;
    a sustained alternation of 5 % stops within period2_steps + 4 steps."""
    rng = np.random.default_rng(3)
    t = np.cumsum(1e-3 * 2.0 ** rng.uniform(-1, 1, 200))
    check = Stepper(topo=None, level=None, model=None, dt=1e-3, flow=None).period2   # the stepper's own
    stopped = None
    for n in range(200):
        try:
            check(float(mass(n) * np.exp(-t[n])), float(t[n]))
        except CheckFailed:
            stopped = n
            break
    assert (stopped is not None) == stops
    if stops:
        assert stopped <= check.steps + 4
