"""FiPy `Solver`s for fvcell's two kinds of system; any FiPy solver can stand in for comparison.

- `JacobiBiCGSTAB`: transport, (c0 V/τ − K + …) ρ = b. The mass term dominates the diagonal at the
  paper's τ, so Jacobi-preconditioned BiCGSTAB, started from the minimal-residual combination of
  FiPy's initial guess (the variable's value) and the solver's last solutions, converges in a few
  dozen mat-vecs (4 ms at 5k cells against 40–70 ms for a sparse LU of this
  13-entries-a-row operator) to its tolerance (TRANSPORT_RTOL, or tied to an adaptive run's rtol by
  `solve_tolerances`); it falls back to LU if it does not get there. The
  solution is then balanced (`balance`): the sum of the equations over all cells, the discrete
  global balance of mass, holds to round-off whatever the tolerance.
- `RankOneBiCGSTAB`: the same plus the rank-one G-actin coupling of `terms.NonlocalCouplingTerm`,
  applied in the mat-vec.
- `KeptFactorKrylov`: a sequence of slowly changing systems (the force balance on the moving
  mesh): a kept SuperLU factor preconditioning GMRES across solves, to relative residual RTOL =
  1e-10 (or tied to an adaptive run's rtol, `solve_tolerances`), warm-started. The force balance's
  solver, `force_balance.ViscousLU`, adds the rigid modes (D2) on top.

They share one matrix class, FiPy's scipy matrix with two shortcuts that FiPy's own add in
`_BinaryTerm`/`_CoupledBinaryTerm` assembly allows: zeroing a cached matrix drops it instead of
writing zeros into its pattern, and adding a matrix to an empty one takes it without a copy.

>>> from fipy import CellVariable, DiffusionTerm, Grid1D, TransientTerm
>>> m = Grid1D(nx=50, dx=0.02)
>>> u = CellVariable(mesh=m, value=m.x)
>>> s = JacobiBiCGSTAB()
>>> (TransientTerm() == DiffusionTerm(0.1)).solve(var=u, dt=1e-3, solver=s)
>>> bool(abs(float(u.cellVolumeAverage) - 0.5) < 1e-12), s.fallbacks
(True, 0)
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from fipy.matrices.scipyMatrix import _ScipyMeshMatrix
from fipy.solvers.scipy.scipySolver import ScipySolver


# Viscous solve tolerance: relative residual ‖r_j‖₂ <= RTOL ‖b_j‖₂ of each right-hand side of the
# pinned system (was: backward error 1e-15, 4–5 triangular solves a step). Why 1e-10: the reported
# `residual` is then ~1e-10, 100x below simulation.RESIDUAL_LIMIT = 1e-8; the forward error it
# allows, <= κ·1e-10, stays far below the discretisation error of β (~1e-4 at 5k cells): measured
# against spsolve 7e-12 relative with a factor kept over 8 moving steps (tests/test_force_balance),
# and the series of benchmarks/series_regression.py move by <= 2e-13 relative in area and mass,
# <= 8e-10 in any column. The round-off floor of ‖r‖/‖b‖ (‖K̂‖ max|x| / max|b| ~ 7e3 and 7e4 for
# the two right-hand sides at 5k cells, growing as 1/h²) is ~1e-12 at 5k and, extrapolated, a few
# 1e-11 at 50k (where the measured residuals stay <= 1.1e-10), so 1e-10 is reachable up to ~50k;
# beyond, a fresh factor's solve is accepted at the floor (see `KeptFactorKrylov.block_solve`).
RTOL = 1e-10
MAX_KRYLOV = 12  # GMRES iterations (preconditioned by the kept factor) before refactorising
REFACTOR_AFTER = 4  # a kept factor whose solve needed more iterations than this is dropped after the solve
# Transport solve tolerance: relative residual of BiCGSTAB. Why 1e-12, not the round-off floor: the
# last three decades cost a third of the iterations at 5k cells and stall at 4e-15–1e-14 on fine
# meshes (34–49 iterations at 20k), for a change of ρ ~1e-12 relative, 1e7 below the discretisation
# error. What the floor bought, conservation of myosin to 1e-15, `balance` restores exactly.
TRANSPORT_RTOL = 1e-12
# Tied to the step controller's tolerance (issue 13): an adaptive run at rtol solves the force
# balance to VISCOUS_PER_RTOL·rtol and the transport to TRANSPORT_PER_RTOL·rtol, never tighter than
# RTOL and TRANSPORT_RTOL (`solve_tolerances`), so fixed steps and rtol <= 1e-6 solve as before. Why:
# a relative residual of 1e-4·rtol leaves the solves' share of the error at ~1e-4 of what the
# controller allows. Measured on the paper's adaptive run at rtol 1e-3 (with the former growth bound,
# 976 steps either way): the series moves by 7e-9 in area and 3.3e-7 in actin mass, against 1.1e-5 and
# 1.1e-3 from the τ = 2.5e-4 reference; the viscous GMRES took 1–4 iterations a solve (294 one, 410 two,
# 268 three or four of 977) and takes 1–2 with the tie (698 one, 52 two of 755, this version's run).
VISCOUS_PER_RTOL = 1e-4
TRANSPORT_PER_RTOL = 1e-6
# Warm start: the minimal-residual combination of the last KEEP solutions of the same system
# (Fischer 1998, projection onto previous solutions for successive right-hand sides; `_start`). Why 5:
# on the paper-uniform run at 2k cells the median initial residual over solves 50–400 is
# 2e-10 for the former quadratic extrapolation, 1e-10 over the last 3 solutions, 1e-11 over the
# last 5 and 2e-12 over the last 8: at 5 most solves start below RTOL, and each further solution
# costs one matvec a step.
KEEP = 5
# The transport's warm start (`jacobi_bicgstab`'s `kept`, issue 31): the minimal-residual
# combination of the extrapolated guess and the last TRANSPORT_KEEP solutions. Measured on the
# paper's scene at τ = 1e-3, steps 11-30 (benchmarks/transport_iterations.py), the BiCGSTAB
# iterations a solve fall from 7.0 / 9.7 (myosin / actin) to 2.7 / 2.9 at 5k cells, from
# 15.2 / 22.3 to 5.4 / 5.8 at 20k and from 37.4 / 50.7 to 12.9 / 14.4 at 100k; on `fvcell run`'s
# default adaptive run from 7.2 / 8.5 to 1.0 / 1.2.
TRANSPORT_KEEP = 5
LU_OPTIONS = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options=dict(SymmetricMode=True))


class SolveError(RuntimeError):
    """A linear solve failed or returned non-finite values."""


def solve_tolerances(rtol: float) -> tuple[float, float]:
    """(viscous, transport) relative-residual tolerances of the linear solves for a run whose step
    controller works to `rtol` (0: fixed steps): max(RTOL, VISCOUS_PER_RTOL·rtol) and
    max(TRANSPORT_RTOL, TRANSPORT_PER_RTOL·rtol).

    >>> solve_tolerances(0.0) == (RTOL, TRANSPORT_RTOL), solve_tolerances(1e-6) == (RTOL, TRANSPORT_RTOL)
    (True, True)
    >>> [f"{t:.0e}" for t in solve_tolerances(1e-3)]
    ['1e-07', '1e-09']
    """
    return max(RTOL, VISCOUS_PER_RTOL * rtol), max(TRANSPORT_RTOL, TRANSPORT_PER_RTOL * rtol)


_EMPTY: dict = {}


def _empty(shape) -> sp.csr_matrix:
    """A shared empty CSR matrix of `shape` (never written to: every operation on it makes a new one)."""
    m = _EMPTY.get(shape)
    if m is None:
        m = _EMPTY[shape] = sp.csr_matrix(shape)
    return m


class _Matrix(_ScipyMeshMatrix):
    """FiPy's scipy mesh matrix; zeroEntries drops the matrix, adding to an empty one aliases, and
    a new one starts from a shared empty matrix (FiPy makes a dozen empty matrices a solve)."""

    def __init__(self, mesh, numberOfVariables=1, numberOfEquations=1, nonZerosPerRow=0, exactNonZeros=False,
                 matrix=None, storeZeros=True):
        if matrix is None:
            n = mesh.numberOfCells
            matrix = _empty((numberOfEquations * n, numberOfVariables * n))
        super().__init__(mesh, numberOfVariables=numberOfVariables, numberOfEquations=numberOfEquations,
                         nonZerosPerRow=nonZerosPerRow, exactNonZeros=exactNonZeros, matrix=matrix,
                         storeZeros=storeZeros)

    def zeroEntries(self):
        self.matrix = _empty(self.matrix.shape)

    def _iadd(self, other, sign=1):
        if hasattr(other, "matrix") and self.matrix.nnz == 0 and other.matrix.shape == self.matrix.shape:
            self.matrix = other.matrix if sign == 1 else -other.matrix
            return self
        if hasattr(other, "matrix") and other.matrix.nnz == 0:
            return self
        if hasattr(other, "matrix") and sign == 1:  # the equations of a coupled system: stack the rows
            A, B = self.matrix.tocsr(), other.matrix.tocsr()
            if A.shape == B.shape and _last_row(A) < _first_row(B):
                self.matrix = sp.csr_matrix((np.concatenate([A.data, B.data]), np.concatenate([A.indices, B.indices]),
                                             A.indptr + B.indptr), shape=A.shape)
                return self
        # anything else, e.g. the two variables' blocks of one equation (disjoint columns): scipy's
        # sum (0.3 ms at 5k cells; merging the rows in numpy instead cost 3 ms, measured)
        return super()._iadd(other, sign)

    def putDiagonal(self, vector):  # FiPy's writes in place: never into an aliased matrix
        self.matrix = self.matrix.copy()
        super().putDiagonal(vector)


def _first_row(A):
    """First row of the CSR matrix A holding an entry (A.shape[0] if none)."""
    return int(np.searchsorted(A.indptr, 0, side="right")) - 1 if A.nnz else A.shape[0]


def _last_row(A):
    """Last row of the CSR matrix A holding an entry (−1 if none)."""
    return int(np.searchsorted(A.indptr, A.nnz, side="left")) - 1 if A.nnz else -1


class _FvSolver(ScipySolver):
    @property
    def _matrixClass(self):
        return _Matrix

    def _canSolveAsymmetric(self):
        return True


def balance(x, residual_sum, column_sum):
    """x + δ·1 with δ = Σr / Σ_ij A_ij (r = b − A x, given by its sum; column_sum = 1ᵀA1): the
    uniform correction after which the equations summed over all cells hold exactly, Σ (A x) = Σ b.
    For transport that sum is the global balance, (c0/τ) Σ V ρ = Σ b plus the reactions (K's columns
    sum to zero), so the mass is what an exact solve gives to round-off; δ is of the solve's
    tolerance (~1e-12 relative), far below what the positivity checks or the error estimate see.
    1ᵀA1 is dominated by the mass term c0 |Ω|/τ > 0."""
    return x + residual_sum / column_sum if column_sum != 0.0 else x


def jacobi_bicgstab(A, b, rtol, what="transport", x0=None, rank_one=None, kept=()):
    """Jacobi-BiCGSTAB on the sparse A from x0 (default, or not finite: the Jacobi guess D⁻¹b), or,
    given `kept` (earlier solutions of the same sequence of systems, most recent first), from the
    minimal-residual combination of x0 and them (`projected_start`); sparse LU if it does not reach
    `rtol`. rank_one = (a, w): the system is (A + a wᵀ) x = b, the rank-one part applied in the
    mat-vec (one inner product) and in the Jacobi diagonal diag(A) + a∘w; its LU fallback is
    Sherman–Morrison around A's factor. Returns (x, used_lu)."""
    d = A.diagonal()
    op = A
    if rank_one is not None:
        a, w = rank_one
        d = d + a * w
        op = spla.LinearOperator(A.shape, matvec=lambda v: A @ v + a * (w @ v), dtype=float)
    dinv = 1.0 / d
    M = spla.LinearOperator(A.shape, matvec=lambda v: dinv * v, dtype=float)
    if x0 is None or np.shape(x0) != b.shape or not np.all(np.isfinite(x0)):
        x0 = dinv * b
    kept = [k for k in kept if np.shape(k) == b.shape]
    if kept:
        x0, _ = projected_start(op.matvec if rank_one is not None else A.dot, b, [x0, *kept],
                                rtol * np.linalg.norm(b))
    x, info = spla.bicgstab(op, b, x0=x0, rtol=rtol, atol=0.0, M=M, maxiter=500)
    used_lu = info != 0 or not np.all(np.isfinite(x))
    if used_lu:
        try:
            lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
        except RuntimeError as err:
            raise SolveError(f"{what} solve failed (BiCGSTAB info {info}, then LU: {err})") from err
        x = lu.solve(b)
        if rank_one is not None:  # (A + a wᵀ)⁻¹ b = y − z (wᵀy)/(1 + wᵀz), y = A⁻¹b, z = A⁻¹a
            z = lu.solve(a)
            x = x - z * ((w @ x) / (1.0 + w @ z))
    if not np.all(np.isfinite(x)):
        raise SolveError(f"{what} solve returned non-finite values")
    return x, used_lu


