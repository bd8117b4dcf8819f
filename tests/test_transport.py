"""Verification of the moving-mesh transport (issue: foundation). Numbers are printed with -s."""
import numpy as np
import pytest

from fvcell.geometry import Topology, geometry
from fvcell.mesh import disk_mesh
from fvcell.parameters import Model
from fvcell.scenes import get_scene
from fvcell.parameters import Initial
from fvcell.stepper import Flow, Stepper
from validation.analytic import bessel_mode, uniform_dilution, uniform_kinetics

NO_REACTION = dict(k3=0.0, k4=0.0, e=0.0)


def fitted_order(hs, errs):
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def mesh_and_topology(cells):
    d = disk_mesh(cells)
    return d, Topology.from_triangles(d.triangles)


def affine_flow(level):
    """Expansion + shear + rotation: β = G x with a non-symmetric G (∇·β = 0.3 everywhere)."""
    G = np.array([[0.15, 0.4], [-0.6, 0.15]])
    return Flow(vertex=level.points @ G.T)


def nonlinear_flow(level):
    x, y = level.points.T
    v = np.column_stack([0.2 * x + 0.3 * y + 0.1 * np.sin(2 * y) * x,
                         -0.4 * x + 0.1 * y + 0.15 * x * x])
    return Flow(vertex=v)


def smooth_state(g, seed=3):
    x, y = g.centres.T
    ini = Initial(epsilon=0.3, seed=seed)
    s = get_scene("paper-uniform")
    return s.rho_a0(x, y, ini), s.rho_m0(x, y, ini)



def test_laplacian_on_its_pattern_equals_the_composed_products():
    """geometry.laplacian (one bincount on the topology's pattern) against C diag(q) Gn composed by
    scipy, on a moved mesh, and for a geometry whose Gn is on another pattern (the fallback):
    round-off (measured 4e-16 of max|K|); K's columns sum to zero (conservation)."""
    import scipy.sparse as sp

    from fvcell.geometry import laplacian
    from fvcell.stress import consistent_geometry

    d, topo = mesh_and_topology(1000)
    g = geometry(topo, d.points + 0.03 * np.column_stack([np.sin(2 * d.points[:, 1]), d.points[:, 0] * d.points[:, 1]]))
    q = (1.0 + np.random.default_rng(1).random(topo.n_faces)) * g.lengths
    for geo in (g, consistent_geometry(topo, g, np.zeros(topo.n_cells))):
        K, ref = laplacian(geo, q), (geo.C @ sp.diags(q) @ geo.Gn).tocsr()
        assert abs(K - ref).max() <= 1e-14 * abs(ref).max()
        assert np.abs(np.asarray(K.sum(0))).max() <= 1e-13 * abs(ref).max()

@pytest.mark.parametrize("scheme", ["be", "sbdf2"])
@pytest.mark.parametrize("flow", [affine_flow, nonlinear_flow], ids=["affine", "nonlinear"])
def test_myosin_mass_conserved_on_moving_mesh(scheme, flow):
    d, topo = mesh_and_topology(1000)
    g = geometry(topo, d.points)
    ra, rm = smooth_state(g)
    st = Stepper.start(topo, d.points, ra, rm, Model(), 1e-3, flow, scheme=scheme)
    m0 = g.volumes @ rm
    drift = 0.0
    for _ in range(200):
        lev = st.step()
        drift = max(drift, abs(lev.geom.volumes @ lev.rho_m - m0) / m0)
    area_ratio = lev.geom.volumes.sum() / g.volumes.sum()
    print(f"\n{scheme} {flow.__name__}: max relative myosin drift over 200 steps {drift:.2e}, area x{area_ratio:.3f}")
    assert area_ratio > 1.03  # the mesh really moved
    assert drift <= 1e-12


