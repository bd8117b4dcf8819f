"""Unit-disk triangle meshes from numpy/scipy, FiPy `Mesh2D` from raw arrays, quality metrics, meshio I/O.

The mesh family is a near-equilateral Delaunay triangulation (Persson–Strang force smoothing of a hex
lattice) with vertices exactly on r = 1 and on the periphery ring r = l, whose consecutive pairs are
mesh edges so that δ (D4) jumps on faces. The solver's cell centres are the triangles' centroids
(`fvcell.geometry`): its consistent face gradient is exact for linear fields on any triangulation,
so it needs no orthogonality.

>>> m = disk_mesh(1000, l=0.8)
>>> 850 < m.n_cells < 1150, m.ring_edges_ok
(True, True)
>>> q = quality(m.points, m.triangles)
>>> bool(q.min_angle_deg > 25)
True
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

from .parameters import MAX_CELLS, MIN_CELLS


@dataclass(frozen=True)
class DiskMesh:
    """A triangulated unit disk: vertex coordinates (Nv, 2), CCW triangles (Nc, 3), and which
    vertices lie on the boundary circle and on the ring r = l. Generation time in seconds."""

    points: np.ndarray
    triangles: np.ndarray
    boundary: np.ndarray  # vertex indices on r = 1, in angular order
    ring: np.ndarray  # vertex indices on r = l, in angular order
    l: float
    seconds: float

    @property
    def n_cells(self) -> int:
        return len(self.triangles)

    @property
    def ring_edges_ok(self) -> bool:
        """Whether every consecutive pair of ring vertices is a mesh edge (δ jumps on faces)."""
        e = edges(self.triangles)
        have = set(map(tuple, np.sort(e, axis=1).tolist()))
        pairs = np.sort(np.stack([self.ring, np.roll(self.ring, -1)], 1), axis=1)
        return all(tuple(p) in have for p in pairs.tolist())


def edges(triangles: np.ndarray) -> np.ndarray:
    """Unique undirected edges (Ne, 2) of a triangulation, each sorted."""
    e = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    # one integer key per edge: np.unique(axis=0) gives the same rows, in the same order, 5x slower
    # (the mesh relaxation calls this 80 times)
    n = int(e.max()) + 1 if len(e) else 1
    key = np.unique(e[:, 0].astype(np.int64) * n + e[:, 1])
    return np.stack([key // n, key % n], 1).astype(e.dtype)


def _spacing(cells: int) -> float:
    """Edge length h of equilateral triangles whose count covering area π is `cells`."""
    return float(np.sqrt(4 * np.pi / (np.sqrt(3) * cells)))


def ring_range(cells: int) -> tuple[float, float]:
    """The radii l the vertex ring of disk_mesh(cells) may have: 0.05 <= l <= 1 - h/2. The ring
    needs room for its flanking rows: within h/3.5 of the boundary the relaxation breaks it at 20k
    and 60k cells (h/3 holds at 200 to 60k, measured; 0.05, 0.8 and 1 − h/2 make meshes at 100k and
    120k); at 0.05 it is still a ring of 8 vertices."""
    return 0.05, 1.0 - _spacing(cells) / 2


def _circle(n: int, r: float, offset: float) -> np.ndarray:
    t = offset + 2 * np.pi * np.arange(n) / n
    return r * np.stack([np.cos(t), np.sin(t)], 1)


def disk_mesh(cells: int, l: float = 0.8, iterations: int = 80, flank: bool = True) -> DiskMesh:
    """A unit-disk mesh of about `cells` near-equilateral triangles with a vertex ring on r = l.

    Free vertices start on a hex lattice and are relaxed by Persson–Strang bar forces (distmesh)
    with the circle and ring vertices fixed; free vertices never cross the ring, so the ring stays
    a chain of edges (checked). Deterministic: no random numbers.
    """
    if not (MIN_CELLS <= cells <= MAX_CELLS):
        raise ValueError(f"parameter 'cells' = {cells!r} is out of range: allowed {MIN_CELLS} <= cells <= {MAX_CELLS}")
    lo, hi = ring_range(cells)
    if not (lo <= l <= hi):
        raise ValueError(f"parameter 'l' = {l!r} is out of range for {cells} cells: allowed {lo:g} <= l <= {hi:.4f} "
                         f"(1 - h/2, h = {_spacing(cells):.4f} the mesh spacing)")
    t0 = time.perf_counter()
    h = _spacing(cells)
    nb, nl = max(12, round(2 * np.pi / h)), max(8, round(2 * np.pi * l / h))
    # Fixed vertices: the circles r = 1 and r = l, each flanked by a row of vertices offset by half a
    # spacing at one triangle height, so the triangles touching a circle are near-equilateral and
    # acute (a circumcentre next to a circle then stays inside its triangle).
    hb, hl = 2 * np.pi / nb * np.sqrt(3) / 2, 2 * np.pi * l / nl * np.sqrt(3) / 2
    rows = [(nb, 1.0, 0.0), (nl, l, np.pi / nl)]
    annulus_free = True
    if flank:
        rows += [(nl, l - hl, 0.0)]
        if (1 - hb) - (l + hl) >= 2.0 * h:
            rows += [(nb, 1 - hb, np.pi / nb), (nl, l + hl, 0.0)]
        else:
            # the annulus l < r < 1 is too narrow for free vertices: fill it with fixed rows at
            # equal radial spacing, alternately offset
            k = max(0, round((1 - l) / (h * np.sqrt(3) / 2)) - 1)
            for j in range(1, k + 1):
                rr = l + j * (1 - l) / (k + 1)
                nr = round(2 * np.pi * rr / h)
                rows.append((nr, rr, (j % 2) * np.pi / nr))
            annulus_free = False
    else:
        hb = hl = 0.0
    fixed = np.concatenate([_circle(n, rr, off) for n, rr, off in rows])
    # hex lattice, minus points near the fixed rows
    ny = int(np.ceil(1.2 / (h * np.sqrt(3) / 2)))
    j, i = np.mgrid[-ny:ny + 1, -ny:ny + 1]
    lattice = np.stack([h * (i + 0.5 * (j % 2)), h * np.sqrt(3) / 2 * j], -1).reshape(-1, 2)
    r = np.hypot(*lattice.T)
    keep = (r < 1 - hb - 0.6 * h) & (np.abs(r - l) > hl + 0.6 * h) & ((r < l) | annulus_free)
    free = lattice[keep]
    inner = np.hypot(*free.T) < l
    p = np.concatenate([fixed, free])
    nfix = len(fixed)
    # radial bounds keep each free vertex in its region, clear of the fixed rows
    lo = np.where(inner, 0.0, l + hl + 0.3 * h)
    hi = np.where(inner, l - hl - 0.3 * h, 1 - hb - 0.3 * h)

    def triangulate(p):
        return Delaunay(p).simplices

    tri = triangulate(p)
    p_last = p.copy()
    for _ in range(iterations):
        if np.max(np.hypot(*(p - p_last).T)) > 0.1 * h:
            tri, p_last = triangulate(p), p.copy()
        bars = edges(tri)
        vec = p[bars[:, 0]] - p[bars[:, 1]]
        L = np.hypot(*vec.T)
        L0 = 1.2 * np.sqrt(np.mean(L**2))
        F = np.maximum(L0 - L, 0) / L
        fv = F[:, None] * vec
        tot = np.zeros_like(p)
        np.add.at(tot, bars[:, 0], fv)
        np.add.at(tot, bars[:, 1], -fv)
        pf = p[nfix:] + 0.2 * tot[nfix:]
        rf = np.hypot(*pf.T)
        rc = np.clip(rf, lo, hi)
        pf *= (rc / np.where(rf > 0, rf, 1.0))[:, None]
        p = np.concatenate([fixed, pf])
    tri = triangulate(p)
    tri = _ccw(p, tri)
    mesh = DiskMesh(points=p, triangles=tri, boundary=np.arange(nb), ring=np.arange(nb, nb + nl), l=l,
                    seconds=time.perf_counter() - t0)
    if not mesh.ring_edges_ok:
        raise RuntimeError(f"disk_mesh({cells}): ring r = {l} is not a chain of mesh edges")
    return mesh


def _ccw(p, tri):
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = tri.copy()
    flip = area2 < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return tri


# ---------------------------------------------------------------------------------------------
# Geometry and quality


def signed_areas(points, triangles):
    """Signed triangle areas (positive for counter-clockwise)."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


