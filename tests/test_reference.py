"""Verification of the independent evolving-FEM reference solver (validation/reference).

Spatial order of the force balance against the exact radial velocity, the rigid-mode handling,
2-SBDF temporal order, uniform kinetics against a stiff ODE solve, the stability threshold of
decision D7, myosin conservation on a moving mesh and the paper's qualitative claims.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fvcell.parameters import Model, Parameters
from validation.analytic import _kinetics_jac, radial_velocity, uniform_kinetics
from validation.reference import SERIES_KEYS, check_mesh, disk_mesh, periphery, quality, run, solve_velocity
from validation.reference.assembly import P1Space
from validation.reference.force import ForceBalance
from validation.reference.linear import Pattern
from validation.reference.mesh import boundary_edges, edges, signed_areas

# Degree-5, 7-point triangle rule (Strang–Fix / Dunavant): barycentric coordinates and weights.
_A1, _B1, _W1 = 0.059715871789770, 0.470142064105115, 0.132394152788506
_A2, _B2, _W2 = 0.797426985353087, 0.101286507323456, 0.125939180544827
QUAD = np.array([[1 / 3, 1 / 3, 1 / 3, 0.225],
                 [_A1, _B1, _B1, _W1], [_B1, _A1, _B1, _W1], [_B1, _B1, _A1, _W1],
                 [_A2, _B2, _B2, _W2], [_B2, _A2, _B2, _W2], [_B2, _B2, _A2, _W2]])


def fitted_order(h, err):
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def uniform_velocity(mesh, model, rho_a=1.0, rho_m=1.0):
    p, t = mesh.points, mesh.triangles
    n = len(p)
    delta = periphery(P1Space(t, n), p, model.l)
    return solve_velocity(p, t, np.full(n, rho_a), np.full(n, rho_m), delta, model)


def relative_l2_error(mesh, beta, model):
    """‖β_h − β‖ / ‖β‖ with β = u(r) e_r exact, by the 7-point rule on every triangle."""
    p, t = mesh.points, mesh.triangles
    area = signed_areas(p, t)
    e2 = x2 = 0.0
    for l1, l2, l3, w in QUAD:
        x = l1 * p[t[:, 0]] + l2 * p[t[:, 1]] + l3 * p[t[:, 2]]
        bh = l1 * beta[t[:, 0]] + l2 * beta[t[:, 1]] + l3 * beta[t[:, 2]]
        r = np.hypot(x[:, 0], x[:, 1])
        ex = (radial_velocity(r, 1.0, 1.0, model) / r)[:, None] * x
        e2 += w * area @ np.sum((bh - ex) ** 2, axis=1)
        x2 += w * area @ np.sum(ex ** 2, axis=1)
    return float(np.sqrt(e2 / x2))


@pytest.fixture(scope="module")
def meshes():
    return {n: disk_mesh(n) for n in (300, 500, 1000, 2000, 8000)}


# ----------------------------------------------------------------------------- mesh and assembly
@pytest.mark.parametrize("target", [300, 1000, 5000, 20000])
def test_mesh_structure(target):
    m = disk_mesh(target, l=0.8)
    check_mesh(m)                                             # raises if a property fails
    p, t = m.points, m.triangles
    assert abs(m.n_triangles - target) <= 0.12 * target
    assert np.all(signed_areas(p, t) > 0)
    assert np.allclose(np.hypot(*p[m.ring].T), 0.8, atol=1e-14, rtol=0)
    assert np.allclose(np.hypot(*p[m.boundary].T), 1.0, atol=1e-14, rtol=0)
    e = {tuple(x) for x in edges(t)}
    ring_pairs = np.sort(np.column_stack([m.ring, np.roll(m.ring, -1)]), axis=1)
    assert all(tuple(x) in e for x in ring_pairs)
    assert len(boundary_edges(t)) == len(m.boundary)
    assert m.min_angle > 30.0
    q = quality(p, t)
    assert q.min() > 0.75 and q.max() <= 1 + 1e-12
    # no element straddles r = l: the material δ is 0/1 with the jump on the ring polygon
    delta = periphery(P1Space(t, len(p)), p, 0.8)
    r_vert = np.hypot(*p[t].transpose(2, 0, 1))
    assert np.all(r_vert[delta == 1].min(axis=1) >= 0.8 - 1e-12)
    assert np.all(r_vert[delta == 0].max(axis=1) <= 0.8 + 1e-12)


def test_quality_and_p1_identities(meshes):
    eq = np.array([[0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])
    assert quality(eq, np.array([[0, 1, 2]]))[0] == pytest.approx(1.0, abs=1e-14)
    m = meshes[500]
    s = P1Space(m.triangles, len(m.points))
    g = s.geometry(m.points)
    one = np.ones(s.n)
    x = m.points[:, 0]
    area = g.area.sum()
    assert s.mass_apply(g, one).sum() == pytest.approx(area, rel=1e-14)
    assert np.allclose(s.mass_apply(g, one), s.integrate_basis(g), rtol=1e-13, atol=0)
    assert np.abs(np.einsum("mij,mj->mi", s.stiffness_local(g), one[s.tri])).max() < 1e-12
    # ∫ x² = xᵀ M x exactly (P1 mass matrix is exact for the product of two P1 fields)
    exact = sum(w * g.area @ (l1 * x[s.tri[:, 0]] + l2 * x[s.tri[:, 1]] + l3 * x[s.tri[:, 2]]) ** 2
                for l1, l2, l3, w in QUAD)
    assert x @ s.mass_apply(g, x) == pytest.approx(exact, rel=1e-13)
    # feedback vector: for constant ρ, L = g(ρ) H
    assert np.allclose(s.feedback(g, 2 * one), 0.8 * s.integrate_basis(g), rtol=1e-13, atol=0)


# ----------------------------------------------------------------------------- force balance
@pytest.mark.parametrize("load", ["total-stress", "paper-weak-form"])
def test_velocity_converges_to_radial_solution(load, meshes):
    model = Model(load=load)
    u1_exact = float(radial_velocity(np.array([1.0]), 1.0, 1.0, model)[0])
    h, e_l2, e_u1 = [], [], []
    print(f"\nload = {load}: uniform rho_a = rho_m = 1, exact u(1) = {u1_exact:.6f}")
    print(f"{'triangles':>9} {'h':>8} {'rel L2 err':>11} {'order':>6} {'u(1) FEM':>10} {'rel err u(1)':>12}")
    for n in (500, 2000, 8000):
        m = meshes[n]
        beta, force, torque = uniform_velocity(m, model)
        b = m.boundary
        u1 = float(np.mean(np.sum(beta[b] * m.points[b], axis=1)))
        h.append(np.sqrt(np.pi / m.n_triangles))
        e_l2.append(relative_l2_error(m, beta, model))
        e_u1.append(abs(u1 - u1_exact) / abs(u1_exact))
        order = "" if len(h) == 1 else f"{np.log(e_l2[-2] / e_l2[-1]) / np.log(h[-2] / h[-1]):6.2f}"
        print(f"{m.n_triangles:9d} {h[-1]:8.4f} {e_l2[-1]:11.3e} {order:>6} {u1:10.6f} {e_u1[-1]:12.3e}")
    p_l2, p_u1 = fitted_order(h, e_l2), fitted_order(h, e_u1)
    print(f"fitted orders: L2 {p_l2:.2f}, u(1) {p_u1:.2f}")
    assert p_l2 >= 1.7 and p_u1 >= 1.7
    assert e_l2[-1] < 2e-3 and e_u1[-1] < 5e-4


def test_zero_load_gives_zero_velocity(meshes):
    beta, force, torque = uniform_velocity(meshes[1000], Model(eta1=0.0, eta2=0.0))
    assert np.all(beta == 0.0) and np.all(force == 0.0) and torque == 0.0


def _random_state(mesh, seed=3):
    rng = np.random.default_rng(seed)
    n = len(mesh.points)
    return rng.uniform(0, 2, n), rng.uniform(0, 2, n)


def test_total_stress_load_is_balanced(meshes):
    m = meshes[1000]
    rho_a, rho_m = _random_state(m)
    model = Model()
    beta, force, torque = solve_velocity(m.points, m.triangles, rho_a, rho_m,
                                         periphery(P1Space(m.triangles, len(m.points)), m.points, 0.8), model)
    scale = model.eta2 * rho_a.max() * np.pi          # load scale: |f| times area
    assert np.all(np.abs(force) <= 1e-12 * scale) and abs(torque) <= 1e-12 * scale
    # ... while the literal weak form has a real net force for the same state (D2)
    _, f2, _ = solve_velocity(m.points, m.triangles, rho_a, rho_m,
                              periphery(P1Space(m.triangles, len(m.points)), m.points, 0.8),
                              Model(load="paper-weak-form"))
    assert np.hypot(*f2) > 1e-3 * scale


@pytest.mark.parametrize("load", ["total-stress", "paper-weak-form"])
def test_rigid_constraints_match_explicit_bordered_system(load, meshes):
    """The block elimination equals a direct solve of [[A, Cᵀ], [C, 0]] and meets C β = 0."""
    m = meshes[500]
    p, t = m.points, m.triangles
    n = len(p)
    rho_a, rho_m = _random_state(m, seed=7)
    model = Model(load=load)
    space = P1Space(t, n)
    delta = periphery(space, p, 0.8)
    beta, _, _ = solve_velocity(p, t, rho_a, rho_m, delta, model)
    fb = ForceBalance(space, 0.0, p)
    geo = space.geometry(p)
    pattern = Pattern(np.repeat(fb.ldof, 6, 1), np.tile(fb.ldof, (1, 6)), (2 * n, 2 * n))
    a = pattern.csr(fb.element_matrix(geo))
    r = fb.rigid_modes(geo, space.centroid(geo))
    assert np.abs(a @ r).max() < 1e-12                    # the kernel is exactly the rigid modes
    mr = np.column_stack([np.concatenate([space.mass_apply(geo, r[:n, k]), space.mass_apply(geo, r[n:, k])])
                          for k in range(3)])
    big = sp.bmat([[a, sp.csr_matrix(mr)], [sp.csr_matrix(mr.T), None]]).tocsc()
    rhs = np.concatenate([fb.load(geo, rho_a, rho_m, delta, model), np.zeros(3)])
    direct = spla.spsolve(big, rhs)[:2 * n]
    mine = np.concatenate([beta[:, 0], beta[:, 1]])
    assert np.abs(mine - direct).max() <= 1e-10 * np.abs(direct).max()
    assert np.abs(mr.T @ mine).max() <= 1e-12 * np.abs(mine).max()


def test_small_friction_tends_to_the_constrained_solution(meshes):
    m = meshes[1000]
    b0, _, _ = uniform_velocity(m, Model())
    b1, _, _ = uniform_velocity(m, Model(xi=1e-6))
    b2, _, _ = uniform_velocity(m, Model(xi=1.0))
    assert np.abs(b1 - b0).max() < 1e-4 * np.abs(b0).max()
    assert np.abs(b2 - b0).max() > 1e-2 * np.abs(b0).max()    # friction does act


# ----------------------------------------------------------------------------- time stepping
def _fixed_disk(dt, t_end, **extra):
    return Parameters().with_overrides({"eta1": 0.0, "eta2": 0.0, "dt": dt, "t_end": t_end, **extra})


def test_sbdf2_temporal_order_fixed_disk(meshes):
    """Actin: 2-SBDF order 2. Myosin: the paper's lagged S(ρaⁿ) (eq 3.38a) is first order;
    extrapolating the coefficient, S(2ρaⁿ − ρaⁿ⁻¹), restores order 2 (diagnosis, not the default)."""
    mesh, T = meshes[500], 0.048
    dts = [2e-3, 1e-3, 5e-4]
    runs = {dt: run("paper-uniform", _fixed_disk(dt, T), mesh=mesh) for dt in dts + [1.25e-4]}
    ref = runs[1.25e-4]
    assert ref.series["t"][-1] == pytest.approx(T) and np.all(ref.beta == 0)
    ea = [np.abs(runs[dt].rho_a - ref.rho_a).max() for dt in dts]
    em = [np.abs(runs[dt].rho_m - ref.rho_m).max() for dt in dts]
    pa, pm = fitted_order(dts, ea), fitted_order(dts, em)
    print(f"\nactin max errors {ea} order {pa:.2f}; myosin (lagged S) {em} order {pm:.2f}")
    assert 1.7 <= pa <= 2.3
    assert 0.8 <= pm <= 1.3
    # dt = 4e-3 exceeds the D7 bound tau*|lambda| < 4/3 (|lambda| ~ 390): the actin error explodes
    bad = run("paper-uniform", _fixed_disk(4e-3, T), mesh=mesh)
    assert np.abs(bad.rho_a - ref.rho_a).max() > 1e3 * ea[0]
    dts2 = [1e-3, 5e-4, 2.5e-4]
    ex = {dt: run("paper-uniform", _fixed_disk(dt, T), mesh=mesh, myosin_coefficient="extrapolated")
          for dt in dts2 + [6.25e-5]}
    em2 = [np.abs(ex[dt].rho_m - ex[6.25e-5].rho_m).max() for dt in dts2]
    print(f"myosin (extrapolated S) {em2} order {fitted_order(dts2, em2):.2f}")
    assert np.log2(em2[1] / em2[2]) >= 1.7


@pytest.mark.parametrize("rho_tot", [5.0, 10.0, 16.0])
def test_uniform_kinetics_against_ode(rho_tot):
    mesh = disk_mesh(120)
    area = float(signed_areas(mesh.points, mesh.triangles).sum())
    dts, errs = [5e-4, 2.5e-4, 1.25e-4], []
    for dt in dts:
        p = _fixed_disk(dt, 0.1, epsilon=0.0, rho_tot=rho_tot)
        res = run("paper-uniform", p, mesh=mesh)
        s = res.series
        assert np.ptp(res.rho_a) < 1e-12 and np.all(s["area"] == s["area"][0])   # stays uniform
        exact = uniform_kinetics(s["t"], p.model, 1.0, area=area)
        errs.append(np.abs(s["actin_mass"] / s["area"] - exact).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print(f"\nrho_tot = {rho_tot}: max errors {errs}, orders {orders}")
    assert np.all((orders >= 1.7) & (orders <= 2.3))
    assert errs[-1] < 2e-3


@pytest.mark.parametrize("rho_tot", [5.0, 10.0, 16.0])
def test_d7_explicit_reaction_stability_threshold(rho_tot):
    """2-SBDF with explicit reaction is stable for tau*lambda in (-4/3, 0), lambda the linearised
    rate at the steady state: 0.9x the bound settles, 1.1x ends in a period-2 oscillation. For
    rho_tot = 5 the bound from the end state (-480: 2.78e-3) is the one that matters, not the
    initial transient's (-607: 2.2e-3 in D7): 0.9x = 2.5e-3 is stable."""
    mesh = disk_mesh(120)
    area = float(signed_areas(mesh.points, mesh.triangles).sum())
    model = Model(eta1=0.0, eta2=0.0, rho_tot=rho_tot)
    steady = uniform_kinetics([0.0, 2.0], model, 1.0, area=area)[-1]
    tau_c = (4 / 3) / -_kinetics_jac(steady, area, model)
    out = {}
    for f in (0.9, 1.1):
        dt = round(f * tau_c, 7)
        s = run("paper-uniform", _fixed_disk(dt, round(1.0 / dt) * dt, epsilon=0.0, rho_tot=rho_tot),
                mesh=mesh).series
        out[f] = s["actin_mass"][-6:] / s["area"][-6:]
    assert np.abs(out[0.9] - steady).max() < 1e-8
    assert np.abs(out[1.1] - steady).min() > 0.05 * steady
    assert np.abs(np.diff(out[1.1])).min() > 0.1 * steady