def test_uniform_field_stays_uniform_under_affine_motion():
    d, topo = mesh_and_topology(1000)
    st = Stepper.start(topo, d.points, np.full(len(d.triangles), 1.3), np.full(len(d.triangles), 0.7),
                       Model(**NO_REACTION), 1e-3, affine_flow)
    for _ in range(200):
        lev = st.step()
    spread_m = np.ptp(lev.rho_m) / lev.rho_m.mean()
    spread_a = np.ptp(lev.rho_a) / lev.rho_a.mean()
    print(f"\nGCL: relative spread after 200 affine steps rho_m {spread_m:.1e}, rho_a {spread_a:.1e}")
    assert spread_m < 1e-12 and spread_a < 1e-12


def test_volumes_equal_polygon_area_after_1000_steps():
    d, topo = mesh_and_topology(500)
    st = Stepper.start(topo, d.points, np.ones(len(d.triangles)), np.ones(len(d.triangles)),
                       Model(**NO_REACTION), 1e-3, nonlinear_flow)
    for _ in range(1000):
        lev = st.step()
    from fvcell.fvmesh import FVMesh

    poly = FVMesh(lev.points, topo.triangles).polygon_area()
    rel = abs(lev.geom.volumes.sum() - poly) / poly
    print(f"\nafter 1000 steps: sum V = {lev.geom.volumes.sum():.15f}, polygon {poly:.15f}, rel {rel:.1e}")
    assert rel < 1e-13


def test_uniform_expansion_dilution_and_first_order_mesh_update():
    c, T = 0.5, 0.4
    d, topo = mesh_and_topology(300)
    errs_rho, errs_area, dts = [], [], [4e-3, 2e-3, 1e-3, 5e-4]
    for dt in dts:
        n = len(d.triangles)
        st = Stepper.start(topo, d.points, np.ones(n), np.ones(n), Model(**NO_REACTION), dt,
                           lambda lev: Flow(vertex=c * lev.points))
        A0 = st.level.geom.volumes.sum()
        for _ in range(round(T / dt)):
            lev = st.step()
        rho_ex, area_ex = uniform_dilution(T, c, 1.0, A0)
        errs_rho.append(np.max(np.abs(lev.rho_m - rho_ex)) / rho_ex)
        errs_area.append(abs(lev.geom.volumes.sum() - area_ex) / area_ex)
    o_rho, o_area = fitted_order(dts, errs_rho), fitted_order(dts, errs_area)
    print("\ndilution dt, rho err, area err:", list(zip(dts, np.round(errs_rho, 8), np.round(errs_area, 8))),
          f"orders {o_rho:.2f} {o_area:.2f}")
    # the Euler mesh update x + τβ (eq 3.42) is first order; ρ·V is conserved exactly, so ρ
    # inherits the area's error
    assert 0.9 < o_area < 1.1 and 0.9 < o_rho < 1.1
    assert errs_area[-1] < 1e-3


def run_fixed(cells, dt, T, D, scheme="sbdf2"):
    d, topo = mesh_and_topology(cells)
    g = geometry(topo, d.points)
    x, y = g.centres.T
    u0 = bessel_mode(x, y, 0.0, D)
    st = Stepper.start(topo, d.points, u0, u0, Model(d=D, **NO_REACTION), dt,
                       lambda lev: Flow(vertex=np.zeros_like(lev.points)), scheme=scheme)
    for _ in range(round(T / dt)):
        lev = st.step()
    ex = bessel_mode(x, y, T, D)
    V = g.volumes
    return np.sqrt(V @ (lev.rho_a - ex) ** 2 / (V @ (ex - 1) ** 2)), lev.rho_a, V


def test_bessel_mode_space_order():
    T, D, dt = 0.02, 0.4, 2e-4
    cells = [1000, 2000, 4000, 8000]
    errs = [run_fixed(n, dt, T, D)[0] for n in cells]
    hs = [1 / np.sqrt(n) for n in cells]
    order = fitted_order(hs, errs)
    print("\nBessel space: cells, rel L2:", list(zip(cells, np.round(errs, 6))), f"order {order:.2f}")
    assert order > 1.6
    assert errs[-1] < 5e-4


