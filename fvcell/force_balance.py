"""The viscous force balance: velocity β from the active stress, cell-centred finite volumes.

Paper eq 2.4a, ∇·(σv + σmyo + σpoly) = 0, σv = ∇β + ∇βᵀ, with boundary condition 2.6b; its FEM form
is eqs 3.26–3.28, solved once per step (eq 3.38c) on the current mesh. With σa = −f I,
f = δ η2 ρa − η1 ρm, and friction ξ ≥ 0 (D2), per triangle i:  Σ_faces |f| σv n + load_i − ξ V_i β_i = 0.

Interior faces: σv from the consistent ("diamond") face gradient of `geometry` (exact for linear
fields: translations and the rotation (−y, x) carry no traction). Boundary faces: the viscous
traction is prescribed, never computed from a gradient. Face values of f: mean of the two cells
(interior), mean of P f at the face's ends (boundary). Loads (decision D1):
- "total-stress": (σv + σa) n = 0 on ∂Ω (weak load ∫ f ∇·ψ): boundary faces carry nothing,
  load_i = −Σ_interior |f| f_f n_f; net force and torque vanish to round-off.
- "paper-weak-form" (eqs 3.26–3.28 literally, σv n = 0 of 2.6b, load ∫ ψ·∇f): load_i =
  +Σ_all faces |f| f_f n_f. Uniform ρ: u(1) = 0.32 J, and 0.18 J − 0.01 ρm for total-stress.
Interface vertices of δ (the ring r = l) interpolate side by side (`split_weights`).

Rigid modes (D2), ξ = 0: the bordered system [[K, B], [Bᵀ, 0]] (β, λ) = (load, 0), B = V R,
R = [e_x, e_y, (x − x̄)^⊥], yields the zero-mean, zero-mean-rotation velocity and removes the
load's incompatible rigid part Bλ. Solved exactly without its dense rows (factorising those is
4x slower at 5k cells): K̂ = K + U Uᵀ pins β1, β2 of the leftmost cell and β2 of the rightmost; 1ᵀK = 0 exactly, so
λx,y = F/|Ω|; λrot makes the pinned values of K̂⁻¹(load − Bλ) vanish (then the pins carry no
reaction and K β = load − Bλ); β is that solution projected V-orthogonally off R.

Fast path `solve`: K (2Nc × 2Nc) assembled through index maps fixed per topology (`Operator`),
factorised by SuperLU; the factor is kept and, while the mesh moves, reused by iterative
refinement to a backward error of RTOL (refactorised when that gets slow). `solve_fipy`: the same
discretisation as coupled FiPy equations, swept to convergence (tests and cross-checks).
"""
from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .parameters import LOADS

RTOL = 1e-15  # backward error max|r| / (‖A‖∞ max|x| + max|b|) accepted from a reused factor
MAX_REFINE = 8  # refinement steps with a kept factor before refactorising
STALE_AFTER = 5  # a kept factor that needed more steps than this is dropped after the solve
LU_OPTIONS = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options=dict(SymmetricMode=True))


def periphery(centres, l: float) -> np.ndarray:
    """δ per cell: 1.0 where |centre| > l (D4): initial centres for the material label, current
    centres for the current-radius option."""
    c = np.asarray(centres, float)
    return (np.hypot(c[:, 0], c[:, 1]) > l).astype(float)


def active_stress(rho_a, rho_m, delta, model) -> np.ndarray:
    """f = δ η2 ρa − η1 ρm per cell (σa = −f I)."""
    return np.asarray(delta, float) * model.eta2 * np.asarray(rho_a, float) - model.eta1 * np.asarray(rho_m, float)


def rigid_modes(geom) -> np.ndarray:
    """R (2Nc, 3): translations e_x, e_y and the rotation (−(y − ȳ), x − x̄) about the centroid."""
    x = geom.centres - np.average(geom.centres, axis=0, weights=geom.volumes)
    z, o = np.zeros(len(x)), np.ones(len(x))
    return np.column_stack([np.r_[o, z], np.r_[z, o], np.r_[-x[:, 1], x[:, 0]]])