@dataclass(frozen=True)
class Quality:
    """Mesh quality: min/max angle (degrees), min shape quality 4√3 A / Σ l² (1 = equilateral)."""

    min_angle_deg: float
    max_angle_deg: float
    min_quality: float


def shape_quality(points, triangles):
    """Per-triangle 4√3 A / (l1² + l2² + l3²): 1 for equilateral, <= 0 for inverted."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    s = np.sum((b - a) ** 2, 1) + np.sum((c - b) ** 2, 1) + np.sum((a - c) ** 2, 1)
    return 4 * np.sqrt(3) * signed_areas(points, triangles) / s


def quality(points, triangles) -> Quality:
    P = points[triangles]
    ang = []
    for k in range(3):  # three corners, vectorised over triangles
        u = P[:, (k + 1) % 3] - P[:, k]
        v = P[:, (k + 2) % 3] - P[:, k]
        cosang = np.sum(u * v, 1) / (np.hypot(*u.T) * np.hypot(*v.T))
        ang.append(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
    ang = np.stack(ang, 1)
    return Quality(float(ang.min()), float(ang.max()), float(shape_quality(points, triangles).min()))


# ---------------------------------------------------------------------------------------------
# meshio


def to_meshio(points, triangles, cell_data=None, point_data=None):
    """A meshio.Mesh with real triangle cells (ParaView reads VTU/XDMF/...)."""
    import meshio

    cd = {k: [np.asarray(v)] for k, v in (cell_data or {}).items()}
    return meshio.Mesh(np.column_stack([points, np.zeros(len(points))]), [("triangle", triangles)],
                       cell_data=cd, point_data=point_data or {})


def write_mesh(path, mesh: DiskMesh):
    """Write a disk mesh with a cell field `delta` (1 outside the ring) in any meshio format."""
    cen = mesh.points[mesh.triangles].mean(1)
    delta = (np.hypot(*cen.T) > mesh.l).astype(float)
    to_meshio(mesh.points, mesh.triangles, {"delta": delta}).write(path)


def check_writable_format(path, source=None):
    """Refuse (ValueError naming `source`, one line) a mesh file name whose format meshio cannot
    write here: an unknown extension, or one whose writer needs a package that is not installed
    (XDMF and MED need h5py, for example). Found by writing one triangle to a scratch file of the
    same extension, so the answer is meshio's own, before any work."""
    import tempfile
    from pathlib import Path

    import meshio

    src = source or f"mesh file {str(path)!r}"
    p = Path(path)
    two = "".join(p.suffixes[-2:])
    ext = two if two in meshio.extension_to_filetypes else p.suffix
    if ext not in meshio.extension_to_filetypes:
        raise ValueError(f"{src}: unknown mesh format {ext or '(no extension)'!r}; use an extension meshio writes, "
                         f"e.g. .vtu, .vtk, .msh, .obj, .off, .stl (.xdmf with h5py installed)")
    tri = to_meshio(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([[0, 1, 2]]))
    with tempfile.TemporaryDirectory() as scratch:
        try:
            tri.write(str(Path(scratch) / f"probe{ext}"))
        except ModuleNotFoundError as err:
            raise ValueError(f"{src}: writing {ext} needs the Python package {err.name!r}, which is not installed "
                             f"(pip install {err.name}); or choose .vtu, .vtk or .msh") from None
    return ext