def test_sbdf2_time_order_on_fixed_disk():
    T, D, cells = 0.05, 0.4, 1000
    _, ref, V = run_fixed(cells, T / 800, T, D)
    dts = [T / 10, T / 20, T / 40, T / 80]
    errs = []
    for dt in dts:
        _, u, _ = run_fixed(cells, dt, T, D)
        errs.append(np.sqrt(V @ (u - ref) ** 2 / V.sum()))
    order = fitted_order(dts, errs)
    print("\nSBDF2 time: dt, err vs dt/800 run:", list(zip(dts, np.format_float_scientific(0) and np.round(errs, 10))),
          f"order {order:.2f}")
    assert 1.8 < order < 2.2


@pytest.mark.parametrize("rho_tot", [5.0, 10.0, 16.0])
def test_uniform_kinetics_against_solve_ivp(rho_tot):
    T = 0.1
    d, topo = mesh_and_topology(300)
    n = len(d.triangles)
    model = Model(rho_tot=rho_tot, eta1=0.0, eta2=0.0)
    dts, errs = [4e-4, 2e-4, 1e-4], []
    for dt in dts:
        st = Stepper.start(topo, d.points, np.ones(n), np.ones(n), model, dt,
                           lambda lev: Flow(vertex=np.zeros_like(lev.points)))
        area = st.level.geom.volumes.sum()
        ts, vals = [0.0], [1.0]
        for _ in range(round(T / dt)):
            lev = st.step()
            ts.append(lev.t)
            vals.append(lev.rho_a.mean())
            assert np.ptp(lev.rho_a) < 1e-9  # stays uniform (to the solves' 1e-12 over 1000 steps; 1e-10 measured)
        ref = uniform_kinetics(ts, model, 1.0, area)
        errs.append(np.max(np.abs(np.array(vals) - ref)))
    order = fitted_order(dts, errs)
    print(f"\nkinetics rho_tot={rho_tot}: dt, max err:", list(zip(dts, errs)), f"order {order:.2f}")
    assert 1.7 < order < 2.3
    assert errs[-1] < 2e-3


def test_loop_transport_matches_stock_fipy_oracle():
    """The loop's transport (fvcell's FiPy terms, `Term.solve`) against the stock-FiPy oracle
    (DiffusionTerm for the two-point part, the cross-diffusion swept as a source), step by step on
    a moving mesh: BE, then 2-SBDF. Measured: |dρ| ≤ 1e-12 (the oracle's sweep tolerance)."""
    from fvcell.fvmesh import FVMesh
    from fvcell.kinetics import myosin_diffusivity
    from fvcell.schemes import BE, SBDF2
    from fvcell.transport import face_average
    from oracles import fipy_transport_step, rhs

    d, topo = mesh_and_topology(500)
    g = geometry(topo, d.points)
    ra, rm = smooth_state(g)
    m, dt = Model(), 1e-3
    st = Stepper.start(topo, d.points, ra, rm, m, dt, nonlinear_flow, scheme="sbdf2")
    prev, worst = None, 0.0
    for k in range(5):
        lev = st.level
        new = st.step()
        sch = BE if k == 0 else SBDF2
        V = lev.geom.volumes
        Ra = sch.history(V, lev.rho_a, m)
        ba = rhs(sch, dt, (V * lev.rho_a, prev and prev[0]), (Ra, prev and prev[2]))
        bm = rhs(sch, dt, (V * lev.rho_m, prev and prev[1]), (np.zeros_like(V), None))
        mesh = FVMesh(new.points, topo.triangles)
        rho_m = fipy_transport_step(mesh, topo, sch, dt, new.geom, face_average(topo, myosin_diffusivity(lev.rho_a, m)), bm)[0]
        rho_a = fipy_transport_step(mesh, topo, sch, dt, new.geom, np.full(topo.n_faces, m.d), ba)[0]
        worst = max(worst, np.max(np.abs(rho_m - new.rho_m)), np.max(np.abs(rho_a - new.rho_a)) / np.max(rho_a))
        prev = (V * lev.rho_a, V * lev.rho_m, Ra)
    print(f"\nloop vs stock-FiPy oracle over 5 moving steps: {worst:.1e}")
    assert worst < 1e-9