def test_myosin_mass_conserved_on_moving_mesh():
    p = Parameters().with_overrides({"cells": 1000, "dt": 1e-3, "t_end": 0.1})
    res = run("paper-polarized", p)
    s = res.series
    assert len(s["t"]) == 101
    assert np.ptp(s["area"]) > 1e-3                          # the mesh did move
    assert np.abs(s["myosin_mass"] / s["myosin_mass"][0] - 1).max() <= 1e-12
    assert np.allclose(s["total_actin"], p.model.rho_tot, rtol=1e-13)


def test_series_and_result_shape():
    p = Parameters().with_overrides({"cells": 300, "dt": 1e-3, "t_end": 0.025})
    seen = []
    res = run("paper-uniform", p, record_every=10, progress=lambda k, n, t: seen.append(k))
    assert set(res.series) == set(SERIES_KEYS)
    assert np.allclose(res.series["t"], [0.0, 0.01, 0.02, 0.025])
    assert seen == list(range(1, 26))
    n = len(res.points)
    assert res.rho_a.shape == (n,) and res.beta.shape == (n, 2) and res.n_cells == len(res.triangles)
    assert res.series["max_speed"][-1] == pytest.approx(np.hypot(*res.beta.T).max(), rel=1e-14)
    assert res.wall_time > 0 and res.min_angle > 30


