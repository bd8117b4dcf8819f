"""The force balance (paper eqs 3.26–3.32, 3.38c) with vector P1 elements, loads of decision D1,
rigid modes and friction of decision D2.

Find β = (β1, β2) ∈ V_h² with, for every ψ ∈ V_h²,

    a(β, ψ) + ξ ∫ β·ψ = L(ψ),          a(β, ψ) = ∫ (∇β + ∇βᵀ) : ∇ψ,

and active stress f = δ η2 ρa − η1 ρm (ρa, ρm P1, δ constant per element):

- "total-stress"    : L(ψ) = ∫ f ∇·ψ                      (whole traction free, D1 default)
- "paper-weak-form" : L(ψ) = −∫ f ∇·ψ + ∮ f n·ψ           (eqs 3.26–3.28 literally)

For β = φj e_b and ψ = φi e_a the element matrix is |K| (δ_ab ∇φi·∇φj + ∂_b φi ∂_a φj), which gives
the paper's blocks A (2∂xφi∂xφj + ∂yφi∂yφj), B (∂yφi∂xφj), Bᵀ, D.

With ξ = 0 the operator has the three rigid modes R = [e_x, e_y, (−(y−ȳ), x−x̄)] in its kernel
(P1 reproduces them exactly). We solve the bordered system

    [[A, Cᵀ], [C, 0]] (β, λ) = (L, 0),   C = (M R)ᵀ:  ∫β1 = 0, ∫β2 = 0, ∫(x−x̄)β2 − (y−ȳ)β1 = 0,

(x̄ the area centroid). Factoring it directly is slow (its three dense rows defeat SuperLU's
orderings: 2.4M factor entries instead of 0.49M at 5000 triangles, 10x the time), so we solve it
by exact block elimination: Rᵀ of the first row gives (RᵀMR) λ = RᵀL, so L' = L − M R λ is the
load without its rigid components; A β0 = L' is consistent, and its solution with three unknowns
pinned to zero (β1, β2 at one boundary node, β2 at the opposite one: transverse to the kernel)
solves it exactly (the pinned reactions vanish because L' is balanced); finally
β = β0 − R (RᵀMR)⁻¹ (MR)ᵀβ0 meets the constraints. This is the bordered system's unique solution:
the zero-mean, zero-mean-rotation velocity of the balanced part of the load. The load's own net
force L(e_x), L(e_y) and torque L(−(y−ȳ), x−x̄) are returned as diagnostics. With ξ > 0 there
are no constraints and no pins.

Unknown ordering: β1 at node i is dof i, β2 at node i is dof N + i.
"""
from __future__ import annotations

import numpy as np

from .assembly import Geometry, P1Space
from .linear import FixedSolver


def boundary_edges_with_owner(triangles: np.ndarray):
    """Directed boundary edges (B, 2) (domain on the left) and the triangle owning each."""
    m = len(triangles)
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    owner = np.tile(np.arange(m), 3)
    _, inv, cnt = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.ravel()] == 1
    return e[once], owner[once]