class _KeepsSolutions(_FvSolver):
    """A transport solver's state: its last TRANSPORT_KEEP solutions (most recent first), the warm
    start's span (`jacobi_bicgstab`'s `kept`); `reset()` drops them (checkpoints: a reset solver and
    a fresh one give bitwise-identical results)."""

    def __init__(self, tolerance=TRANSPORT_RTOL):
        super().__init__(tolerance=tolerance)
        self.kept = []

    def reset(self):
        self.kept = []

    def _remember(self, x):
        self.kept = [x.copy()] + self.kept[:TRANSPORT_KEEP - 1]
        return x


class JacobiBiCGSTAB(_KeepsSolutions):
    """Jacobi-preconditioned BiCGSTAB to relative residual `tolerance` (default TRANSPORT_RTOL) from
    the minimal-residual combination of the variable's value (FiPy's initial guess; `transport.
    Transport` sets it to the extrapolated new level) and the solver's last solutions, balanced
    (`balance`), with a sparse-LU fallback; `fallbacks` counts the solves that needed it."""

    def __init__(self, tolerance=TRANSPORT_RTOL, name="transport"):
        super().__init__(tolerance=tolerance)
        self.name, self.fallbacks = name, 0

    def _solve_(self, L, x, b):
        b = np.asarray(b, float)
        x, lu = jacobi_bicgstab(L, b, self.tolerance, self.name, x0=np.asarray(x, float), kept=self.kept)
        self.fallbacks += lu
        return self._remember(balance(x, b.sum() - (L @ x).sum(), L.sum()))


