"""fvcell's FiPy terms, solvers and moving FVMesh: FiPy carries the run (issue 12).

- the mesh moved by `set_geometry` is the mesh FiPy's own `_setGeometry` makes (every array);
- the terms assemble, through FiPy's term algebra, exactly the operators of the discretisation;
- the default run solves transport and force balance by FiPy `Term.solve` with fvcell's terms;
- stock FiPy terms added to fvcell's equations see the moving mesh;
- myosin mass is conserved to 1e-12 over 200 moving steps through the FiPy route;
- FiPy's own solvers can stand in for fvcell's.
"""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from fipy import CellVariable, DiffusionTerm, ImplicitSourceTerm
from fipy.solvers.scipy import LinearLUSolver

from fvcell import force_balance as fb
from fvcell.fvmesh import FVMesh, refresh_terms
from fvcell.geometry import Topology, geometry
from fvcell.mesh import disk_mesh
from fvcell.parameters import Model
from fvcell.schemes import BE, SBDF2, SBDF2_STIFF
from fvcell.force_balance import ViscousLU
from fvcell.solvers import JacobiBiCGSTAB, RankOneBiCGSTAB, _Matrix, jacobi_bicgstab
from fvcell.stepper import Flow, Stepper
from fvcell.terms import (ConsistentDiffusionTerm, ExplicitReactionTerm, ImplicitReactionTerm, LagrangianTransientTerm,
                          NonlocalCouplingTerm, diffusion_matrix)

FIPY_ARRAYS = ("_faceCenters", "_faceAreas", "_cellCenters", "_internalFaceToCellDistances",
               "_cellToFaceDistanceVectors", "_internalCellDistances", "_cellDistanceVectors", "faceNormals",
               "_cellVolumes", "_faceCellToCellNormals", "_faceTangents1", "_faceTangents2", "_cellToCellDistances",
               "_cellAreas", "_cellNormals", "_scaledFaceAreas", "_scaledCellVolumes", "_scaledCellCenters",
               "_scaledFaceToCellDistances", "_scaledCellDistances", "_scaledCellToCellDistances", "_areaProjections",
               "_faceToCellDistances", "_cellDistances", "_faceToCellDistanceRatio", "_faceAspectRatios")


def moved_points(d, seed=0):
    """A non-similar smooth motion of the disk's vertices (stretch, shear, wobble)."""
    x, y = d.points.T
    return np.column_stack([1.3 * x + 0.2 * y + 0.05 * np.sin(3 * y), 0.8 * y + 0.04 * np.cos(2 * x)])


def test_set_geometry_is_fipys_own_geometry():
    """Every geometric array FiPy's `_setGeometry` makes equals the one `set_geometry` makes from
    fvcell's geometry, masks included (measured: ≤ 1.3e-15 absolute, the face aspect ratios)."""
    d = disk_mesh(500)
    pts = moved_points(d)
    a, b = FVMesh.from_disk(d), FVMesh.from_disk(d)
    a.move(pts)
    b.set_geometry(pts, geometry(b.topo, pts))
    for name in FIPY_ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert np.shape(x) == np.shape(y), name
        assert np.array_equal(np.ma.getmaskarray(x), np.ma.getmaskarray(y)), name
        keep = ~np.ma.getmaskarray(x)
        assert np.max(np.abs(np.ma.filled(x, 0) - np.ma.filled(y, 0)) * keep) <= 1e-13, name


def test_terms_assemble_the_scheme_through_fipys_algebra():
    """LagrangianTransientTerm == ConsistentDiffusionTerm + ImplicitReactionTerm + ExplicitReactionTerm,
    as FiPy's `_BinaryTerm` assembles it: exactly c0 V/τ − K + e V, and the scheme's right-hand side."""
    d = disk_mesh(400)
    mesh = FVMesh.from_disk(d)
    g = mesh.geom
    rho = CellVariable(mesh=mesh, value=1.0 + g.centres[:, 0])
    m1, m2, q1, q2 = (np.linspace(1, 2, mesh.numberOfCells) * k for k in (1.0, 0.9, 3.0, 2.5))
    gam = np.linspace(0.5, 1.5, len(g.lengths))
    mass, expl = LagrangianTransientTerm(var=rho), ExplicitReactionTerm(var=rho)
    mass.set_history(SBDF2.c, (m1, m2))
    expl.set_history(SBDF2.r, (q1, q2))
    eq = mass == ConsistentDiffusionTerm(gam, var=rho) + ImplicitReactionTerm(-500.0, var=rho) + expl
    dt = 2e-3
    _, M, b = eq._buildAndAddMatrices(rho, _Matrix, dt=dt)
    A = sp.diags(1.5 * g.volumes / dt + 500.0 * g.volumes) - diffusion_matrix(g, gam)
    assert abs(M.matrix - A).max() <= 1e-12 * abs(A).max()
    b_ref = -(-2.0 * m1 + 0.5 * m2) / dt + 2.0 * q1 - 1.0 * q2
    assert np.max(np.abs(b - b_ref)) <= 1e-13 * np.max(np.abs(b_ref))
    # negation and a number times a term scale the values
    _, M2, _ = (-2.0 * ConsistentDiffusionTerm(gam, var=rho))._buildAndAddMatrices(rho, _Matrix, dt=dt)
    assert abs(M2.matrix + 2.0 * diffusion_matrix(g, gam)).max() == 0.0