def read_mesh(path, source=None):
    """(points (Nv, 2), triangles (Nc, 3)) as stored in any meshio-readable triangle mesh (not
    reoriented: `validate_triangulation` checks orientation). ValueError naming `source` (default
    "mesh file 'PATH'") if the file is missing, a folder, not a mesh meshio reads, or not made of
    triangles in the plane."""
    import os

    import meshio

    from pathlib import Path

    src = source or f"mesh file {str(path)!r}"
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{src}: no such file")
    if p.is_dir():
        raise ValueError(f"{src}: is a folder, not a mesh file")
    if not os.access(p, os.R_OK):
        raise ValueError(f"{src}: not readable (permission denied)")
    import contextlib
    import io

    said = io.StringIO()
    try:
        # meshio prints its own errors and, for a file it cannot parse, calls sys.exit(1)
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            m = meshio.read(path)
    except ModuleNotFoundError as err:
        raise ValueError(f"{src}: reading {p.suffix} needs the Python package {err.name!r}, which is not installed "
                         f"(pip install {err.name}); or convert the mesh to .vtu, .vtk or .msh") from None
    except (Exception, SystemExit) as err:  # ReadError, SystemExit, and KeyError/ValueError/... on junk
        text = " ".join(ln.strip().removeprefix("Error: ") for ln in said.getvalue().splitlines() if ln.strip())
        detail = text or (str(err).strip() if not isinstance(err, SystemExit) else "") or type(err).__name__
        raise ValueError(f"{src}: not a mesh file meshio can read ({detail}; formats by extension: .vtu, .vtk, "
                         f".msh, .xdmf, .obj, .off, .stl, ...)") from None
    blocks = [c.data for c in m.cells if c.type == "triangle"]
    other = sorted({c.type for c in m.cells} - {"triangle", "line", "vertex"})
    if not blocks:
        raise ValueError(f"{src}: has no triangle cells" + (f" (it has {', '.join(other)}): only triangle meshes "
                                                            "are supported" if other else ""))
    if other:
        raise ValueError(f"{src}: mixes triangles with {', '.join(other)} cells: only triangles are supported")
    tri = np.concatenate(blocks)
    pts = np.asarray(m.points, float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"{src}: expected 2D or 3D vertex coordinates, got an array of shape {pts.shape}")
    if pts.shape[1] == 3 and np.ptp(pts[:, 2]) > 1e-12 * max(np.ptp(pts[:, 0]), 1e-300):
        raise ValueError(f"{src}: is not planar: its z coordinates vary")
    return pts[:, :2], tri.astype(np.int64)


