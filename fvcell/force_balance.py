"""The viscous force balance as FiPy's coupled equation eq_x & eq_y: velocity β from the active stress.

Paper eq 2.4a, ∇·(σv + σmyo + σpoly) = 0, σv = ∇β + ∇βᵀ, with boundary condition 2.6b; its FEM form
is eqs 3.26–3.28, solved once per step (eq 3.38c) on the current mesh. With σa = −f I,
f = δ η2 ρa − η1 ρm, and friction ξ ≥ 0 (D2), per triangle i:  Σ_faces |f| σv n + load_i − ξ V_i β_i = 0,

    eq_c = ViscousStressTerm(c, (β1, β2)) + LoadTerm(c, β_c) [− ImplicitSourceTerm(ξ, β_c)] == 0,   c = x, y,

written once per run (`ForceBalance`) and solved by `(eq_x & eq_y).solve(solver=ViscousLU(...))`,
which keeps the SuperLU factor across steps and removes the rigid modes (D2; `fvcell.solvers`).
The operators are those of `fvcell.stress` (the consistent face gradient, the two D1 loads, the
interface-split interpolation at δ's ring); friction is FiPy's own ImplicitSourceTerm.

`solve` / `solve_load` are one-shot forms of the same equation (tests, studies). `solve_fipy` is the
test oracle: FiPy's stock DiffusionTerm for the two-point part, the rest swept as a source.

>>> from fvcell.fvmesh import FVMesh
>>> from fvcell.mesh import disk_mesh
>>> from fvcell.parameters import Model
>>> mesh = FVMesh.from_disk(disk_mesh(600))
>>> delta = periphery(mesh.geom.centres, 0.8)
>>> fb = ForceBalance(mesh, Model(), delta)
>>> v = fb.solve(np.ones(mesh.numberOfCells), np.ones(mesh.numberOfCells))
>>> x = mesh.points
>>> rim = np.abs(np.hypot(*x.T) - 1) < 1e-12
>>> u = np.sum(v.vertex[rim] * x[rim], 1)   # radial velocity at r = 1; exact 0.18 J − 0.01 ρm, J = η2 ρa
>>> print(f"{u.mean():.3f} {0.18 * 0.112 - 0.01:.3f}", v.residual < 1e-12)
0.010 0.010 True
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .parameters import LOADS  # noqa: F401
from .geometry import stencil_matrix
from .solvers import ViscousLU
from .stress import (Operator, active_stress, consistent_geometry, loads, periphery,  # noqa: F401
                     rigid_modes, split_weights)
from .terms import ActiveStress, LoadTerm, PrescribedForce, ViscousStress


@dataclass(frozen=True)
class Velocity:
    """beta (Nc, 2) at cell centres (vertex values P @ beta); net_force (2,), net_torque of the
    load; multiplier (3,): λ of the removed rigid load Bλ (zeros for ξ > 0); load (Nc, 2); residual:
    ‖load − Kβ − Bλ‖/‖load‖; iterations: refinement steps (0: fresh factor) or FiPy sweeps."""

    beta: np.ndarray
    net_force: np.ndarray
    net_torque: float
    multiplier: np.ndarray
    load: np.ndarray
    residual: float
    iterations: int
    seconds: float
    vertex: np.ndarray | None = None  # (Nv, 2) vertex velocities with the interface-split P




class ForceBalance:
    """The force balance on the FVMesh `mesh` (eqs 2.4a, 3.26–3.28) as one coupled FiPy equation,
    `equation` = eq_x & eq_y in the CellVariables `beta` = (β1, β2), with its `solver` (default
    ViscousLU: kept factor, rigid modes removed when ξ = 0). Write it once; `solve(ρa, ρm)` each step
    on the mesh as it is then. `delta`: the periphery δ per cell (D4); `split`: interface vertices of δ
    interpolate side by side (`stress.split_weights`); `load`: a `terms.PrescribedForce` instead of
    the active stress."""

    def __init__(self, mesh, model, delta, *, split: bool = True, load=None, solver=None):
        from fipy import ImplicitSourceTerm

        from .fvmesh import FVCellVariable

        self.mesh, self.model = mesh, model
        self.delta = np.asarray(delta, float)
        self.beta = (FVCellVariable(mesh=mesh, name="beta1", value=0.0), FVCellVariable(mesh=mesh, name="beta2", value=0.0))
        self.stress = ViscousStress(mesh.topo, self.delta if split else None)
        self.force = ActiveStress(mesh.topo, model) if load is None else load
        T = self.stress.terms(self.beta)
        eqs = []
        for c in range(2):
            eq = T[c] + LoadTerm(self.force, c, var=self.beta[c])
            if model.xi > 0:  # cell–substrate drag ξβ (D2): FiPy's own term
                eq = eq - ImplicitSourceTerm(coeff=model.xi, var=self.beta[c])
            eqs.append(eq == 0)
        self.equation = eqs[0] & eqs[1]
        if [id(v) for v in self.equation._vars] != [id(b) for b in self.beta]:
            raise RuntimeError("ForceBalance: FiPy ordered the coupled variables other than (beta1, beta2)")
        self.solver = solver if solver is not None else ViscousLU(rigid=model.xi == 0)

    def solve(self, rho_a=None, rho_m=None, delta=None) -> Velocity:
        """β on the mesh as it is now, for cell states ρa, ρm (ignored with a prescribed load) and,
        if given, a new δ (the current-radius periphery)."""
        from .fvmesh import refresh_terms

        t0 = time.perf_counter()
        if delta is not None and not np.array_equal(delta, self.delta):
            self.delta = np.asarray(delta, float)
            if self.stress.delta is not None:
                self.stress.set_delta(self.delta)
        if isinstance(self.force, ActiveStress):
            self.force.set_state(rho_a, rho_m, self.delta)
        refresh_terms(self.equation)
        self.equation.solve(solver=self.solver)
        geom = self.mesh.geom
        beta = np.column_stack([np.asarray(b.value) for b in self.beta])
        load, force, torque = self.force.compute(geom)
        P = stencil_matrix(self.mesh.topo, self.stress.weights(geom))
        s = self.solver
        return Velocity(beta, np.asarray(force, float), float(torque), np.asarray(s.multiplier, float), load,
                        float(s.residual), int(s.refinements), time.perf_counter() - t0, P @ beta)


def solve(topo, geom, rho_a, rho_m, delta, model, *, solver=None, split: bool = True) -> Velocity:
    """One solve of the force balance for cell states ρa, ρm and periphery δ on `geom` (a Geometry
    of `topo`): `ForceBalance` on the topology's kept FVMesh. `solver`: a ViscousLU to reuse (its
    kept factor), default a fresh one."""
    from .fvmesh import mesh_of

    return ForceBalance(mesh_of(_of(topo, geom)), model, delta, split=split, solver=solver).solve(rho_a, rho_m)


def solve_load(topo, geom, load, xi: float = 0.0, *, delta=None, solver=None) -> Velocity:
    """Test hook: solve with a prescribed cell force load (Nc, 2) (∫ body force + ∮ traction);
    torque about the centroid from the cell centres; δ only for the interface-split interpolation."""
    from .fvmesh import mesh_of
    from .parameters import Model

    nc = topo.n_cells
    fb = ForceBalance(mesh_of(_of(topo, geom)), Model(xi=xi), np.zeros(nc) if delta is None else delta,
                      split=delta is not None, load=PrescribedForce(load), solver=solver)
    return fb.solve()


def _of(topo, geom):
    if geom.topo is not topo:
        raise ValueError("the geometry was not computed for this topology (use fvcell.geometry.geometry(topo, points))")
    return geom


def solve_fipy(mesh, topo, geom, rho_a, rho_m, delta, model, *, tol: float = 1e-10, max_sweeps: int = 2000,
               split: bool = True, eps: float = 1.0) -> Velocity:
    """The same discretisation as coupled FiPy equations on the FVMesh `mesh`, swept to convergence.

    x: DiffusionTerm(c11, b1) + DiffusionTerm(c12, b2) − ImplicitSourceTerm(ξ or ε, b1) + s_x = 0,
    y alike. FiPy's stock tensor coefficient (implicit n·Γ·n A/d plus an explicit tangential part
    from its Green–Gauss cell gradients, harmonically averaged, on all faces, boundary included) is
    inconsistent here, so each block gets the projected scalar face coefficient
    c_cd = (n·Γ_cd·n) d/(e·n) (d: FiPy's cell distance): DiffusionTerm then has no explicit part and
    its flux is the two-point part of the consistent traction, |f| (n·Γ·n)(β_R − β_L)/(e·n). The
    CellVariable s (updated each sweep) holds the rest of the consistent traction
    (`consistent_geometry`), the load, −Bλ and ε V β^k (ε V makes FiPy's matrix regular; it cancels
    at convergence). ξ = 0: β is projected off the rigid modes after each sweep; λx,y = F/|Ω|
    exactly; the swept solution is affine in λrot, so sweeps run for the load and for −B_rot and
    are combined so that the rotation removed by the projection vanishes. ξ > 0: after each sweep a
    coarse correction in the rigid modes (Rᵀ(r − ξ V R a) = 0), the slow modes of the plain sweep.
    Stops when max|Δβ| <= tol max|β|. Velocity.iterations counts all sweeps.
    """
    from fipy import CellVariable, DiffusionTerm, FaceVariable, ImplicitSourceTerm, LinearLUSolver

    t0, nc, inner = time.perf_counter(), topo.n_cells, topo.interior
    if not (np.array_equal(np.asarray(mesh.faceCellIDs[0]), topo.left)
            and np.allclose(np.asarray(mesh.cellCenters).T, geom.centres, atol=1e-12)):
        raise ValueError("solve_fipy: mesh does not match topo/geom (face order, left cells, centres)")
    g = consistent_geometry(topo, geom, delta if split else np.zeros(nc))
    load, force, torque = loads(topo, g, active_stress(rho_a, rho_m, delta, model), model.load)
    L, R = topo.left, np.where(inner, topo.right, 0)
    n, d, cen = np.asarray(mesh.faceNormals).T, np.asarray(mesh._cellDistances), np.asarray(mesh.cellCenters).T
    en = np.where(inner, np.sum((cen[R] - cen[L]) * n, 1), 1.0)  # FiPy's own geometry
    nx, ny = n[:, 0], n[:, 1]
    alpha = np.array([[2 * nx * nx + ny * ny, nx * ny], [nx * ny, nx * nx + 2 * ny * ny]])  # (c, d, face)
    b = [CellVariable(mesh=mesh, value=0.0) for _ in range(2)]
    src = [CellVariable(mesh=mesh, value=0.0) for _ in range(2)]
    eqs = [sum((DiffusionTerm(coeff=FaceVariable(mesh=mesh, value=np.where(inner, alpha[c, k] * d / en, 0.0)), var=b[k])
                for k in range(2)), start=0) - ImplicitSourceTerm(coeff=model.xi or eps, var=b[c]) + src[c] == 0
           for c in range(2)]
    eq, solver = eqs[0] & eqs[1], LinearLUSolver(tolerance=1e-15, iterations=10)
    V, Gx, Gy, wl = g.volumes, g.Gx, g.Gy, g.lengths * inner
    Rm, vol2 = rigid_modes(g), np.r_[V, V]
    G = Rm.T @ (vol2[:, None] * Rm)

    def divergences(beta):
        """Per cell (Nc, 2): Σ |f| consistent traction and Σ |f| two-point part, interior faces."""
        gx, gy = Gx @ beta, Gy @ beta
        t = np.column_stack([2 * gx[:, 0] * nx + (gy[:, 0] + gx[:, 1]) * ny, (gx[:, 1] + gy[:, 0]) * nx + 2 * gy[:, 1] * ny])
        tp = np.einsum("cdf,fd->fc", alpha, (beta[R] - beta[L]) / en[:, None])
        return g.C @ (wl[:, None] * t), g.C @ (wl[:, None] * tp)

    def sweeps(rhs):
        beta, c = np.zeros((nc, 2)), np.zeros(3)
        for k in range(1, max_sweeps + 1):
            cons, tp = divergences(beta)
            s = rhs + cons - tp + (eps * V[:, None] * beta if model.xi == 0 else 0.0)
            for i in range(2):
                b[i].setValue(beta[:, i])
                src[i].setValue(s[:, i] / V)
            eq.sweep(solver=solver)
            flat = np.r_[b[0].value, b[1].value]
            if model.xi == 0:  # project off the rigid modes; c: the rigid part removed
                c = np.linalg.solve(G, Rm.T @ (vol2 * flat))
                flat = flat - Rm @ c
            else:
                r = rhs + divergences(np.column_stack([flat[:nc], flat[nc:]]))[0] - model.xi * V[:, None] * flat.reshape(2, nc).T
                flat = flat + Rm @ np.linalg.solve(model.xi * G, Rm.T @ np.r_[r[:, 0], r[:, 1]])
            new = np.column_stack([flat[:nc], flat[nc:]])
            change, beta = np.max(np.abs(new - beta)), new
            if change <= tol * max(np.max(np.abs(beta)), 1e-300):
                return beta, c, k
        raise RuntimeError(f"solve_fipy: no convergence in {max_sweeps} sweeps (last change {change:.2e})")

    lam = np.zeros(3)
    if model.xi > 0:
        beta, _, its = sweeps(load)
    else:
        B = (vol2[:, None] * Rm).reshape(2, nc, 3)
        lam[:2] = force / V.sum()
        beta0, c0, k0 = sweeps(load - (B[:, :, :2] @ lam[:2]).T)
        beta1, c1, k1 = sweeps(-B[:, :, 2].T)
        lam[2] = -c0[2] / c1[2]
        beta, its = beta0 + lam[2] * beta1, k0 + k1
    r = load + divergences(beta)[0] - model.xi * V[:, None] * beta - (vol2[:, None] * Rm @ lam).reshape(2, nc).T
    return Velocity(beta, np.asarray(force, float), float(torque), lam, load,
                    float(np.linalg.norm(r) / max(np.linalg.norm(load), 1e-300)), its, time.perf_counter() - t0)
