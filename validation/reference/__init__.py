"""Independent evolving-FEM reference solver: P1 triangles on a Lagrangian mesh of the unit disk.

The paper's own method (sections 3.1–3.3) with numpy/scipy only; it shares no numerical code with
fvcell (it imports only fvcell.parameters and fvcell.scenes).

    run(scene, params, *, record_every=1, progress=None) -> ReferenceResult
    solve_velocity(points, triangles, rho_a, rho_m, delta, model) -> (beta, net_force, net_torque)
    disk_mesh(n_triangles, l) -> DiskMesh
"""
from .force import solve_velocity
from .mesh import DiskMesh, check_mesh, disk_mesh, quality
from .solver import SERIES_KEYS, ReferenceResult, periphery, run

__all__ = ["run", "ReferenceResult", "SERIES_KEYS", "solve_velocity", "disk_mesh", "DiskMesh",
           "check_mesh", "quality", "periphery"]