def smooth_interior(disk: DiskMesh, iterations: int = 200) -> DiskMesh:
    """`disk` with its interior vertices moved by Laplacian smoothing (each to the mean of its edge
    neighbours), the boundary vertices and the connectivity kept. A vertex moves only if none of its
    cells gets worse below QUALITY_TARGET, so no cell inverts and the worst quality never falls;
    it stops when nothing moves or the worst cell reaches QUALITY_TARGET. For a user's mesh with
    slivers; fvcell's own disks need none (ring vertices would move too).

    >>> d = disk_mesh(300)
    >>> rng = np.random.default_rng(0)
    >>> inner = np.setdiff1d(np.arange(len(d.points)), d.boundary)
    >>> p = d.points.copy(); p[inner] += rng.uniform(-0.02, 0.02, (len(inner), 2))
    >>> rough = DiskMesh(p, d.triangles, d.boundary, d.ring, d.l, 0.0)
    >>> q0, q1 = (float(shape_quality(m.points, m.triangles).min()) for m in (rough, smooth_interior(rough)))
    >>> bool(q1 > q0), bool(np.array_equal(smooth_interior(rough).points[d.boundary], p[d.boundary]))
    (True, True)
    """
    import scipy.sparse as sp

    pts, tri = disk.points, disk.triangles
    n = len(pts)
    e = edges(tri)
    adj = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    mean = sp.diags(1.0 / np.asarray(adj.sum(1)).ravel()) @ adj
    inner = np.ones(n, bool)
    inner[disk.boundary] = False
    p = pts.copy()
    q = shape_quality(p, tri)
    for _ in range(iterations):
        moved = inner.copy()
        for _ in range(8):   # a move that leaves one of its cells worse and below the target is undone
            cand = np.where(moved[:, None], mean @ p, p)
            qc = shape_quality(cand, tri)
            bad = (qc < q) & (qc < QUALITY_TARGET)
            if not bad.any():
                break
            moved[tri[bad].ravel()] = False
        else:
            cand, qc = p, q
        if not moved.any() or np.array_equal(cand, p):
            break
        p, q = cand, qc
        if q.min() >= QUALITY_TARGET:
            break
    best = p
    return DiskMesh(best, tri, disk.boundary, disk.ring, disk.l, disk.seconds)


