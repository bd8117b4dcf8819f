"""Moving the Lagrangian mesh: vertex velocities from cell velocities, the Euler update of eq 3.42,
and the check that the moved mesh is still a valid triangulation.

Vertex velocities are `P @ β` with P the linear-exact cell-to-vertex interpolation of
`fvcell.geometry` (a plain average of the surrounding cells is only first order at the boundary).
"""
from __future__ import annotations

import numpy as np

from .geometry import Geometry
from .mesh import shape_quality


class MeshError(RuntimeError):
    """The moved mesh has an inverted, degenerate or badly shaped cell."""


def vertex_velocity(g: Geometry, beta_cells) -> np.ndarray:
    """(Nv, 2) vertex velocities interpolated from cell velocities (Nc, 2), exact for linear β."""
    return g.P @ np.asarray(beta_cells)


def advance(points, vertex_velocity_value, dt) -> np.ndarray:
    """x^{n+1} = x^n + τ v (eq 3.42)."""
    return points + dt * vertex_velocity_value


def check_mesh(points, triangles, *, min_quality=0.05, where=""):
    """Raise MeshError naming the worst cell if a triangle is inverted or its shape quality
    4√3 A/Σl² falls below `min_quality`; return the minimum quality otherwise."""
    q = shape_quality(points, triangles)
    worst = int(np.argmin(q))
    if not np.isfinite(q[worst]) or q[worst] < min_quality:
        kind = "inverted or degenerate" if not (q[worst] > 0) else "badly shaped"
        raise MeshError(f"mesh {kind} cell {worst} (quality {q[worst]:.3g} < {min_quality}){where}")
    return float(q[worst])
