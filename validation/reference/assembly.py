"""Vectorised P1 assembly on a triangle mesh with fixed topology (paper §3.2, eqs 3.24–3.31).

For vertices p0, p1, p2 of a counter-clockwise triangle K of area |K| the barycentric gradients are
∇λ_i = (y_j − y_k, x_k − x_j) / (2|K|), (i, j, k) cyclic. Element matrices:

- mass         M_K = |K|/12 (1 + δ_ij)                       (consistent, exact)
- stiffness    K_K = |K| ∇λ_i·∇λ_j
- myosin       S_K = |K| c_K ∇λ_i·∇λ_j,  c_K = mean over the 3 edge midpoints of 1/(1 + a ρa)
- load         H_i = ∫ λ_i = |K|/3
- feedback     L_i = ∫ λ_i g(ρa), g(ρ) = ρ²/(1+ρ²), by the edge-midpoint rule (exact for quadratics):
               L_i = |K|/6 (g(m_ij) + g(m_ik)) with m the edge midpoints touching vertex i.

The functions return element arrays ((M, 3, 3) matrices, (M, 3) vectors) or assembled vectors;
matrices are assembled by `linear.Pattern`/`linear.FixedSolver` on the fixed topology, and products
M u are computed element by element without forming M.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import signed_areas

# local edge-midpoint rule: midpoint q sits between local vertices EDGE[q]
EDGE = np.array([[1, 2], [2, 0], [0, 1]])


@dataclass
class Geometry:
    """Areas and barycentric gradients of every triangle for one set of vertex positions."""

    points: np.ndarray
    area: np.ndarray      # (M,)
    grad: np.ndarray      # (M, 3, 2)


class P1Space:
    """Scalar P1 element quantities on fixed triangles; `geometry(points)` per mesh position."""

    MASS_LOCAL = (np.ones((3, 3)) + np.eye(3)) / 12.0

    def __init__(self, triangles: np.ndarray, n_nodes: int):
        self.tri = np.asarray(triangles, np.int64)
        self.n = int(n_nodes)
        t = self.tri
        self.rows = np.repeat(t, 3, axis=1)               # (M, 9) rows of the 3x3 element blocks
        self.cols = np.tile(t, (1, 3))

    # ------------------------------------------------------------------ geometry
    def geometry(self, points: np.ndarray) -> Geometry:
        p = points[self.tri]                            # (M, 3, 2)
        area = signed_areas(points, self.tri)
        j, k = [1, 2, 0], [2, 0, 1]
        g = np.empty_like(p)
        g[:, :, 0] = p[:, j, 1] - p[:, k, 1]
        g[:, :, 1] = p[:, k, 0] - p[:, j, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            g /= (2 * area)[:, None, None]
        return Geometry(points, area, g)

    # ------------------------------------------------------------------ element matrices
    def mass_local(self, geo: Geometry) -> np.ndarray:
        return geo.area[:, None, None] * self.MASS_LOCAL

    def stiffness_local(self, geo: Geometry, coef: np.ndarray | None = None) -> np.ndarray:
        """Element matrices of ∫ c ∇φi·∇φj, c constant per element (`coef` (M,), default 1)."""
        w = geo.area if coef is None else geo.area * coef
        return np.einsum("mid,mjd->mij", geo.grad, geo.grad) * w[:, None, None]

    def myosin_coefficient(self, rho_a: np.ndarray, a: float) -> np.ndarray:
        """Per element: mean over the edge midpoints of 1/(1 + a ρa) (the S quadrature)."""
        return np.mean(1.0 / (1.0 + a * self.midpoint_values(rho_a)), axis=1)

    # ------------------------------------------------------------------ assembled vectors
    def assemble_vector(self, loc: np.ndarray) -> np.ndarray:
        return np.bincount(self.tri.ravel(), weights=loc.ravel(), minlength=self.n)

    def midpoint_values(self, u: np.ndarray) -> np.ndarray:
        """(M, 3) values of the P1 field u at the edge midpoints (midpoint q opposite vertex q)."""
        ue = u[self.tri]
        return 0.5 * (ue[:, EDGE[:, 0]] + ue[:, EDGE[:, 1]])

    def mass_apply(self, geo: Geometry, u: np.ndarray) -> np.ndarray:
        """M u without forming M: (M u)_i = Σ_K |K|/12 (u_i + Σ_k u_k)."""
        ue = u[self.tri]
        loc = (geo.area / 12)[:, None] * (ue + ue.sum(axis=1, keepdims=True))
        return self.assemble_vector(loc)

    def integrate_basis(self, geo: Geometry) -> np.ndarray:
        """H_i = ∫ φi."""
        return self.assemble_vector(np.repeat(geo.area[:, None] / 3, 3, axis=1))

    def feedback(self, geo: Geometry, rho_a: np.ndarray) -> np.ndarray:
        """L_i = ∫ φi ρa²/(1+ρa²), edge-midpoint quadrature."""
        m = self.midpoint_values(rho_a)
        gm = m * m / (1 + m * m)                        # (M, 3) at midpoints q = 0, 1, 2
        # φi = 1/2 at the two midpoints q != i and 0 at q = i; weights |K|/3 each
        loc = (gm.sum(axis=1, keepdims=True) - gm) * (geo.area / 6)[:, None]
        return self.assemble_vector(loc)

    def integral(self, geo: Geometry, u: np.ndarray) -> float:
        """∫ u for a P1 field u."""
        return float(np.sum(geo.area * u[self.tri].mean(axis=1)))

    def centroid(self, geo: Geometry) -> np.ndarray:
        """Area centroid of the polygon (x̄, ȳ)."""
        c = geo.points[self.tri].mean(axis=1)
        return (geo.area @ c) / geo.area.sum()
