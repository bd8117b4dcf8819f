"""Myosin and actin transport in Lagrangian conservative form as FiPy equations (eqs 2.4b–c, 3.36–3.40).

On a mesh that moves with β the advective flux through a cell's faces vanishes, and each cell i obeys

    d/dt (V_i ρ_i) = Σ_faces Γ_f |f| (∇ρ)_f · n_f + V_i R_i,

myosin: Γ = 1/(1 + a ρa) frozen at ρaⁿ (eq 3.38a), R = 0; actin: Γ = d, R = f(ρa, ρcyt) (eq 3.38b).
`Transport` writes them once per run with the terms of `fvcell.terms`,

    myosin:  LagrangianTransientTerm == ConsistentDiffusionTerm(Γm)
    actin:   LagrangianTransientTerm == ConsistentDiffusionTerm(d) + [reaction terms of the split]

and each step updates the terms' history in place and calls `eq.solve(var, dt=τ, solver=...)`.
The scheme (`fvcell.schemes`) treats diffusion implicitly on the new mesh; the actin reaction is
explicit (`ExplicitReactionTerm`: 2Rⁿ − Rⁿ⁻¹, the paper's), or its decay −eρ implicit
(`ImplicitReactionTerm`), or also the G-actin coupling (`NonlocalCouplingTerm`, rank one, applied in
the solver's mat-vec, `solvers.RankOneBiCGSTAB`), and for sbdf2-newton the feedback's linearisation
k*(ρ − ρ*) (an `ImplicitReactionTerm` with a rate per cell and an `ExplicitReactionTerm`). K's
columns sum to zero, so Σ_i V_i ρ_i changes only by the reaction, to round-off.

A step is `set_myosin` / `set_actin` (the step's data into the equation) and the equation's solve;
`myosin_step` / `actin_step` do both. A test that adds a forcing term to the run's own equation
(`eq - source`, FiPy's term algebra) calls `set_*` and solves that.

>>> from fvcell.fvmesh import FVMesh
>>> from fvcell.mesh import disk_mesh
>>> from fvcell.parameters import Model
>>> from fvcell.schemes import BE
>>> mesh = FVMesh.from_disk(disk_mesh(500))
>>> tr = Transport(mesh, Model(), "none")
>>> x, y = mesh.geom.centres.T
>>> rho_m, V = 1 + 0.1 * x, mesh.geom.volumes
>>> gamma = face_average(mesh.topo, 1 / (1 + 2 * rho_m))
>>> new = tr.myosin_step(BE, 1e-3, (V * rho_m, None), gamma)
>>> bool(abs(V @ new / (V @ rho_m) - 1) < 1e-14)          # myosin mass conserved
True
"""
from __future__ import annotations

import numpy as np

from .geometry import Topology
from .kinetics import newton_rate, rho_cyt
from .solvers import TRANSPORT_RTOL, JacobiBiCGSTAB, RankOneBiCGSTAB
from .terms import (ConsistentDiffusionTerm, ExplicitReactionTerm, ImplicitReactionTerm, LagrangianTransientTerm,
                    NonlocalCouplingTerm)


def face_average(topo: Topology, cell_values) -> np.ndarray:
    """Arithmetic mean of the two cells' values on interior faces; the inner cell's on the boundary."""
    u = np.asarray(cell_values, float)
    r = np.where(topo.right >= 0, topo.right, topo.left)
    return 0.5 * (u[topo.left] + u[r])