class RankOneBiCGSTAB(_KeepsSolutions):
    """Solve (S + a wᵀ) x = b, S the sparse matrix FiPy assembled and (a, w) the rank-one part of
    `coupling` (a `terms.NonlocalCouplingTerm` in the equation), by one Jacobi-BiCGSTAB with the
    rank-one part in the mat-vec (`jacobi_bicgstab`), from the same warm start as `JacobiBiCGSTAB`,
    then balanced for the whole operator (`balance`). One Krylov solve where Sherman–Morrison takes
    two (S y = b and S z = a): measured on the paper's adaptive run, 7–33 iterations and 2.9–11 ms
    against 8–30 ms for the pair, results 2e-11 apart at TRANSPORT_RTOL."""

    def __init__(self, coupling, tolerance=TRANSPORT_RTOL, name="actin (implicit reaction)"):
        super().__init__(tolerance=tolerance)
        self.coupling, self.name, self.fallbacks = coupling, name, 0
        coupling.state["solver"] = self

    def _solve_(self, L, x, b):
        a, w = self.coupling.state["rank_one"]
        b = np.asarray(b, float)
        x, lu = jacobi_bicgstab(L, b, self.tolerance, self.name, x0=np.asarray(x, float), rank_one=(a, w),
                                kept=self.kept)
        self.fallbacks += lu
        return self._remember(balance(x, b.sum() - (L @ x).sum() - a.sum() * (w @ x), L.sum() + a.sum() * w.sum()))