def test_current_radius_periphery_differs_from_material(meshes):
    m = meshes[1000]
    space = P1Space(m.triangles, len(m.points))
    moved = m.points + [0.05, 0.0]
    assert np.sum(periphery(space, moved, 0.8) != periphery(space, m.points, 0.8)) > 20
    # strong protrusion so the cell moves past the element size within a short run
    base = {"cells": 1000, "dt": 2e-3, "t_end": 0.3, "eta2": 1.0}
    r1 = run("paper-polarized", Parameters().with_overrides(base), mesh=m)
    r2 = run("paper-polarized", Parameters().with_overrides({**base, "periphery": "current-radius"}), mesh=m)
    s1, s2 = r1.series, r2.series
    assert s1["max_speed"][0] == s2["max_speed"][0]           # identical at t = 0
    flipped = np.sum(periphery(space, r2.points, 0.8) != periphery(space, m.points, 0.8))
    assert flipped > 0
    assert abs(s1["centroid_x"][-1] - s2["centroid_x"][-1]) > 1e-4


def test_failure_names_step_and_time():
    p = Parameters().with_overrides({"cells": 300, "dt": 0.05, "t_end": 1.0, "eta2": 100.0})
    with pytest.raises(RuntimeError, match=r"step \d+ \(t = [0-9.e+-]+\) in mesh update: .*inverted"):
        run("paper-polarized", p)