def split_weights(topo, geom, delta):
    """(P's weights in stencil order with interface rows replaced, number of interface vertices).

    An interface vertex touches cells with δ = 0 and δ = 1 (the ring r = l is a chain of faces,
    D4): β is continuous there but its gradient jumps (line force), so one plane through both sides
    is off by O(h |[∇β]|) and the L2 error drops to order 1.5. Its row becomes the mean of the
    weighted least-squares planes through each side's stencil cells (sides with >= 3 cells): still
    exact for linear fields, and exact for continuous fields that are linear on each side.
    """
    sv, sc, nv = topo.stencil_vertex, topo.stencil_cell, topo.n_vertices
    w0 = _p_weights(geom.P, sv, sc)
    side = (np.asarray(delta)[sc] > 0.5).astype(np.int64)
    cnt = np.bincount(2 * sv + side, minlength=2 * nv).reshape(nv, 2)
    sel = (cnt > 0).all(1)[sv]
    if not np.any(sel):
        return w0, 0
    v, c, s = sv[sel], sc[sel], side[sel]
    dx = geom.centres[c] - _vertex_points(topo, geom)[v]
    w = 1.0 / np.sum(dx * dx, 1)
    basis = np.column_stack([np.ones(len(v)), dx])
    N = np.zeros((nv, 2, 3, 3))
    np.add.at(N, (v, s), w[:, None, None] * basis[:, :, None] * basis[:, None, :])
    scale = np.einsum("...ii->...", N)
    good = (cnt >= 3) & (np.abs(np.linalg.det(N)) > 1e-10 * np.maximum(scale, 1e-300) ** 3)
    N[~good] = np.eye(3)
    row0 = np.linalg.solve(N, np.broadcast_to(np.eye(3)[0], (nv, 2, 3))[..., None])[..., 0]
    ngood = good.sum(1)
    use = sel.copy()
    use[sel] = ngood[v] > 0  # keep P's row where neither side can carry a plane
    keep = ngood[v] > 0
    w1 = w0.copy()
    w1[use] = (good[v, s] * w * np.sum(row0[v, s] * basis, 1) / np.maximum(ngood[v], 1))[keep]
    return w1, int(((cnt > 0).all(1) & (ngood > 0)).sum())


def _p_weights(P, sv, sc):
    """P's weights in stencil order (its own data when P is in that order, as geometry builds it)."""
    same = P.nnz == len(sc) and np.array_equal(P.indices, sc) and np.array_equal(np.diff(P.indptr), np.bincount(sv, minlength=P.shape[0]))
    return P.data.copy() if same else np.asarray(P[sv, sc]).ravel()


def _vertex_points(topo, geom):
    """Vertex coordinates recovered from the geometry: x_a, x_b = x_f ∓ |f| t / 2."""
    pts, half = np.zeros((topo.n_vertices, 2)), 0.5 * geom.lengths[:, None] * geom.tangents
    pts[geom.a], pts[geom.b] = geom.midpoints - half, geom.midpoints + half
    return pts


def consistent_geometry(topo, geom, delta):
    """`geom` with P (split at interface vertices, `split_weights`) and the face gradient Gn, Gt
    rebuilt from it (the formulas of `geometry.geometry`). Reference for tests and `solve_fipy`."""
    P = sp.csr_matrix((split_weights(topo, geom, delta)[0], (topo.stencil_vertex, topo.stencil_cell)),
                      shape=(topo.n_vertices, topo.n_cells))
    fi, nf = np.flatnonzero(topo.interior), topo.n_faces
    pm = np.r_[np.ones(len(fi)), -np.ones(len(fi))]
    D = sp.csr_matrix((pm, (np.r_[fi, fi], np.r_[geom.b[fi], geom.a[fi]])), shape=(nf, topo.n_vertices))
    Gt = (sp.diags(1.0 / geom.lengths) @ D @ P).tocsr()
    jump = sp.csr_matrix((pm, (np.r_[fi, fi], np.r_[topo.right[fi], topo.left[fi]])), shape=(nf, topo.n_cells))
    inv_en = np.where(topo.interior, 1.0 / np.where(topo.interior, geom.e_dot_n, 1.0), 0.0)
    Gn = (sp.diags(inv_en) @ (jump - sp.diags(geom.e_dot_t) @ Gt)).tocsr()
    return replace(geom, P=P, Gn=Gn, Gt=Gt)