def test_stale_fipy_term_after_move_is_wrong_and_rebuilt_term_is_right():
    """FiPy caches geometry in terms: a term built before `move` silently uses the old mesh."""
    from fipy import CellVariable, DiffusionTerm

    from fvcell.fvmesh import FVMesh

    d, topo = mesh_and_topology(300)
    mesh = FVMesh(d.points, topo.triangles)
    u = CellVariable(mesh=mesh, value=np.asarray(mesh.x) ** 2)
    term = DiffusionTerm(1.0)
    term.justResidualVector(var=u)  # builds and caches geometry
    mesh.move(d.points * [2.0, 1.0])  # a non-similar move (a uniform scaling leaves |f|/d unchanged)
    u.value = np.asarray(mesh.x) ** 2
    stale = np.asarray(term.justResidualVector(var=u))
    fresh = np.asarray(DiffusionTerm(1.0).justResidualVector(var=u))
    # what each one is, exactly: the stale term is the old mesh's operator applied to the new values,
    # the rebuilt one is the operator of a mesh built afresh at the moved points
    old_mesh = FVMesh(d.points, topo.triangles)
    on_old = np.asarray(DiffusionTerm(1.0).justResidualVector(var=CellVariable(mesh=old_mesh, value=np.asarray(u.value))))
    new_mesh = FVMesh(d.points * [2.0, 1.0], topo.triangles)
    on_new = np.asarray(DiffusionTerm(1.0).justResidualVector(var=CellVariable(mesh=new_mesh, value=np.asarray(new_mesh.x) ** 2)))
    scale = np.max(np.abs(fresh))
    print(f"\nstale vs fresh residual differ by {np.max(np.abs(stale - fresh)):.2e}; stale vs old-mesh operator "
          f"{np.max(np.abs(stale - on_old)):.1e}, fresh vs new mesh {np.max(np.abs(fresh - on_new)):.1e} (scale {scale:.2e})")
    assert np.max(np.abs(stale - on_old)) <= 1e-12 * scale
    assert np.max(np.abs(fresh - on_new)) <= 1e-12 * scale
    assert np.max(np.abs(stale - fresh)) > 1e-3 * scale