QUALITY_TARGET = 0.5  # `smooth_interior` stops once the worst cell is this good (fvcell's disks: ~0.8)


def validate_triangulation(points, triangles, source="mesh") -> DiskMesh:
    """A DiskMesh from user arrays, or ValueError saying what is wrong: not 2D, unused or missing
    vertices, degenerate or inconsistently oriented triangles, non-manifold edges, not a single
    disk-like piece (connected, one boundary loop, Euler characteristic 1). An all-clockwise mesh is
    reoriented as a whole (that changes nothing physical); a mixed one is refused."""
    points = np.asarray(points, float)
    tri = np.asarray(triangles)
    if points.ndim != 2 or points.shape[1] != 2 or tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
        raise ValueError(f"{source}: expected 2D points (N, 2) and triangles (M, 3)")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{source}: vertex coordinates are not all finite")
    tri = tri.astype(np.int64)
    if tri.min() < 0 or tri.max() >= len(points):
        raise ValueError(f"{source}: triangles refer to vertices outside 0..{len(points) - 1}")
    used = np.zeros(len(points), bool)
    used[tri.ravel()] = True
    if not used.all():
        raise ValueError(f"{source}: {int((~used).sum())} vertices belong to no triangle")
    area = signed_areas(points, tri)
    scale = np.mean(np.abs(area))
    if np.any(np.abs(area) <= 1e-12 * scale):
        raise ValueError(f"{source}: {int(np.sum(np.abs(area) <= 1e-12 * scale))} degenerate (zero-area) triangles")
    half = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    uniq, counts = np.unique(np.sort(half, axis=1), axis=0, return_counts=True)
    if np.any(counts > 2):
        raise ValueError(f"{source}: not a manifold: {int(np.sum(counts > 2))} edges are shared by more than two triangles")
    if np.all(area < 0):
        tri, area = tri[:, [0, 2, 1]], -area
    if np.any(area < 0):
        raise ValueError(f"{source}: triangles are not consistently oriented ({int(np.sum(area < 0))} of {len(tri)} "
                         "are clockwise)")
    half = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    directed, dcount = np.unique(half, axis=0, return_counts=True)
    if np.any(dcount > 1):
        raise ValueError(f"{source}: triangles are not consistently oriented (an edge is used twice in one direction)")
    nv, ne, nf = len(points), len(uniq), len(tri)
    bnd = uniq[counts == 1]
    deg = np.bincount(bnd.ravel(), minlength=nv)
    if np.any(deg > 2):
        raise ValueError(f"{source}: not a manifold: {int(np.sum(deg > 2))} boundary vertices are pinch points")
    import scipy.sparse as _sp
    from scipy.sparse.csgraph import connected_components

    g = _sp.coo_matrix((np.ones(ne), (uniq[:, 0], uniq[:, 1])), shape=(nv, nv))
    ncomp = connected_components(g, directed=False)[0]
    bg = _sp.coo_matrix((np.ones(len(bnd)), (bnd[:, 0], bnd[:, 1])), shape=(nv, nv))
    nloops = connected_components(bg, directed=False)[0] - int(np.sum(deg == 0))
    if ncomp != 1 or nloops != 1 or nv - ne + nf != 1:
        raise ValueError(f"{source}: not disk-like: {ncomp} connected piece{'s' * (ncomp != 1)}, {nloops} boundary loops, "
                         f"Euler characteristic {nv - ne + nf} (a disk has 1, 1, 1)")
    bverts = np.unique(bnd)
    return DiskMesh(points=points, triangles=tri, boundary=bverts, ring=np.array([], np.int64), l=float("nan"),
                    seconds=0.0)
