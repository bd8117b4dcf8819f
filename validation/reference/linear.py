"""Sparse assembly into a fixed pattern and sparse direct solves with an ordering computed once.

The Lagrangian mesh keeps its topology, so the sparsity pattern of every matrix is known at the
start. `Pattern` maps element entries (COO, with duplicates) to CSR data with one `np.bincount`.
`FixedSolver` computes a fill-reducing symmetric ordering (SuperLU's MMD on AᵀA + A) once, builds
the pattern directly in that ordering, and then factors each new matrix with SuperLU in natural
order and diagonal pivoting (the matrices are symmetric positive definite). Optional pinned
unknowns get an identity row and column (homogeneous Dirichlet), which keeps the matrix symmetric.

Cost (cProfile, 5000 triangles, 2585 nodes, 2 cores): about 31 ms a step, of which SuperLU's
factorisation (gstrf) takes 70 % (the 5170-unknown force balance about 14 ms, each of the two
2585-unknown transport matrices about 4 ms), element matrices (einsum) 8 %, triangular solves 3 %,
bincount assembly 2 %. Precomputing the ordering saves about 4 ms a step over letting SuperLU
order each matrix.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class Pattern:
    """Fixed CSR pattern for entries given by flat row and column index arrays."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
        self.shape = shape
        key = np.asarray(rows, np.int64).ravel() * shape[1] + np.asarray(cols, np.int64).ravel()
        uniq, inv = np.unique(key, return_inverse=True)
        self.inv = inv.ravel()
        r, c = np.divmod(uniq, shape[1])
        self.row, self.col = r, c
        self.indices = c.astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=shape[0]))]).astype(np.int32)
        self.nnz = len(uniq)

    def data(self, values: np.ndarray) -> np.ndarray:
        return np.bincount(self.inv, weights=np.asarray(values).ravel(), minlength=self.nnz)

    def csr(self, values: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((self.data(values), self.indices, self.indptr), shape=self.shape)


class FixedSolver:
    """Factor-and-solve for symmetric positive definite matrices on one fixed pattern."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray, n: int, pinned=()):
        rows = np.asarray(rows, np.int64).ravel()
        cols = np.asarray(cols, np.int64).ravel()
        base = Pattern(rows, cols, (n, n))
        struct = sp.csc_matrix((np.ones(base.nnz), base.indices, base.indptr), shape=(n, n))
        struct = struct + sp.identity(n, format="csc") * (2.0 * base.nnz)   # SPD: structure only
        lu = spla.splu(struct.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        self.pos = np.asarray(lu.perm_c, np.int64)        # original unknown i -> position pos[i]
        self.order = np.argsort(self.pos)                 # position k <- original unknown order[k]
        self.n = n
        self.pattern = Pattern(self.pos[rows], self.pos[cols], (n, n))
        self.pinned = np.asarray(pinned, np.int64)
        pp = self.pos[self.pinned]
        pr, pc = self.pattern.row, self.pattern.col
        self._zero = np.isin(pr, pp) | np.isin(pc, pp)
        self._diag = np.flatnonzero(self._zero & (pr == pc))
        if len(self._diag) != len(self.pinned):
            raise ValueError("pinned unknowns need diagonal entries in the pattern")

    def factor(self, values: np.ndarray):
        """Assemble the element `values` (in the order of `rows`, `cols`) and factor.
        Returns solve(b) -> x in the original numbering (pinned unknowns are returned as 0)."""
        data = self.pattern.data(values)
        if len(self.pinned):
            scale = np.mean(np.abs(data[self.pattern.row == self.pattern.col]))
            data[self._zero] = 0.0
            data[self._diag] = scale
        mat = sp.csc_matrix((data, self.pattern.indices, self.pattern.indptr), shape=(self.n, self.n))
        lu = spla.splu(mat, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        pinned, order, pos = self.pinned, self.order, self.pos

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.array(b, float)
            if len(pinned):
                b[pinned] = 0.0
            return lu.solve(b[order])[pos]

        return solve
