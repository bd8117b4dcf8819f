"""Myosin and actin transport in Lagrangian conservative form (eqs 2.4b–c, 3.36–3.40).

On a mesh that moves with β the advective flux through a cell's faces vanishes, and each cell i obeys

    d/dt (V_i ρ_i) = Σ_faces Γ_f |f| (∇ρ)_f · n_f + V_i R_i,

myosin: Γ = 1/(1 + a ρa) frozen at ρaⁿ (eq 3.38a), R = 0; actin: Γ = d, R = f(ρa, ρcyt) (eq 3.38b).
The time scheme (`fvcell.schemes`) treats diffusion implicitly on the new mesh and the reaction
explicitly (extrapolated), so each step is one linear solve per species,

    (c0 V^{n+1}/τ − K^{n+1}) ρ^{n+1} = −(c1 V^n ρ^n + c2 V^{n−1} ρ^{n−1})/τ + r0 V^n R^n + r1 V^{n−1} R^{n−1}.

K is the consistent diffusion operator C diag(Γ_f |f|) G_n (`fvcell.geometry`): its columns sum to
zero, so Σ_i V_i ρ_i changes only by the reaction, to round-off (sparse LU, no tolerance).

Two assemblies of the same equation:
- `solve` (used in the time loop): K assembled from the cached geometry operators, one sparse LU.
- `solve_fipy`: FiPy terms, ImplicitSourceTerm(c0/τ) == DiffusionTerm(Γ_f |e|/(e·n)) + source,
  where DiffusionTerm is FiPy's two-point flux and the cross-diffusion part of the consistent flux
  (FiPy has no consistent non-orthogonal correction) is an explicit source, swept to convergence.
  The tests show both give the same ρ^{n+1}.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, bicgstab, splu

from .geometry import Geometry, Topology


def face_average(topo: Topology, cell_values) -> np.ndarray:
    """Arithmetic mean of the two cells' values on interior faces; the inner cell's on the boundary."""
    u = np.asarray(cell_values, float)
    r = np.where(topo.right >= 0, topo.right, topo.left)
    return 0.5 * (u[topo.left] + u[r])


def diffusion_matrix(g: Geometry, gamma_face) -> sp.csr_matrix:
    """K (Nc × Nc): (K u)_i = Σ_faces Γ_f |f| (∇u)_f·n_f, the consistent flux; zero flux on ∂Ω."""
    return (g.C @ sp.diags(np.asarray(gamma_face) * g.lengths) @ g.Gn).tocsr()


def rhs(scheme, dt, masses, reactions):
    """Right-hand side of the scheme; masses = (Vρ)ⁿ, (Vρ)ⁿ⁻¹; reactions = (VR)ⁿ, (VR)ⁿ⁻¹.
    Levels the scheme does not use may be None."""
    b = np.zeros_like(masses[0])
    for c, m in zip(scheme.c[1:], masses):
        if c:
            b -= c * m / dt
    for r, q in zip(scheme.r, reactions):
        if r and q is not None:
            b += r * q
    return b


class SolveError(RuntimeError):
    """A linear solve failed or returned non-finite values."""


def solve(scheme, dt, g: Geometry, gamma_face, b, *, rtol=1e-15) -> np.ndarray:
    """ρ^{n+1} from (c0 V^{n+1}/τ − K^{n+1}) ρ = b.

    The mass term dominates the diagonal at the paper's τ, so Jacobi-preconditioned BiCGSTAB
    converges in a few dozen mat-vecs (4 ms at 5k cells against 40–70 ms for a sparse LU of this
    13-entries-a-row operator, see benchmarks); it falls back to LU if it does not reach `rtol`.
    Column sums of K vanish, so the mass error is bounded by the residual sum (≈1e-16 relative).
    """
    A = (sp.diags(scheme.c[0] * g.volumes / dt) - diffusion_matrix(g, gamma_face)).tocsr()
    return _solve_operator(A, b, rtol, "transport")


def solve_fipy(mesh, topo: Topology, scheme, dt, g: Geometry, gamma_face, b, *, tol=1e-12, max_sweeps=200):
    """The same step with FiPy terms on `mesh` (an FVMesh at the new positions, geometry `g`).

    Returns (ρ^{n+1}, sweeps). FiPy's DiffusionTerm is the two-point flux Γ |f| (u_R − u_L)/|e|;
    the coefficient Γ_f |e|/(e·n) turns it into the normal part of the consistent flux, and the
    remaining cross-diffusion −Γ_f (e·t)/(e·n) (u_b − u_a) enters as a source lagged by one sweep.
    """
    from fipy import CellVariable, DiffusionTerm, FaceVariable, ImplicitSourceTerm
    from fipy.solvers.scipy import LinearLUSolver

    interior = topo.interior
    en, et = g.e_dot_n, g.e_dot_t
    dist = np.hypot(g.e[:, 0], g.e[:, 1])
    coeff = FaceVariable(mesh=mesh, value=np.where(interior, gamma_face * dist / en, 0.0))
    # cross part as a linear map of cell values: −Γ (e·t)/(e·n) |f| (Gt u) on interior faces
    cross = g.C @ sp.diags(np.where(interior, -gamma_face * et / en * g.lengths, 0.0)) @ g.Gt
    u = CellVariable(mesh=mesh, value=b * dt / (scheme.c[0] * g.volumes))
    src = CellVariable(mesh=mesh, value=0.0)
    eq = ImplicitSourceTerm(coeff=scheme.c[0] / dt) == DiffusionTerm(coeff=coeff) + src
    solver = LinearLUSolver(tolerance=1e-15, iterations=10)
    for sweep in range(1, max_sweeps + 1):
        old = np.array(u.value)
        src.value = (b + cross @ old) / g.volumes
        eq.solve(var=u, dt=dt, solver=solver)
        if np.max(np.abs(u.value - old)) <= tol * max(1.0, np.max(np.abs(u.value))):
            return np.array(u.value), sweep
    raise SolveError(f"FiPy sweeps did not converge in {max_sweeps} sweeps")


# --- stiff actin reaction (schemes with `implicit` != "none", fvcell.schemes) -------------------

def _solve_operator(A, b, rtol, what):
    """Jacobi-BiCGSTAB on the sparse A with the same LU fallback as `solve`."""
    dinv = 1.0 / A.diagonal()
    M = LinearOperator(A.shape, matvec=lambda v: dinv * v, dtype=float)
    x, info = bicgstab(A, b, x0=dinv * b, rtol=rtol, atol=0.0, M=M, maxiter=500)
    if info != 0 or not np.all(np.isfinite(x)):
        try:
            x = splu(A.tocsc(), permc_spec="COLAMD").solve(b)
        except RuntimeError as err:
            raise SolveError(f"{what} solve failed (BiCGSTAB info {info}, then LU: {err})") from err
    if not np.all(np.isfinite(x)):
        raise SolveError(f"{what} solve returned non-finite values")
    return x


def solve_actin(scheme, dt, g: Geometry, gamma_face, b, history, model, *, rtol=1e-15) -> np.ndarray:
    """ρa^{n+1} for the scheme's split of the actin reaction (`fvcell.schemes`).

    implicit "none": `solve` unchanged. "decay": (c0 V/τ + e V − K) ρ = b. "decay+nonlocal":

        (c0 V/τ + e V − K + u wᵀ) ρ = b + ρtot u,   u = V g*/|Ω|,  w = V   (all on the new mesh),

    the rank-one term being V g* ρcyt(ρ) with ρcyt = (ρtot − wᵀρ)/|Ω| moved to the left. With
    A0 = c0 V/τ + e V − K (sparse, the same pattern as `solve`), Sherman–Morrison gives
    ρ = y − z (wᵀy)/(1 + wᵀz), A0 y = b + ρtot u, A0 z = u: two Jacobi-BiCGSTAB solves with one
    matrix. 1 + wᵀz ≥ 1 since A0⁻¹ is positive on positive vectors here (an M-matrix-like mass-
    dominated operator) and u > 0 (g* ≥ k4), so the update never breaks down.
    `history` = (Qⁿ, Qⁿ⁻¹) as kept by the stepper; for "decay+nonlocal" Q = ρa, and
    g* = g(x0 ρaⁿ + x1 ρaⁿ⁻¹).
    """
    if scheme.implicit == "none":
        return solve(scheme, dt, g, gamma_face, b, rtol=rtol)
    from .schemes import feedback

    V = g.volumes
    A0 = (sp.diags(scheme.c[0] * V / dt + model.e * V) - diffusion_matrix(g, gamma_face)).tocsr()
    if scheme.implicit == "decay":
        return _solve_operator(A0, b, rtol, "actin (implicit decay)")
    if scheme.implicit != "decay+nonlocal":
        raise ValueError(f"scheme {scheme.name!r}: unknown implicit split {scheme.implicit!r}")
    rho_star = sum(x * q for x, q in zip(scheme.x, history) if x and q is not None)
    u = V * feedback(rho_star, model) / V.sum()
    y = _solve_operator(A0, b + model.rho_tot * u, rtol, "actin (implicit reaction)")
    z = _solve_operator(A0, u, rtol, "actin (Sherman-Morrison)")
    return y - z * ((V @ y) / (1.0 + V @ z))