def _add_to_diagonal(A, rows, value):
    """A (CSR) + value at the diagonal entries (rows, rows): in a copy of the values when the
    pattern holds them, else by a sparse sum."""
    if len(rows) == 0:
        return A
    A.sort_indices()
    pos = np.array([A.indptr[r] + np.searchsorted(A.indices[A.indptr[r]:A.indptr[r + 1]], r) for r in rows])
    if np.all(pos < A.indptr[np.asarray(rows) + 1]) and np.array_equal(A.indices[np.minimum(pos, A.nnz - 1)], rows):
        data = A.data.copy()
        data[pos] += value
        return sp.csr_matrix((data, A.indices, A.indptr), shape=A.shape)
    return A + sp.csr_matrix((np.full(len(rows), value), (rows, rows)), shape=A.shape)


def projected_start(apply, b, xs, thr):
    """Warm start for A x = b (A given by `apply`): x0 = D c minimising ‖b − A D c‖₂ over the span of
    the vectors xs (most recent first). D holds them as backward differences (x¹, x¹ − x², x¹ − 2x²
    + x³, …): graded in size (~1, τ, τ², … of the solution's change), so the coefficients stay O(1)
    and D c loses no digits to cancellation, which a combination of the vectors themselves would.
    A D is orthonormalised column by column (modified Gram–Schmidt, twice), and columns are added
    only while the residual is above 0.5 thr, so a column that the first vectors already meet
    costs one matvec. Returns (x0, its residual b − A x0 as the projections left it: equal to the
    true one to round-off; zero and b if xs holds no direction)."""
    diffs = list(xs)
    r = b.copy()
    Q, basis, R, z = [], [], np.zeros((len(xs), len(xs))), []
    for i in range(len(xs)):
        d = diffs[0]
        diffs = [a - c for a, c in zip(diffs, diffs[1:])]  # the next order of differences
        w = apply(d)
        w0 = np.linalg.norm(w)
        h = np.zeros(len(Q))
        for _ in range(2):
            for m, q in enumerate(Q):
                a = q @ w
                w = w - a * q
                h[m] += a
        nw = np.linalg.norm(w)
        if not nw > 1e-13 * w0:  # no new direction (the vectors are dependent)
            continue
        n = len(Q)
        R[:n, n], R[n, n] = h, nw
        Q.append(w / nw)
        basis.append(d)
        z.append(Q[-1] @ r)
        r = r - z[-1] * Q[-1]
        if np.linalg.norm(r) <= 0.5 * thr:
            break
    if not Q:
        return np.zeros_like(b), r
    n = len(Q)
    c = np.linalg.solve(R[:n, :n], np.array(z))  # upper triangular, n <= len(xs)
    return np.column_stack(basis) @ c, r