# ----------------------------------------------------------------------------- the paper's claims
@pytest.fixture(scope="module")
def claim_runs():
    mesh = disk_mesh(1000)
    out = {}
    for rt in (5.0, 10.0, 16.0):
        p = Parameters().with_overrides({"rho_tot": rt, "dt": 1e-3, "t_end": 0.3, "cells": 1000})
        out[rt] = run("paper-uniform", p, mesh=mesh, record_every=50).series
    p = Parameters().with_overrides({"dt": 1e-3, "t_end": 0.3, "cells": 1000})
    out["polarized"] = run("paper-polarized", p, mesh=mesh, record_every=50).series
    return out


def test_paper_claim_area_growth_depends_on_total_actin(claim_runs):
    change = {rt: claim_runs[rt]["area"][-1] / claim_runs[rt]["area"][0] - 1 for rt in (5.0, 10.0, 16.0)}
    print(f"\nrelative area change by t = 0.3 (total-stress): {change}")
    assert change[5.0] < -1e-3
    assert change[10.0] > 1e-3
    assert change[16.0] > 2 * change[10.0]
    for s in claim_runs.values():
        assert np.abs(np.column_stack([s["net_force_x"], s["net_force_y"], s["net_torque"]])).max() < 1e-14


def test_paper_claim_polarized_cell_moves_to_actin_side(claim_runs):
    s = claim_runs["polarized"]
    print(f"\npolarized centroid_x: {s['centroid_x']}")
    assert np.all(np.diff(s["centroid_x"]) > 0)
    assert s["centroid_x"][-1] > 3e-3
    assert abs(s["centroid_y"][-1]) < 0.05 * s["centroid_x"][-1]


def test_reference_shares_no_numerical_code_with_fvcell():
    """The reference may import from fvcell only the parameter and scene definitions (and those two
    import no fvcell numerics), so an error in one solver cannot hide in the other."""
    import ast
    from pathlib import Path

    import fvcell
    import validation.reference

    def fvcell_imports(path):
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                name = ("fvcell." + node.module) if node.level and path.parent.name == "fvcell" else node.module
                out.add(name)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
        return {m for m in out if m == "fvcell" or m.startswith("fvcell.")}

    ref_dir = Path(validation.reference.__file__).parent
    used = set().union(*(fvcell_imports(p) for p in ref_dir.glob("*.py")))
    assert used == {"fvcell.parameters", "fvcell.scenes"}, used
    pkg = Path(fvcell.__file__).parent
    assert fvcell_imports(pkg / "scenes.py") == {"fvcell.parameters"}
    assert fvcell_imports(pkg / "parameters.py") == set()
