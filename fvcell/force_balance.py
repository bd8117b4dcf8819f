"""The viscous force balance as FiPy's coupled equation eq_x & eq_y: velocity β from the active stress.

Paper eq 2.4a, ∇·(σv + σmyo + σpoly) = 0, σv = ∇β + ∇βᵀ, with boundary condition 2.6b; its FEM form
is eqs 3.26–3.28, solved once per step (eq 3.38c) on the current mesh. With σa = −f I,
f = δ η2 ρa − η1 ρm, and friction ξ ≥ 0 (D2), per triangle i:  Σ_faces |f| σv n + load_i − ξ V_i β_i = 0,

    eq_c = ViscousStressTerm(c, (β1, β2)) + LoadTerm(c, β_c) [− ImplicitSourceTerm(ξ, β_c)] == 0,   c = x, y,

written once per run (`ForceBalance`) and solved by `(eq_x & eq_y).solve(solver=ViscousLU(...))`,
which keeps the SuperLU factor across steps and removes the rigid modes (D2; `fvcell.solvers`).
The operators are those of `fvcell.stress` (the consistent face gradient, the two D1 loads, the
interface-split interpolation at δ's ring); friction is FiPy's own ImplicitSourceTerm.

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

from .parameters import BOUNDARY_VELOCITIES, LOADS, Numerics  # noqa: F401
from .boundary_rows import BoundaryQuadratic
from .geometry import stencil_matrix
from .solvers import RTOL, KeptFactorKrylov
from .stress import (Operator, active_stress, consistent_geometry, loads, periphery,  # noqa: F401
                     rigid_modes, split_weights)
from .terms import ActiveStress, LoadTerm, ViscousStress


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
    interpolate side by side (`stress.split_weights`); `load`: another force object instead of the
    active stress (its `compute(geom)` as `terms.ActiveStress`'s); `boundary`: the boundary
    vertices' velocities from the two-ring quadratic ("quadratic", the default of
    `Numerics.boundary_velocity`; `boundary_rows.BoundaryQuadratic`) or from P's planes ("plane")."""

    def __init__(self, mesh, model, delta, *, split: bool = True, load=None, solver=None,
                 boundary: str = Numerics.boundary_velocity):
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
        if boundary not in BOUNDARY_VELOCITIES:
            raise ValueError(f"boundary = {boundary!r}: choose one of {', '.join(BOUNDARY_VELOCITIES)}")
        self.boundary = BoundaryQuadratic.of(mesh.topo) if boundary == "quadratic" else None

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
        vertex = P @ beta
        if self.boundary is not None:
            q = self.boundary
            vertex[q.vertices] = q.apply(q.weights(self.mesh.points, geom.centres), beta)
        s = self.solver
        return Velocity(beta, np.asarray(force, float), float(torque), np.asarray(s.multiplier, float), load,
                        float(s.residual), int(s.refinements), time.perf_counter() - t0, vertex)


# The rotation right-hand side's residual may be ROTATION_SHARE/|λrot| times the load's (`ViscousLU`):
# it reaches β times λrot, so its share of β's residual is then at most ROTATION_SHARE of the tolerance.
ROTATION_SHARE = 0.25