def _block_gmres(apply, prec, B, X0, thr, maxit, R0=None):
    """Right-preconditioned GMRES for the k columns of A X = B at once (one `prec` and one `apply`
    on an (n, k') block per iteration, k' the columns not yet converged at the start of the cycle;
    independent Krylov spaces, modified Gram–Schmidt), from X0, until ‖B_j − A X_j‖₂ <= thr_j for
    every column: the true residual of X0, then updated as R − Σ (A Z_i) y_i (no matvec; equal to
    the true one to round-off, ~1e-12 relative here, far below the thresholds; the caller computes
    the true residual of its result). A column that X0 already solves costs nothing: with the warm
    start, the rotation right-hand side of the force balance often is one (a triangular solve of one
    column costs ~0.7 of one of two). R0: B − A X0 if the caller has it (the warm start's, computed
    with the same matvecs), saving one. Returns (X, iterations, converged); iterations 0 when X0
    already meets thr. Deterministic: the result depends only on the arguments."""
    X = X0.copy()
    R = B - apply(X) if R0 is None else R0.copy()
    rn = np.linalg.norm(R, axis=0)
    its = 0
    while not np.all(rn <= thr):
        if its >= maxit:
            return X, its, False
        act = np.flatnonzero(rn > thr)  # the columns this cycle works on
        k, m = len(act), maxit - its
        r0, t0 = rn[act], thr[act]
        V, Z, AZ = [R[:, act] / r0], [], []
        H = np.zeros((k, m + 1, m))
        Y = [None] * k
        done = np.zeros(k, bool)
        for j in range(m):
            Z.append(prec(V[j]))
            W = apply(Z[j])
            AZ.append(W)
            for i in range(j + 1):
                h = np.sum(V[i] * W, 0)
                H[:, i, j] = h
                W = W - V[i] * h
            hn = np.linalg.norm(W, axis=0)
            H[:, j + 1, j] = hn
            V.append(W / np.where(hn > 0, hn, 1.0))
            its += 1
            for c in range(k):
                if done[c]:
                    continue
                e1 = np.zeros(j + 2)
                e1[0] = r0[c]
                y = np.linalg.lstsq(H[c, :j + 2, :j + 1], e1, rcond=None)[0]
                Y[c] = y
                done[c] = np.linalg.norm(e1 - H[c, :j + 2, :j + 1] @ y) <= 0.5 * t0[c]
            if np.all(done):
                break
        R = R.copy()
        for c, col in enumerate(act):
            if Y[c] is not None:
                X[:, col] += sum(Z[i][:, c] * Y[c][i] for i in range(len(Y[c])))
                R[:, col] -= sum(AZ[i][:, c] * Y[c][i] for i in range(len(Y[c])))
        rn = np.linalg.norm(R, axis=0)  # the updated residual (no matvec), equal to B − A X to round-off
    return X, its, True