def test_default_run_is_solved_by_fipy_term_solve_with_fvcell_terms(monkeypatch):
    """Every linear system of a default run (error-controlled steps, sbdf2-newton) goes through
    FiPy's `Term.solve`: the force balance eq_x & eq_y once a level, myosin and actin once a tried
    step, each an equation of fvcell's terms and an fvcell solver."""
    import fipy.terms.term as fterm

    import fvcell
    from fvcell.fvmesh import _leaves
    from fvcell.terms import FvTerm

    calls = []
    real = fterm.Term.solve

    def spy(self, var=None, solver=None, boundaryConditions=(), dt=None):
        calls.append((type(solver).__name__, sorted({type(t).__name__ for t in _leaves(self)}),
                      all(isinstance(t, FvTerm) for t in _leaves(self))))
        return real(self, var=var, solver=solver, boundaryConditions=boundaryConditions, dt=dt)

    monkeypatch.setattr(fterm.Term, "solve", spy)
    r = fvcell.run("paper-uniform", cells=300, t_end=5e-3, figures=False)
    st = r.stepping
    steps, tries = st["steps"], st["accepted"] + st["rejected"] + st["failed"]
    kinds = {c[0] for c in calls}
    assert steps > 5 and len(calls) == (steps + 1) + 2 * tries   # + the force balance of the last level
    assert kinds == {"ViscousLU", "JacobiBiCGSTAB", "RankOneBiCGSTAB"} and all(c[2] for c in calls)
    assert sum("ViscousStressTerm" in c[1] for c in calls) == steps + 1
    assert sum("ConsistentDiffusionTerm" in c[1] and "LagrangianTransientTerm" in c[1] for c in calls) == 2 * tries


def test_stock_fipy_terms_see_the_moving_mesh():
    """A stock ImplicitSourceTerm and DiffusionTerm added to fvcell's equation, solved once, then the
    mesh moved: the next solve equals the same hand-built equation on a fresh mesh at those vertices
    (measured 0.0 / round-off); without `refresh_terms` FiPy's cached geometry gives another answer."""
    d = disk_mesh(400)
    pts = moved_points(d)

    def equation(mesh):
        u = CellVariable(mesh=mesh, value=0.0)
        mass = LagrangianTransientTerm(var=u)
        eq = mass == (ConsistentDiffusionTerm(0.3, var=u) + ImplicitSourceTerm(coeff=-2.0, var=u)
                      + DiffusionTerm(coeff=0.1, var=u))
        return u, mass, eq

    def solve(mesh, u, mass, eq, refresh=True):
        g = mesh.fv_geometry()
        x, y = g.centres.T
        mass.set_history(BE.c, (g.volumes * (1 + x * x + 0.5 * y), None))
        if refresh:
            refresh_terms(eq)
        eq.solve(var=u, dt=1e-2, solver=LinearLUSolver(tolerance=1e-15))
        return np.array(u.value)

    moved = FVMesh.from_disk(d)
    u, mass, eq = equation(moved)
    solve(moved, u, mass, eq)                 # caches the stock terms' geometry on the old mesh
    moved.set_geometry(pts, geometry(moved.topo, pts))
    got = solve(moved, u, mass, eq)
    fresh = FVMesh(pts, d.triangles)
    want = solve(fresh, *equation(fresh))
    assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))
    u2, mass2, eq2 = equation(FVMesh.from_disk(d))
    solve(u2.mesh, u2, mass2, eq2)
    u2.mesh.set_geometry(pts, geometry(u2.mesh.topo, pts))
    stale = solve(u2.mesh, u2, mass2, eq2, refresh=False)
    assert np.max(np.abs(stale - want)) > 1e-3 * np.max(np.abs(want))


