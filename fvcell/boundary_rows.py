"""The boundary vertices' velocities from the cell-centred β: a weighted least-squares quadratic.

The mesh moves its vertices with β reconstructed at them (eq 3.42, xⁿ⁺¹ = xⁿ + τ vⁿ). Inside, P's
weighted least-squares plane through the cells around a vertex (`geometry.interpolation`) is
second order, since its stencil surrounds the vertex. At a boundary vertex the stencil lies on one
side, the plane extrapolates, and its O(h²) error, which does not cancel, is what the area rate
sees: at 4911 cells it is 71 % of the error of dA/dt(0) on the exact uniform state
(`python -m validation error-budget`, docs/validation/error-budget.md). `BoundaryQuadratic`
instead fits c0 + c·dx + dxᵀ H dx (weights 1/|dx|²) through the cells within two cell rings of
the vertex, exact for quadratic fields; the vertex takes c0.

The stencils depend on the topology only and are built once (`BoundaryQuadratic.of`); each step
computes the weights on the new positions, batched over the boundary vertices (one (nb, 6, 6)
solve): 0.46 ms a step at 5k cells, 3.4 % of a fixed step (interleaved pairs, 2026-12-24).

>>> from fvcell.geometry import Topology
>>> from fvcell.mesh import disk_mesh
>>> d = disk_mesh(600)
>>> q = BoundaryQuadratic.of(Topology.from_triangles(d.triangles))
>>> c = d.points[d.triangles].mean(1)
>>> f = lambda x: 1 + x[:, 0] - 2 * x[:, 1] + 3 * x[:, 0] ** 2 - x[:, 0] * x[:, 1] + 0.5 * x[:, 1] ** 2
>>> w = q.weights(d.points, c)
>>> bool(np.max(np.abs(q.apply(w, f(c)) - f(d.points[q.vertices]))) < 1e-12)   # exact for quadratics
True
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class BoundaryQuadratic:
    """The two-ring stencils of a topology's boundary vertices: `vertices` (nb,), `cells` (nb, k)
    padded with cell 0 where `live` (nb, k) is False."""

    vertices: np.ndarray
    cells: np.ndarray
    live: np.ndarray

    @classmethod
    def of(cls, topo) -> "BoundaryQuadratic":
        """The stencils of `topo`'s boundary vertices: the cells sharing a vertex with a cell at the
        vertex (two rings)."""
        nc = topo.n_cells
        bv = np.unique(topo.faces[topo.right < 0].ravel())
        VC = sp.csr_matrix((np.ones(3 * nc), (topo.triangles.ravel(), np.repeat(np.arange(nc), 3))),
                           shape=(topo.n_vertices, nc))
        ring2 = (VC[bv] @ VC.T @ VC).tocsr()
        ring2.sort_indices()
        counts = np.diff(ring2.indptr)
        rows = np.repeat(np.arange(len(bv)), counts)
        slot = np.arange(len(ring2.indices)) - np.repeat(ring2.indptr[:-1], counts)
        cells = np.zeros((len(bv), int(counts.max())), np.int64)
        live = np.zeros(cells.shape, bool)
        cells[rows, slot] = ring2.indices
        live[rows, slot] = True
        for a in (bv, cells, live):
            a.setflags(write=False)
        return cls(bv, cells, live)

    def weights(self, points, centres) -> np.ndarray:
        """(nb, k): the weight of each stencil cell's value in the vertex's value, on vertex
        positions `points` and cell centres `centres`."""
        dx = centres[self.cells] - points[self.vertices][:, None, :]
        x, y = dx[..., 0], dx[..., 1]
        r2 = x * x + y * y
        w = np.where(self.live, 1.0 / np.where(self.live, r2, 1.0), 0.0)
        A = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], -1)      # (nb, k, 6)
        N = np.einsum("bki,bk,bkj->bij", A, w, A)
        e0 = np.zeros((len(self.vertices), 6, 1))
        e0[:, 0, 0] = 1.0
        c = np.linalg.solve(N, e0)[..., 0]                                  # N⁻¹ e0 (N symmetric)
        return w * np.einsum("bki,bi->bk", A, c)

    def apply(self, weights, values) -> np.ndarray:
        """The boundary vertices' values (nb, ...) of cell `values` (Nc, ...)."""
        v = np.asarray(values)
        return np.einsum("bk,bk...->b...", weights, v[self.cells])
