"""Triangle meshes of the unit disk for the evolving P1 reference solver (numpy/scipy only).

The mesh is built from points on concentric circles: a centre point, rings inside r = l, a ring
exactly on r = l (the jump of the periphery label δ, decision D4), rings outside it and a ring exactly
on r = 1. Ring spacing is √3/2·h and the arc spacing h, so the triangles are close to equilateral.
Each ring gets a seeded random angular offset (no four cocircular points), the points are
triangulated by `scipy.spatial.Delaunay`, and a few Laplacian smoothing passes (re-triangulating
after each) move the free points; points on r = l and r = 1 never move. The result is checked:
consecutive points of the r = l ring are mesh edges, the boundary edges are the r = 1 ring, all
triangles are counter-clockwise with positive area.

Nothing here is shared with fvcell's own mesh code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay


@dataclass(frozen=True)
class DiskMesh:
    points: np.ndarray       # (N, 2) vertex coordinates
    triangles: np.ndarray    # (M, 3) vertex indices, counter-clockwise
    ring: np.ndarray         # indices of the vertices on r = l, in angular order
    boundary: np.ndarray     # indices of the vertices on r = 1, in angular order
    l: float

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    @property
    def min_angle(self) -> float:
        """Smallest interior angle of any triangle, in degrees."""
        return float(np.min(triangle_angles(self.points, self.triangles)))


# ----------------------------------------------------------------------------- geometry helpers
def signed_areas(points, triangles):
    p = points[triangles]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def triangle_angles(points, triangles):
    """(M, 3) interior angles in degrees."""
    p = points[triangles]
    out = np.empty((len(triangles), 3))
    for i in range(3):
        u = p[:, (i + 1) % 3] - p[:, i]
        v = p[:, (i + 2) % 3] - p[:, i]
        c = np.sum(u * v, 1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        out[:, i] = np.degrees(np.arccos(np.clip(c, -1, 1)))
    return out


def quality(points, triangles):
    """4√3·area / (sum of squared edge lengths) per triangle: 1 for equilateral, 0 for degenerate."""
    p = points[triangles]
    s = sum(np.sum((p[:, (i + 1) % 3] - p[:, i]) ** 2, 1) for i in range(3))
    return 4 * np.sqrt(3) * signed_areas(points, triangles) / s


def edges(triangles):
    """Unique undirected edges (E, 2), sorted pairs."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def boundary_edges(triangles):
    """Directed boundary edges (B, 2), oriented as in their counter-clockwise triangle (domain on
    the left), i.e. the outward normal of edge (p, q) is (q - p) rotated by -90 degrees."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e[cnt[inv.ravel()] == 1]


# ----------------------------------------------------------------------------- construction
def _ring_points(n_target, l, rng):
    """Concentric-ring point set for spacing h chosen from the target triangle count."""
    def build(h):
        dr = np.sqrt(3) / 2 * h
        n_in = max(1, int(round(l / dr)))
        n_out = max(1, int(round((1 - l) / dr)))
        radii = np.concatenate([np.arange(1, n_in + 1) * l / n_in,
                                l + np.arange(1, n_out + 1) * (1 - l) / n_out])
        pts, tags = [np.zeros((1, 2))], [np.array([0])]
        for k, r in enumerate(radii):
            m = max(6, int(round(2 * np.pi * r / h)))
            th = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(m) / m
            pts.append(np.column_stack([r * np.cos(th), r * np.sin(th)]))
            tag = 1 if k == n_in - 1 else 2 if k == len(radii) - 1 else 0
            tags.append(np.full(m, tag))
        return np.concatenate(pts), np.concatenate(tags)

    h0 = np.sqrt(4 * np.pi / (np.sqrt(3) * n_target))
    best = None
    for h in h0 * np.linspace(0.85, 1.15, 61):      # ring counts are integers: scan, keep closest
        state = rng.bit_generator.state
        pts, tags = build(h)
        rng.bit_generator.state = state             # the same offsets for every trial h
        n_tri = 2 * len(pts) - np.count_nonzero(tags == 2) - 2
        if best is None or abs(n_tri - n_target) < best[0]:
            best = (abs(n_tri - n_target), h)
    return build(best[1])


def _triangulate(points):
    tri = Delaunay(points).simplices.astype(np.int64)
    a = signed_areas(points, tri)
    flip = a < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return tri[np.abs(a) > 1e-14]


def _smooth(points, tri, fixed, iterations):
    for _ in range(iterations):
        e = edges(tri)
        n = len(points)
        s = np.zeros((n, 2))
        np.add.at(s, e[:, 0], points[e[:, 1]])
        np.add.at(s, e[:, 1], points[e[:, 0]])
        deg = np.bincount(e.ravel(), minlength=n)[:, None]
        new = s / deg
        points = np.where(fixed[:, None], points, new)
        tri = _triangulate(points)
    return points, tri


def _angular_order(points, idx):
    th = np.arctan2(points[idx, 1], points[idx, 0])
    return idx[np.argsort(th)]


def check_mesh(mesh: DiskMesh, tol=1e-12):
    """Raise ValueError unless the ring r = l is made of mesh edges, the boundary is the r = 1
    ring and every triangle is counter-clockwise with positive area."""
    p, t = mesh.points, mesh.triangles
    if np.any(signed_areas(p, t) <= 0):
        raise ValueError("mesh has a triangle with non-positive signed area")
    if np.any(np.abs(np.hypot(*p[mesh.ring].T) - mesh.l) > tol):
        raise ValueError("ring vertices are not on r = l")
    if np.any(np.abs(np.hypot(*p[mesh.boundary].T) - 1) > tol):
        raise ValueError("boundary vertices are not on r = 1")
    e = {tuple(x) for x in edges(t)}
    r = mesh.ring
    pairs = np.sort(np.column_stack([r, np.roll(r, -1)]), axis=1)
    missing = [tuple(x) for x in pairs if tuple(x) not in e]
    if missing:
        raise ValueError(f"{len(missing)} consecutive r = l ring pairs are not mesh edges")
    be = boundary_edges(t)
    if set(be.ravel()) != set(mesh.boundary.tolist()) or len(be) != len(mesh.boundary):
        raise ValueError("boundary edges are not exactly the r = 1 ring")


def disk_mesh(n_triangles: int, l: float = 0.8, smooth: int = 0, seed: int = 0) -> DiskMesh:
    """A checked triangulation of the unit disk with about `n_triangles` triangles, a ring of
    vertices on r = l whose consecutive pairs are edges, boundary vertices exactly on r = 1.

    `smooth` Laplacian passes are off by default: on these ring meshes they raise the mean quality
    (0.95 -> 0.985 at 5000 triangles) but lower the minimum angle (41 -> 33 degrees), and the
    minimum is what matters for the solver."""
    if not (100 <= n_triangles <= 200_000):
        raise ValueError(f"n_triangles = {n_triangles} is out of range [100, 200000]")
    rng = np.random.default_rng(seed)
    pts, tags = _ring_points(n_triangles, l, rng)
    fixed = tags > 0
    tri = _triangulate(pts)
    for it in range(smooth, -1, -1):       # fall back to fewer passes if a check would fail
        p2, t2 = _smooth(pts, tri, fixed, it)
        mesh = DiskMesh(p2, t2, _angular_order(p2, np.flatnonzero(tags == 1)),
                        _angular_order(p2, np.flatnonzero(tags == 2)), float(l))
        try:
            check_mesh(mesh)
            return mesh
        except ValueError:
            if it == 0:
                raise
    raise AssertionError("unreachable")