def swirl(level):
    x, y = level.points.T
    return Flow(vertex=0.3 * np.column_stack([-y + 0.2 * x * y, x + 0.1 * (1 - x * x)]))


@pytest.mark.parametrize("scheme", ["sbdf2", "sbdf2-stiff"])
def test_myosin_mass_conserved_over_200_moving_steps_through_fipy(scheme):
    """Σ V ρm through the FiPy route (Term.solve, Jacobi-BiCGSTAB) on a mesh moving by a
    non-uniform prescribed flow: |M_n/M_0 − 1| ≤ 1e-12 over 200 steps (measured 1.6e-14)."""
    d = disk_mesh(500)
    topo = Topology.from_triangles(d.triangles)
    g = geometry(topo, d.points)
    x, y = g.centres.T
    st = Stepper.start(topo, d.points, 1 + 0.3 * x, 1 + 0.5 * np.sin(2 * y), Model(), 1e-3, swirl, scheme=scheme)
    m0 = g.volumes @ st.level.rho_m
    drift = 0.0
    for _ in range(200):
        lev = st.step()
        drift = max(drift, abs(lev.geom.volumes @ lev.rho_m / m0 - 1))
    print(f"\n{scheme}: myosin mass drift over 200 moving steps {drift:.1e}")
    assert drift <= 1e-12


def test_fipys_own_solvers_stand_in():
    """FiPy's stock LinearLUSolver on fvcell's equations: the same β with friction (a regular system,
    ξ = 0.05), the same actin step with implicit decay (measured ≤ 1e-12 relative)."""
    d = disk_mesh(600)
    mesh = FVMesh.from_disk(d)
    g = mesh.geom
    x, y = g.centres.T
    ra, rm = 1 + 0.5 * (x > 0), 1 + 0.2 * y
    delta = fb.periphery(g.centres, 0.8)
    m = Model(xi=0.05, load="paper-weak-form")
    ours = fb.ForceBalance(mesh, m, delta).solve(ra, rm)
    stock = fb.ForceBalance(mesh, m, delta, solver=LinearLUSolver(tolerance=1e-15, iterations=20))
    stock.force.set_state(ra, rm, delta)
    stock.equation.solve(solver=stock.solver)
    beta = np.column_stack([b.value for b in stock.beta])
    assert np.max(np.abs(beta - ours.beta)) <= 1e-10 * np.max(np.abs(ours.beta))

    u = CellVariable(mesh=mesh, value=0.0)
    mass = LagrangianTransientTerm(var=u)
    mass.set_history(BE.c, (g.volumes * ra, None))
    eq = mass == ConsistentDiffusionTerm(0.4, var=u) + ImplicitReactionTerm(-500.0, var=u)
    eq.solve(var=u, dt=1e-3, solver=JacobiBiCGSTAB())
    a = np.array(u.value)
    eq.solve(var=u, dt=1e-3, solver=LinearLUSolver(tolerance=1e-15))
    assert np.max(np.abs(np.array(u.value) - a)) <= 1e-12 * np.max(a)


def test_nonlocal_coupling_needs_its_solver_and_matches_the_dense_solve():
    """The rank-one G-actin coupling: refused by a solver that cannot apply it; with RankOneBiCGSTAB,
    the dense solve of (c0V/τ + eV − K + u wᵀ) ρ = b + ρtot u (measured 1.4e-14 relative at a
    BiCGSTAB tolerance of 1e-14), and so is its LU fallback (Sherman–Morrison around the sparse
    factor, 1.8e-15), taken when BiCGSTAB cannot reach its tolerance (0 here)."""
    d = disk_mesh(300)
    mesh = FVMesh.from_disk(d)
    g, model, dt = mesh.geom, Model(), 1e-2
    V = g.volumes
    u = CellVariable(mesh=mesh, value=0.0)
    mass, coupling = LagrangianTransientTerm(var=u), NonlocalCouplingTerm(model, var=u)
    rho_n = 1 + 0.3 * g.centres[:, 0]
    mass.set_history(SBDF2_STIFF.c, (V * rho_n, V * rho_n))
    coupling.set_state(rho_n)
    eq = mass == ConsistentDiffusionTerm(model.d, var=u) + ImplicitReactionTerm(-model.e, var=u) + coupling
    with pytest.raises(TypeError, match="RankOneBiCGSTAB"):
        eq.solve(var=u, dt=dt, solver=JacobiBiCGSTAB())
    solver = RankOneBiCGSTAB(coupling, tolerance=1e-14)
    eq.solve(var=u, dt=dt, solver=solver)
    gstar = model.k3 * rho_n ** 2 / (1 + rho_n ** 2) + model.k4
    uu = V * gstar / V.sum()
    S = sp.diags(1.5 * V / dt + model.e * V) - diffusion_matrix(g, np.full(len(g.lengths), model.d))
    A = S.toarray() + np.outer(uu, V)
    b = (2.0 * V * rho_n - 0.5 * V * rho_n) / dt + model.rho_tot * uu
    want = np.linalg.solve(A, b)
    err = np.max(np.abs(np.array(u.value) - want)) / np.max(np.abs(want))
    x, used_lu = jacobi_bicgstab(S.tocsr(), b, 0.0, rank_one=(uu, V))
    err_lu = np.max(np.abs(x - want)) / np.max(np.abs(want))
    print(f"\nrank-one solve against the dense solve: {err:.1e}; its LU fallback {err_lu:.1e}")
    assert solver.fallbacks == 0 and err <= 1e-12
    assert used_lu and err_lu <= 1e-12