class KeptFactorKrylov(_FvSolver):
    """A FiPy Solver for a sequence of systems whose matrix changes little from one solve to the
    next (a moving mesh): GMRES (`_block_gmres`) preconditioned by a sparse LU factor that is kept
    across solves, to a relative residual of `tolerance` per right-hand side, started from the
    minimal-residual combination of the last KEEP solutions (`_start`). The refactor policy: a kept
    factor whose solve needed more than REFACTOR_AFTER iterations is dropped after it, and one
    that does not converge in MAX_KRYLOV is replaced at once. A factor costs ~60 triangular solves
    at 5k cells; on the paper's runs one serves hundreds of steps at 0–2 iterations.

    `block_solve(L, shifted, rhs, kind)` solves L̂ X = rhs, L̂ = L with −1 added on the diagonal at
    the rows `shifted` (a subclass's pins; none for a regular system), keeping one factor and one
    warm start per `kind` (a key that changes when L̂'s structure does). `_solve_` solves a regular
    system (one right-hand side). `stats`: factorisations and reuses. State and determinism: a
    solve's result depends only on (matrix, right-hand side, state), the state being the kept
    factor and the last KEEP solutions; `reset()` drops it (a reset solver and a fresh one then give
    bitwise-identical results)."""

    def __init__(self, tolerance=RTOL):
        super().__init__(tolerance=tolerance)
        self.stats = {"factorisations": 0, "reused": 0}
        self.reset()

    def reset(self):
        """Drop the kept factor and the warm start (`stats`, counters only, are kept)."""
        self.lu, self._x0 = None, None
        self.residual, self.refinements = np.nan, 0

    def block_solve(self, L, shifted, rhs, kind, thr=None):
        """Solve L̂ X = rhs (n, k) to relative residual `tolerance` per column, L̂ = L − Σ_shifted e eᵀ:
        GMRES preconditioned by the kept factor of the same kind, from the minimal-residual
        combination of the previous solutions of that kind (`_start`), else factorise L̂ afresh and
        start from its direct solve. L̂ is formed only to factorise; a matvec applies it as L X minus
        the shifted entries of X. `thr`: absolute residual thresholds per column instead. Returns
        (X, GMRES iterations)."""

        def apply(X):
            # column by column: scipy's kernel for several vectors is 2x slower than two of one
            Y = L @ X if X.ndim == 1 else np.column_stack([L @ X[:, j] for j in range(X.shape[1])])
            Y[shifted] -= X[shifted]
            return Y

        if thr is None:
            thr = self.tolerance * np.linalg.norm(rhs, axis=0)
        if self.lu is not None and self.lu[0] == kind:
            x0, r0 = self._start(apply, rhs, kind, thr)
            X, its, ok = _block_gmres(apply, self.lu[1].solve, rhs, x0, thr, MAX_KRYLOV, r0)
            if ok:
                self.stats["reused"] += 1
                if its > REFACTOR_AFTER:  # slow: factorise afresh next time
                    self.lu = None
                self._remember(X, kind)
                return X, its
        self.lu = (kind, spla.splu(_add_to_diagonal(L, shifted, -1.0).tocsc(), **LU_OPTIONS))
        self.stats["factorisations"] += 1
        X = self.lu[1].solve(rhs)
        X, its, ok = _block_gmres(apply, self.lu[1].solve, rhs, X, thr, MAX_KRYLOV)
        # not ok: RTOL under the round-off floor (meshes far finer than 50k cells); the fresh
        # factor's refined solve is then as good as the arithmetic allows, and the caller's
        # residual (simulation.RESIDUAL_LIMIT) judges it
        if not np.all(np.isfinite(X)):
            raise SolveError("viscous solve returned non-finite values")
        self._remember(X, kind)
        return X, its

    def _start(self, apply, rhs, kind, thr):
        """Warm start, per column j: `projected_start` over the last KEEP solutions of this kind
        (none kept: zero). It contains the polynomial extrapolation through the same solutions at
        any step sizes (adaptive runs), so it never starts worse than that; why differences and
        not the solutions themselves: theirs reach 1e9 along the small directions. Returns (X0, its
        residual rhs − L̂ X0, as the projections left it: equal to the true one to round-off, ~1e-12
        relative here; the caller's true residual of the result decides)."""
        k, xs = self._x0 if self._x0 is not None else (None, [])
        X0, R0 = np.zeros_like(rhs), rhs.copy()
        if k != kind or not xs or xs[0].shape != rhs.shape:
            return X0, R0
        for j in range(rhs.shape[1]):
            X0[:, j], R0[:, j] = projected_start(apply, rhs[:, j], [x[:, j] for x in xs], thr[j])
        return X0, R0

    def _remember(self, X, kind):
        k, xs = self._x0 if self._x0 is not None else (None, [])
        keep = xs[:KEEP - 1] if k == kind and xs and xs[0].shape == X.shape else []
        self._x0 = (kind, [X.copy()] + keep)

    def _solve_(self, L, x, b):
        b = np.asarray(b, float)
        X, its = self.block_solve(L.tocsr(), np.zeros(0, int), b[:, None], ("plain",))
        x = X[:, 0]
        self.residual = float(np.linalg.norm(b - L @ x) / max(np.linalg.norm(b), 1e-300))
        self.refinements = its
        self._setConvergence(suite="scipy", code=0, iterations=its, residual=self.residual)
        return x