def loads(topo, geom, f, kind: str = "total-stress"):
    """(load (Nc, 2), net force (2,), net torque) of the active stress f per cell (D1).
    The torque is Σ over cell faces of (x_f − x̄) × face force, about the centroid x̄."""
    if kind not in LOADS:
        raise ValueError(f"load = {kind!r}: choose one of {', '.join(LOADS)}")
    interior = topo.interior
    ff = np.zeros(topo.n_faces)
    ff[interior] = 0.5 * (f[topo.left[interior]] + f[topo.right[interior]])
    sign = -1.0
    if kind == "paper-weak-form":
        fv = geom.P @ f
        bnd = ~interior
        ff[bnd] = 0.5 * (fv[geom.a[bnd]] + fv[geom.b[bnd]])
        sign = 1.0
    phi = (sign * geom.lengths * ff)[:, None] * geom.normals  # force on the left cell
    load = np.column_stack([geom.C @ phi[:, 0], geom.C @ phi[:, 1]])
    xm = geom.midpoints - np.average(geom.centres, axis=0, weights=geom.volumes)
    torque = float(np.sum(geom.C @ (xm[:, 0] * phi[:, 1] - xm[:, 1] * phi[:, 0])))
    return load, load.sum(0), torque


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


class Operator:
    """Index maps of the consistent viscous operator on one topology, and the kept factorisation.

    K β = −Σ_faces |f| σv(β) n per cell, β = (β1 of all cells, β2 of all cells). On an interior
    face (left L, right R, vertices a, b with x_b − x_a = |f| t), for traction component c and
    velocity component d: |f| (α_cd/(e·n)) (β_R − β_L) + (γ_cd − α_cd (e·t)/(e·n)) (P_b − P_a) β,
    α = n·Γ_cd·n, γ = n·Γ_cd·t, Γ11 = diag(2, 1), Γ12 = [[0, 0], [1, 0]], Γ21 = Γ12ᵀ, Γ22 = diag(1, 2).
    The vertex part is M_cd P with M_cd (Nc × Nv) having the triangle's three vertices per row.
    """

    def __init__(self, topo):
        nc, tri = topo.n_cells, topo.triangles
        self.sv, self.sc = topo.stencil_vertex, topo.stencil_cell
        self.nc, self.n = nc, 2 * nc
        self.fi = np.flatnonzero(topo.interior)
        L, R = topo.left[self.fi], topo.right[self.fi]
        self.f0 = topo.faces[self.fi, 0]
        f1 = topo.faces[self.fi, 1]
        slot = lambda cells, verts: 3 * cells + np.argmax(tri[cells] == verts[:, None], axis=1)  # noqa: E731
        self.m_slots = np.concatenate([slot(L, self.f0), slot(L, f1), slot(R, self.f0), slot(R, f1)])
        # vertex part: (cell i, its vertex k) x stencil entries of that vertex
        counts = np.bincount(self.sv, minlength=topo.n_vertices)
        cnt, start = counts[tri.ravel()], np.r_[0, np.cumsum(counts)][tri.ravel()]
        self.e_slot = np.repeat(np.arange(3 * nc), cnt)
        self.e_sten = np.arange(len(self.e_slot)) + np.repeat(start - np.r_[0, np.cumsum(cnt)[:-1]], cnt)
        diag = np.arange(nc)
        rows1 = np.concatenate([L, L, R, R, self.e_slot // 3, diag])
        cols1 = np.concatenate([L, R, L, R, self.sc[self.e_sten], diag])
        rows = np.concatenate([rows1 + c * nc for c in (0, 0, 1, 1)])
        cols = np.concatenate([cols1 + d * nc for d in (0, 1, 0, 1)])
        uniq, inv = np.unique(cols * self.n + rows, return_inverse=True)
        self.inv, self.nnz = inv.ravel(), len(uniq)
        self.indices = (uniq % self.n).astype(np.int32)
        self.indptr = np.r_[0, np.cumsum(np.bincount(uniq // self.n, minlength=self.n))].astype(np.int32)
        self.pins, self.lu = None, None  # pinned dofs (re-chosen if no longer transverse); (kind, factor)
        self.stats = {"factorisations": 0, "reused": 0}

    def matrix(self, geom, diagonal=None, weights=None) -> sp.csc_matrix:
        """K (CSC) for `geom`, plus an optional diagonal (2Nc,); `weights`: P's weights in stencil
        order (default geom.P's, see `split_weights`)."""
        fi = self.fi
        n, t, e, length = geom.normals[fi], geom.tangents[fi], geom.e[fi], geom.lengths[fi]
        en, et = np.sum(e * n, 1), np.sum(e * t, 1)
        nx, ny, tx, ty = n[:, 0], n[:, 1], t[:, 0], t[:, 1]
        alpha = (2 * nx * nx + ny * ny, nx * ny, nx * ny, nx * nx + 2 * ny * ny)
        gamma = (2 * nx * tx + ny * ty, ny * tx, nx * ty, nx * tx + 2 * ny * ty)
        s0 = np.where(geom.a[fi] == self.f0, -1.0, 1.0)  # sign of vertex f0 in P_b − P_a
        pdat = (_p_weights(geom.P, self.sv, self.sc) if weights is None else weights)[self.e_sten]
        dg = np.zeros(self.n) if diagonal is None else np.asarray(diagonal, float)
        vals = []
        for blk in range(4):
            w2 = length * alpha[blk] / en
            wt = (gamma[blk] - alpha[blk] * et / en) * s0
            M = np.bincount(self.m_slots, weights=np.concatenate([-wt, wt, wt, -wt]), minlength=3 * self.nc)
            d = dg[:self.nc] if blk == 0 else dg[self.nc:] if blk == 3 else np.zeros(self.nc)
            vals += [w2, -w2, -w2, w2, M[self.e_slot] * pdat, d]
        data = np.bincount(self.inv, weights=np.concatenate(vals), minlength=self.nnz)
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def solve(self, A, rhs, kind):
        """Solve A X = rhs (2Nc, k): refine with the kept factor of the same kind, else factorise."""
        its = 0
        if self.lu is not None and self.lu[0] == kind:
            lu = self.lu[1]
            X = lu.solve(rhs)
            anorm = np.bincount(A.indices, np.abs(A.data), minlength=A.shape[0]).max()  # ‖A‖∞
            res_old = np.inf
            while its < MAX_REFINE:
                r = rhs - A @ X  # normwise backward error per column
                res = np.max(np.abs(r).max(0) / (anorm * np.abs(X).max(0) + np.abs(rhs).max(0) + 1e-300))
                if res <= RTOL:
                    self.stats["reused"] += 1
                    if its + 1 > STALE_AFTER:  # slow: factorise afresh next time
                        self.lu = None
                    return X, its + 1
                if res > 0.2 * res_old:
                    break
                X += lu.solve(r)
                res_old, its = res, its + 1
        self.lu = (kind, spla.splu(A, **LU_OPTIONS))
        self.stats["factorisations"] += 1
        return self.lu[1].solve(rhs), 0


_CACHE: dict = {}


def operator(topo) -> Operator:
    """The Operator of `topo`, built once and kept while `topo` lives."""
    key, hit = id(topo), _CACHE.get(id(topo))
    if hit is not None and hit[0]() is topo:
        return hit[1]
    op = Operator(topo)
    _CACHE[key] = (weakref.ref(topo, lambda _r, k=key: _CACHE.pop(k, None)), op)
    return op


def solve(topo, geom, rho_a, rho_m, delta, model, *, cache: Operator | None = None,
          split: bool = True) -> Velocity:
    """Velocity of the force balance for cell states ρa, ρm and periphery δ (per cell) on `geom`.
    `cache`: the topology's `Operator` (default `operator(topo)`); `split`: interface vertices of δ
    interpolate side by side (`split_weights`), else geom.P as it is."""
    t0 = time.perf_counter()
    f = active_stress(rho_a, rho_m, delta, model)
    load, force, torque = loads(topo, geom, f, model.load)
    return _solve_load(topo, geom, load, model.xi, force, torque, cache, delta if split else None, t0)


def solve_load(topo, geom, load, xi: float = 0.0, *, delta=None, cache: Operator | None = None) -> Velocity:
    """Test hook: solve with a prescribed cell force load (Nc, 2) (∫ body force + ∮ traction);
    torque about the centroid from the cell centres."""
    load = np.asarray(load, float)
    xm = geom.centres - np.average(geom.centres, axis=0, weights=geom.volumes)
    torque = float(np.sum(xm[:, 0] * load[:, 1] - xm[:, 1] * load[:, 0]))
    return _solve_load(topo, geom, load, xi, load.sum(0), torque, cache, delta, time.perf_counter())


def _solve_load(topo, geom, load, xi, force, torque, cache, delta, t0) -> Velocity:
    op = cache if cache is not None else operator(topo)
    nc = topo.n_cells
    w = split_weights(topo, geom, np.zeros(nc) if delta is None else delta)[0]
    b = np.r_[load[:, 0], load[:, 1]]
    vol2 = np.r_[geom.volumes, geom.volumes]
    if xi > 0:
        A = op.matrix(geom, xi * vol2, w)
        X, its = op.solve(A, b[:, None], ("xi", xi))
        beta, lam = X[:, 0], np.zeros(3)
        res = np.linalg.norm(b - A @ beta) / max(np.linalg.norm(b), 1e-300)
    else:
        x = geom.centres[:, 0]
        if op.pins is None or abs(x[op.pins[2] - nc] - x[op.pins[0]]) < 0.5 * np.ptp(x):  # keep them transverse
            ia, ib = int(np.argmin(x)), int(np.argmax(x))
            op.pins = np.array([ia, nc + ia, nc + ib])
        pin = np.zeros(2 * nc)
        pin[op.pins] = 1.0
        A = op.matrix(geom, pin, w)  # K̂ = K + U Uᵀ, U = unit columns at three pinned dofs
        R = rigid_modes(geom)
        B = vol2[:, None] * R
        lam_t = np.asarray(force) / geom.volumes.sum()  # 1ᵀK = 0: λx,y = F/|Ω|
        X, its = op.solve(A, np.column_stack([b - B[:, :2] @ lam_t, B[:, 2]]), ("pinned", *op.pins))
        u1, u2 = X[op.pins, 0], X[op.pins, 1]  # parallel 3-vectors; zero for a compatible load
        lam_r = float(u1 @ u2 / (u2 @ u2))
        z = X[:, 0] - lam_r * X[:, 1]
        G = R.T @ (vol2[:, None] * R)
        beta = z - R @ np.linalg.solve(G, R.T @ (vol2 * z))
        lam = np.r_[lam_t, lam_r]
        res = np.linalg.norm(b - (A @ beta - pin * beta) - B @ lam) / max(np.linalg.norm(b), 1e-300)
    cells = np.column_stack([beta[:nc], beta[nc:]])
    P = sp.csr_matrix((w, (topo.stencil_vertex, topo.stencil_cell)), shape=(topo.n_vertices, nc))
    return Velocity(cells, np.asarray(force, float), float(torque), lam, load,
                    float(res), its, time.perf_counter() - t0, P @ cells)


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