def test_viscous_solver_keeps_its_factor_and_removes_rigid_modes():
    """ViscousLU on the coupled equation: zero mean velocity and rotation, the bordered residual
    below 1e-11, one factorisation for four slightly moved meshes."""
    d = disk_mesh(800)
    mesh = FVMesh.from_disk(d)
    x, y = mesh.geom.centres.T
    delta = fb.periphery(mesh.geom.centres, 0.8)
    bal = fb.ForceBalance(mesh, Model(load="paper-weak-form"), delta)
    pts = d.points.copy()
    for _ in range(4):
        v = bal.solve(1 + 0.5 * (x > 0), 1 + 0.1 * y)
        g = mesh.geom
        R = fb.rigid_modes(g)
        V2 = np.r_[g.volumes, g.volumes]
        flat = np.r_[v.beta[:, 0], v.beta[:, 1]]
        assert np.abs(R.T @ (V2 * flat)).max() <= 1e-13 * np.abs(flat).max() and v.residual <= 1e-11  # 1.1e-14 measured
        pts = pts + 1e-3 * v.vertex
        mesh.set_geometry(pts, geometry(mesh.topo, pts))
    assert bal.solver.stats == {"factorisations": 1, "reused": 3}


def test_projected_start_is_exact_for_solutions_polynomial_in_time():
    """`solvers.projected_start` (the warm start of both kinds of solve): for A x(t) = b(t) with
    b cubic in t, x(t) is cubic too, so the span of x at four earlier times holds the next
    solution; the minimal-residual start from them (with the last solution, as the transport passes
    its guess, first) meets it to round-off (measured 9e-16 relative residual) where the last
    solution alone is 0.12 off, and it never starts worse than that guess."""
    from fvcell.solvers import projected_start

    n = 400
    rng = np.random.default_rng(4)
    A = (sp.diags(2.0 + rng.random(n)) + sp.diags(-0.4 * np.ones(n - 1), 1)
         + sp.diags(-0.55 * np.ones(n - 1), -1)).tocsr()          # non-symmetric, like advection
    B = rng.standard_normal((n, 4))
    b = lambda t: B @ np.array([1.0, t, t * t, t ** 3])
    xs = [spla.spsolve(A.tocsc(), b(t)) for t in (0.4, 0.3, 0.2, 0.1)]   # most recent first
    target = b(0.5)
    want = spla.spsolve(A.tocsc(), target)
    x0, r = projected_start(A.dot, target, [xs[0], *xs], 0.0)
    rel = lambda x: np.linalg.norm(target - A @ x) / np.linalg.norm(target)
    print(f"\nrelative residual: projected {rel(x0):.1e}, last solution {rel(xs[0]):.1e}")
    assert rel(x0) <= 1e-12 < 1e-2 < rel(xs[0])
    assert np.abs(x0 - want).max() <= 1e-11 * np.abs(want).max()
    assert np.linalg.norm(r - (target - A @ x0)) <= 1e-12 * np.linalg.norm(target)
    # three earlier solutions do not span a cubic: the start is no longer exact, but no worse
    x3, _ = projected_start(A.dot, target, xs[:3], 0.0)
    assert 1e-10 < rel(x3) <= rel(xs[0])