class ViscousLU(KeptFactorKrylov):
    """The force balance's solver: the coupled system as FiPy assembles it, L β = b with L = −K (−ξV),
    solved by `solvers.KeptFactorKrylov` (GMRES on a kept SuperLU factor, both right-hand sides at
    once, to a relative residual of `tolerance`, default RTOL, per right-hand side); this layer adds
    what the physics knows, the rigid modes (D2). The geometry (rigid modes, volumes) is read from
    the variables' mesh. rigid=False (ξ > 0): the regular system, nothing removed.

    rigid=True (ξ = 0, D2): the bordered system [[K, B], [Bᵀ, 0]] (β, λ) = (load, 0), B = V R,
    R = `rigid_modes`, yields the zero-mean, zero-mean-rotation velocity and removes the load's
    incompatible rigid part Bλ. Solved exactly without its dense rows (factorising those is 4x
    slower at 5k cells): K̂ = K + U Uᵀ pins β1, β2 of the leftmost cell and β2 of the rightmost;
    1ᵀK = 0 exactly, so λx,y = F/|Ω|; λrot makes the pinned values of K̂⁻¹(load − Bλ) vanish (then
    the pins carry no reaction and K β = load − Bλ); β is that solution projected V-orthogonally
    off R. The second right-hand side (−B_rot, for λrot) reaches β only times λrot, so its column
    is solved to ROTATION_SHARE/|λrot| times the first column's residual (λrot of the last solve);
    the warm start meets that with one or two kept solutions, where the tolerance would need more
    (a matvec each), and a preconditioner call then sees one column. The true residual decides: above `tolerance`, the solve is repeated at the strict
    thresholds. After a solve: `multiplier` λ (3,), `residual` ‖load − Kβ − Bλ‖/‖load‖, `refinements`
    (GMRES iterations; 0: a fresh factor's direct solve met RTOL), `stats` (factorisations, reused).

    State and determinism: a solve's result depends only on (matrix, right-hand side, state), the
    state being the kept factor, the pins, λrot and the last KEEP solutions (warm start); no timing or
    other outside input enters. `reset()` drops that state (checkpoints: a reset solver and a fresh
    one give bitwise-identical results from then on).
    """

    def __init__(self, rigid=True, tolerance=RTOL):
        self.rigid = rigid
        super().__init__(tolerance=tolerance)

    def reset(self):
        """Drop all history-dependent state: the kept factor, the warm start, the pins and λ."""
        super().reset()
        self.pins, self.multiplier = None, np.zeros(3)

    def _solve_(self, L, x, b):
        # Worked in FiPy's sign, L = −K (−ξV) and b = −load; SuperLU's pivoting is by magnitude and
        # IEEE rounding is symmetric, so this gives the numbers the K-sign form gives.
        from .terms import mesh_geometry

        if not self.rigid:
            return super()._solve_(L, x, b)   # the regular system; multiplier stays 0
        geom = mesh_geometry(self.var.mesh)
        L = L.tocsr()
        b = np.asarray(b, float)
        nc = len(geom.volumes)
        cx = geom.centres[:, 0]
        if self.pins is None or abs(cx[self.pins[2] - nc] - cx[self.pins[0]]) < 0.5 * np.ptp(cx):
            ia, ib = int(np.argmin(cx)), int(np.argmax(cx))  # keep them transverse
            self.pins = np.array([ia, nc + ia, nc + ib])
        vol2 = np.r_[geom.volumes, geom.volumes]
        R = rigid_modes(geom)
        B = vol2[:, None] * R
        force = -np.array([b[:nc].sum(), b[nc:].sum()])
        lam_t = force / geom.volumes.sum()  # 1ᵀK = 0: λx,y = F/|Ω|
        rhs = np.column_stack([b + B[:, :2] @ lam_t, -B[:, 2]])
        norms = np.linalg.norm(rhs, axis=0)
        strict = self.tolerance * norms
        # The rotation column enters β times λrot (5e-8–4e-7 on the paper's scenes): its
        # residual may be 1/(4|λrot|) times the first column's (λrot of the last solve).
        # The true residual below decides; a miss re-solves at the strict thresholds.
        lam_prev = abs(float(self.multiplier[2]))
        loose = strict.copy()
        if lam_prev > 0:
            loose[1] = max(strict[1], ROTATION_SHARE * strict[0] / lam_prev)
        for thr in (loose, strict) if loose[1] > strict[1] else (strict,):
            X, its = self.block_solve(L, self.pins, rhs, ("pinned", *self.pins), thr)
            u1, u2 = X[self.pins, 0], X[self.pins, 1]  # parallel 3-vectors; zero for a compatible load
            lam_r = float(u1 @ u2 / (u2 @ u2))
            z = X[:, 0] - lam_r * X[:, 1]
            G = R.T @ (vol2[:, None] * R)
            beta = z - R @ np.linalg.solve(G, R.T @ (vol2 * z))
            lam = np.r_[lam_t, lam_r]
            res = np.linalg.norm(b - L @ beta + B @ lam) / max(np.linalg.norm(b), 1e-300)
            if res <= self.tolerance:
                break
        self.multiplier, self.residual, self.refinements = lam, float(res), its
        self._setConvergence(suite="scipy", code=0, iterations=its, residual=res)
        return beta