class ForceBalance:
    """Force-balance assembly and solve on a fixed topology; one call per mesh position."""

    def __init__(self, space: P1Space, xi: float = 0.0, points0: np.ndarray | None = None):
        self.space, self.xi = space, float(xi)
        self.constrained = self.xi == 0.0
        n, t = space.n, space.tri
        self.bedges, self.bowner = boundary_edges_with_owner(t)
        # local vector dofs: (a, i) -> a*N + tri[:, i], ordered a-major: local index 3a + i
        self.ldof = np.concatenate([t, t + n], axis=1)                     # (M, 6)
        rows, cols = np.repeat(self.ldof, 6, axis=1), np.tile(self.ldof, (1, 6))
        self.pins = ()
        if self.constrained:
            if points0 is None:
                raise ValueError("ForceBalance with xi = 0 needs the initial points to choose pins")
            bnd = np.unique(self.bedges)
            a = bnd[np.argmin(points0[bnd, 0])]
            b = bnd[np.argmax(points0[bnd, 0])]
            self.pin_nodes = (a, b)
            self.pins = (a, n + a, n + b)                 # β1_a, β2_a, β2_b
        self.solver = FixedSolver(rows, cols, 2 * n, pinned=self.pins)

    # ------------------------------------------------------------------ pieces
    def element_matrix(self, geo: Geometry) -> np.ndarray:
        g, area = geo.grad, geo.area
        m = len(area)
        gg = np.einsum("mid,mjd->mij", g, g)
        blk = np.empty((m, 2, 3, 2, 3))                  # (m, a, i, b, j)
        for a in range(2):
            for b in range(2):
                blk[:, a, :, b, :] = np.einsum("mi,mj->mij", g[:, :, b], g[:, :, a])
                if a == b:
                    blk[:, a, :, b, :] += gg
                    if self.xi > 0:
                        blk[:, a, :, b, :] += self.xi * P1Space.MASS_LOCAL
        return (blk * area[:, None, None, None, None]).reshape(m, 6, 6)

    def load(self, geo: Geometry, rho_a, rho_m, delta, model) -> np.ndarray:
        """The load vector (2N,) for the model's load option."""
        n, t = self.space.n, self.space.tri
        fn = model.eta2 * rho_a[t] * np.asarray(delta, float)[:, None] - model.eta1 * rho_m[t]
        fbar_area = geo.area * fn.mean(axis=1)            # ∫_K f
        vol = np.empty((len(t), 6))
        vol[:, :3] = fbar_area[:, None] * geo.grad[:, :, 0]
        vol[:, 3:] = fbar_area[:, None] * geo.grad[:, :, 1]
        rhs = np.bincount(self.ldof.ravel(), weights=vol.ravel(), minlength=2 * n)
        if model.load == "total-stress":
            return rhs
        if model.load != "paper-weak-form":
            raise ValueError(f"unknown load {model.load!r}")
        p, q = self.bedges[:, 0], self.bedges[:, 1]
        d = geo.points[q] - geo.points[p]
        nl = np.column_stack([d[:, 1], -d[:, 0]])         # outward normal × length
        dl = np.asarray(delta, float)[self.bowner]
        fp = model.eta2 * dl * rho_a[p] - model.eta1 * rho_m[p]
        fq = model.eta2 * dl * rho_a[q] - model.eta1 * rho_m[q]
        wp, wq = (2 * fp + fq) / 6, (fp + 2 * fq) / 6     # ∫_e f φ_p / |e|, ∫_e f φ_q / |e|
        bnd = np.zeros(2 * n)
        for a in range(2):
            bnd += np.bincount(a * n + p, weights=nl[:, a] * wp, minlength=2 * n)
            bnd += np.bincount(a * n + q, weights=nl[:, a] * wq, minlength=2 * n)
        return -rhs + bnd

    def rigid_modes(self, geo: Geometry, centroid: np.ndarray) -> np.ndarray:
        """(2N, 3): translations e_x, e_y and the rotation (−(y−ȳ), x−x̄)."""
        n = self.space.n
        x = geo.points - centroid
        r = np.zeros((2 * n, 3))
        r[:n, 0] = 1.0
        r[n:, 1] = 1.0
        r[:n, 2], r[n:, 2] = -x[:, 1], x[:, 0]
        return r

    def rigid_components(self, geo: Geometry, rhs: np.ndarray, centroid: np.ndarray):
        """Net force (L(e_x), L(e_y)) and torque L(rotation about the centroid) of a load."""
        c = self.rigid_modes(geo, centroid).T @ rhs
        return c[:2].copy(), float(c[2])

    # ------------------------------------------------------------------ solve
    def solve(self, geo: Geometry, rho_a, rho_m, delta, model):
        """β (N, 2), net force (2,), net torque of the load, for the state on mesh `geo`."""
        n = self.space.n
        centroid = self.space.centroid(geo)
        rhs = self.load(geo, rho_a, rho_m, delta, model)
        force, torque = self.rigid_components(geo, rhs, centroid)
        solve = self.solver.factor(self.element_matrix(geo))
        if self.constrained:
            a, b = self.pin_nodes
            if abs(geo.points[b, 0] - geo.points[a, 0]) < 1e-3:
                raise FloatingPointError("force balance: pinned nodes no longer transverse to rotation")
            R = self.rigid_modes(geo, centroid)
            MR = np.column_stack([np.concatenate([self.space.mass_apply(geo, R[:n, k]),
                                                  self.space.mass_apply(geo, R[n:, k])])
                                  for k in range(3)])
            G = R.T @ MR
            lam = np.linalg.solve(G, R.T @ rhs)
            beta = solve(rhs - MR @ lam)
            beta -= R @ np.linalg.solve(G, MR.T @ beta)
        else:
            beta = solve(rhs)
        if not np.all(np.isfinite(beta)):
            raise FloatingPointError("force balance: non-finite velocity")
        return np.column_stack([beta[:n], beta[n:]]), force, torque


def solve_velocity(points, triangles, rho_a, rho_m, delta, model):
    """Stand-alone force-balance solve: returns (beta (N, 2), net_force (2,), net_torque)."""
    points = np.asarray(points, float)
    space = P1Space(triangles, len(points))
    fb = ForceBalance(space, model.xi, points)
    geo = space.geometry(points)
    if np.any(geo.area <= 0):
        raise ValueError("solve_velocity: a triangle has non-positive signed area (need CCW)")
    return fb.solve(geo, np.asarray(rho_a, float), np.asarray(rho_m, float), delta, model)
