"""FiPy `Mesh2D` built from raw triangle arrays, with circumcentre cell centres, moved in place.

FiPy computes geometry once at construction. `FVMesh.move(points)` assigns new vertex coordinates
and recomputes every geometric array from the fixed topology (FiPy's `_setGeometry`), which is
cheaper than a new `Mesh2D` and keeps the mesh object, so `CellVariable`s stay attached.

FiPy terms cache geometry (`term.geomCoeff`), so a term built before a move is stale after it:
fvcell builds its terms afresh each step (`tests/test_fvmesh.py` shows the stale-term trap).

Cell centres are circumcentres (`centres="circumcentre"`, default) or centroids. Face normals are
oriented out of `faceCellIDs[0]` by the triangle's centroid, never by the centres, so that an
obtuse triangle (circumcentre outside it) cannot flip a normal and corrupt the cell volumes.

>>> from fvcell.mesh import disk_mesh
>>> m = FVMesh.from_disk(disk_mesh(500))
>>> import numpy as np
>>> bool(abs(m.cellVolumes.sum() - m.polygon_area()) < 1e-13)
True
"""
from __future__ import annotations

import numpy as np
from fipy.meshes.mesh2D import Mesh2D

from .mesh import DiskMesh, circumcentres


def _faces(triangles):
    """Topology for FiPy: face vertex ids (2, Nf) and cell face ids (3, Nc) from CCW triangles."""
    nc = len(triangles)
    half = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    key = np.sort(half, axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    cell_faces = inv.reshape(3, nc)
    return uniq.T.copy(), cell_faces


class FVMesh(Mesh2D):
    """A FiPy 2D mesh of triangles that knows its triangles and can be moved."""

    def __init__(self, points, triangles, centres="centroid"):
        if centres not in ("circumcentre", "centroid"):
            raise ValueError(f"centres = {centres!r}: choose 'circumcentre' or 'centroid'")
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.centres = centres
        face_vertices, cell_faces = _faces(self.triangles)
        super().__init__(np.asarray(points, float).T.copy(), face_vertices, cell_faces)

    @classmethod
    def from_disk(cls, disk: DiskMesh, centres="centroid"):
        return cls(disk.points, disk.triangles, centres=centres)

    # --- geometry overrides ------------------------------------------------------------------
    def _calcCellCenters(self):
        pts = np.asarray(self.vertexCoords).T
        if self.centres == "circumcentre":
            return circumcentres(pts, self.triangles).T.copy()
        return pts[self.triangles].mean(1).T.copy()

    def _calcFaceNormals(self):
        fv = np.asarray(self.faceVertexIDs)
        x = np.asarray(self.vertexCoords)
        t = x[:, fv[1]] - x[:, fv[0]]
        n = np.array([-t[1], t[0]]) / np.hypot(t[0], t[1])
        cen = x[:, self.triangles.T].mean(1)  # centroids (2, Nc)
        c0 = np.asarray(self.faceCellIDs[0])
        mid = 0.5 * (x[:, fv[0]] + x[:, fv[1]])
        sign = np.where(np.sum(n * (mid - cen[:, c0]), 0) < 0, -1.0, 1.0)
        return n * sign

    # --- moving ------------------------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """Vertex coordinates (Nv, 2) (a copy)."""
        return np.asarray(self.vertexCoords).T.copy()

    def move(self, points):
        """Set vertex coordinates (Nv, 2) and recompute all geometry from the fixed topology."""
        self.vertexCoords = np.asarray(points, float).T.copy()
        self._setGeometry(scaleLength=1.0)

    def polygon_area(self) -> float:
        """Area of the boundary polygon by the shoelace formula over exterior faces."""
        x = np.asarray(self.vertexCoords)
        fv = np.asarray(self.faceVertexIDs)[:, np.asarray(self.exteriorFaces)]
        n = np.asarray(self.faceNormals)[:, np.asarray(self.exteriorFaces)]
        mid = 0.5 * (x[:, fv[0]] + x[:, fv[1]])
        length = np.hypot(*(x[:, fv[1]] - x[:, fv[0]]))
        return float(0.5 * np.sum(np.sum(mid * n, 0) * length))