class Transport:
    """The myosin and actin equations on the FVMesh `mesh`, for the actin split `implicit` of the
    scheme ("none", "decay", "decay+nonlocal"; `fvcell.schemes`). Attributes a user may reuse:
    rho_m, rho_a (CellVariables), gamma_m (Γm per face, an array), myosin, actin (the equations), and
    their solvers myosin_solver, actin_solver."""

    def __init__(self, mesh, model, implicit: str, *, rtol: float = TRANSPORT_RTOL):
        from .fvmesh import FVCellVariable
        from .schemes import IMPLICIT

        if implicit not in IMPLICIT:
            raise ValueError(f"implicit = {implicit!r}: choose one of {', '.join(IMPLICIT)}")
        self.mesh, self.model, self.implicit = mesh, model, implicit
        self.rho_m = FVCellVariable(mesh=mesh, name="rho_m", value=0.0)
        self.rho_a = FVCellVariable(mesh=mesh, name="rho_a", value=0.0)
        self.gamma_m = np.ones(mesh.numberOfFaces)  # Γm per face, updated in place each step
        self.mass_m = LagrangianTransientTerm(var=self.rho_m)
        self.myosin = self.mass_m == ConsistentDiffusionTerm(coeff=self.gamma_m, var=self.rho_m)
        self.myosin_solver = JacobiBiCGSTAB(rtol, name="myosin")
        self.mass_a = LagrangianTransientTerm(var=self.rho_a)
        right = ConsistentDiffusionTerm(coeff=model.d, var=self.rho_a)
        self.explicit = self.coupling = None
        if implicit != "none":
            right = right + ImplicitReactionTerm(-model.e, var=self.rho_a)
        self.newton = None
        if implicit in ("decay+nonlocal", "newton"):
            self.coupling = NonlocalCouplingTerm(model, var=self.rho_a)
            right = right + self.coupling
            if implicit == "newton":   # k* (ρ − ρ*): k* V ρ implicit, −k* V ρ* explicit
                self.newton = (ImplicitReactionTerm(np.zeros(mesh.numberOfCells), var=self.rho_a),
                               ExplicitReactionTerm(var=self.rho_a))
                right = right + self.newton[0] + self.newton[1]
            self.actin_solver = RankOneBiCGSTAB(self.coupling, rtol)
        else:
            self.explicit = ExplicitReactionTerm(var=self.rho_a)
            right = right + self.explicit
            self.actin_solver = JacobiBiCGSTAB(rtol, name="actin")
        self.actin = self.mass_a == right

    def reset(self):
        """Drop what the solvers keep across steps (their last solutions, the warm start's span)."""
        self.myosin_solver.reset()
        self.actin_solver.reset()

    def guess(self, scheme, masses) -> np.ndarray:
        """The solves' initial guess (FiPy's: the variable's value): the cell masses extrapolated to
        t^{n+1} over the new volumes, ((1+ω) Mⁿ − ω Mⁿ⁻¹)/V^{n+1}, ω = τ_n/τ_{n−1} read off the mass
        coefficients (c1 = −(1+ω); a one-level start takes Mⁿ). It depends on the history only, so a
        resumed run solves from the guess a run going on solves from."""
        w = -scheme.c[1] - 1.0 if masses[1] is not None and scheme.c[2] != 0.0 else 0.0
        m = masses[0] if w == 0.0 else (1.0 + w) * masses[0] - w * masses[1]
        return m / self.mesh.geom.volumes

    def set_myosin(self, scheme, masses, gamma_face):
        """Write the myosin step's data into its equation: masses = (Vρm)ⁿ, (Vρm)ⁿ⁻¹ of the
        scheme's history, Γm on faces (eq 3.38a); FiPy's initial guess (`guess`)."""
        from .fvmesh import refresh_terms

        self.gamma_m[:] = gamma_face
        self.mass_m.set_history(scheme.c, masses)
        refresh_terms(self.myosin)
        self.rho_m.value = self.guess(scheme, masses)

    def myosin_step(self, scheme, dt, masses, gamma_face) -> np.ndarray:
        """ρm^{n+1} on the mesh as it is now (`set_myosin`, then the equation solved)."""
        self.set_myosin(scheme, masses, gamma_face)
        self.myosin.solve(var=self.rho_m, dt=dt, solver=self.myosin_solver)
        return np.array(self.rho_m.value)

    def set_actin(self, scheme, masses, history):
        """Write the actin step's data into its equation: masses = (Vρa)ⁿ, (Vρa)ⁿ⁻¹; history =
        (Qⁿ, Qⁿ⁻¹) as the stepper keeps it (`Scheme.history`: V R, or ρa for the implicit
        coupling, whose rate g* is g(x0 ρaⁿ + x1 ρaⁿ⁻¹)); FiPy's initial guess (`guess`)."""
        from .fvmesh import refresh_terms

        if scheme.implicit != self.implicit:
            raise ValueError(f"scheme {scheme.name!r} splits the reaction as {scheme.implicit!r}; "
                             f"this equation was written for {self.implicit!r}")
        self.mass_a.set_history(scheme.c, masses)
        if self.coupling is not None:
            star = sum(x * q for x, q in zip(scheme.x, history) if x and q is not None)
            self.coupling.set_state(star)
            if self.newton is not None:
                V = self.mesh.geom.volumes   # the new mesh's
                k = newton_rate(star, rho_cyt(V @ star, V.sum(), self.model.rho_tot), self.model)
                self.newton[0].state["rate"] = k
                self.newton[1].set_history((1.0,), (-k * V * star,))
        else:
            self.explicit.set_history(scheme.r, history)
        refresh_terms(self.actin)
        self.rho_a.value = self.guess(scheme, masses)

    def actin_step(self, scheme, dt, masses, history) -> np.ndarray:
        """ρa^{n+1} on the mesh as it is now (`set_actin`, then the equation solved)."""
        self.set_actin(scheme, masses, history)
        self.actin.solve(var=self.rho_a, dt=dt, solver=self.actin_solver)
        return np.array(self.rho_a.value)