@pytest.mark.parametrize("kind", ["myosin", "actin-nonlocal"])
def test_loose_solves_are_balanced_to_round_off(kind):
    """`solvers.balance`: at a loose BiCGSTAB tolerance (1e-6) the solution still satisfies the
    summed equations, the discrete global balance, to round-off: myosin's mass is conserved and the
    actin mass change equals the summed right-hand side. Measured: 1.4e-16 (myosin) and 3.3e-15
    (actin) relative with the balance, 4.6e-8 and 3.6e-8 without it (checked on purpose)."""
    from fipy import CellVariable

    from fvcell.fvmesh import FVMesh
    from fvcell.schemes import SBDF2_STIFF
    from fvcell.solvers import JacobiBiCGSTAB, RankOneBiCGSTAB
    from fvcell.terms import (ConsistentDiffusionTerm, ImplicitReactionTerm, LagrangianTransientTerm,
                              NonlocalCouplingTerm)

    mesh = FVMesh.from_disk(disk_mesh(500))
    g, model, dt = mesh.geom, Model(), 1e-2
    V, (x, y) = g.volumes, g.centres.T
    rho_n = 1 + 0.3 * x + 0.2 * np.sin(3 * y)
    u = CellVariable(mesh=mesh, value=0.0)
    mass = LagrangianTransientTerm(var=u)
    mass.set_history(SBDF2_STIFF.c, (V * rho_n, V * rho_n))
    gamma = 1 / (1 + 2 * rho_n)
    gf = 0.5 * (gamma[g.topo.left] + gamma[np.where(g.topo.right >= 0, g.topo.right, g.topo.left)])
    if kind == "myosin":
        eq, solver = mass == ConsistentDiffusionTerm(gf, var=u), JacobiBiCGSTAB(tolerance=1e-6)
        eq.solve(var=u, dt=dt, solver=solver)
        err = abs(V @ np.array(u.value) - V @ rho_n) / (V @ rho_n)
    else:
        coupling = NonlocalCouplingTerm(model, var=u)
        coupling.set_state(rho_n)
        eq = mass == ConsistentDiffusionTerm(model.d, var=u) + ImplicitReactionTerm(-model.e, var=u) + coupling
        eq.solve(var=u, dt=dt, solver=RankOneBiCGSTAB(coupling, tolerance=1e-6))
        r = np.array(u.value)
        # the summed equations: Σ (1.5 V r − 1.5 V ρⁿ)/τ = Σ (V g* (ρtot − V·r)/|Ω| − e V r), K's columns summing to zero
        gstar = model.k3 * rho_n ** 2 / (1 + rho_n ** 2) + model.k4
        lhs = 1.5 * (V @ r - V @ rho_n) / dt
        rhs = (V @ gstar) * (model.rho_tot - V @ r) / V.sum() - model.e * (V @ r)
        err = abs(lhs - rhs) / (1.5 * (V @ rho_n) / dt)
    print(f"\n{kind}: balance error {err:.1e} relative at BiCGSTAB tolerance 1e-6")
    assert err <= 1e-13


def test_transport_solves_start_from_their_kept_solutions(monkeypatch):
    """The run's transport solvers (`solvers.JacobiBiCGSTAB`, `Transport`) keep their last
    TRANSPORT_KEEP solutions and start BiCGSTAB from the minimal-residual combination of them and
    the extrapolated guess: on the paper's scene at 2k cells and τ = 1e-3 (2-SBDF), steps 8–16 take
    3.0 BiCGSTAB iterations a solve against 6.2 from the guess alone (measured), and the solutions
    agree to what the solve's tolerance allows (relative residual 1e-12 times the condition number;
    measured 8e-11 apart in ρ)."""
    import scipy.sparse.linalg as spla

    from fvcell import solvers
    from fvcell.simulation import initial_stepper, make_setup

    real = spla.bicgstab

    def run(keep):
        iterations = []

        def counted(*a, **k):
            n = [0]
            out = real(*a, callback=lambda xk: n.__setitem__(0, n[0] + 1), **k)
            iterations.append(n[0])
            return out

        monkeypatch.setattr(spla, "bicgstab", counted)
        if not keep:
            monkeypatch.setattr(solvers._KeepsSolutions, "_remember", lambda self, x: x)
        st = initial_stepper(make_setup("paper-uniform", cells=2000, dt=1e-3, rtol=0.0, scheme="sbdf2"))
        for i in range(16):
            if i == 8:
                iterations.clear()
            st.step()
        monkeypatch.undo()
        kept = [len(s.kept) for s in (st.transport.myosin_solver, st.transport.actin_solver)]
        return np.mean(iterations), st.level, kept

    warm, lev, kept = run(True)
    cold, lev0, kept0 = run(False)
    diff = max(np.abs(a - b).max() / np.abs(b).max() for a, b in ((lev.rho_a, lev0.rho_a), (lev.rho_m, lev0.rho_m)))
    print(f"\nBiCGSTAB iterations a solve: {warm:.1f} warm, {cold:.1f} from the guess; ρ apart {diff:.1e}")
    assert kept == [solvers.TRANSPORT_KEEP] * 2 and kept0 == [0, 0]
    assert warm <= 0.6 * cold
    assert diff <= 1e-9
