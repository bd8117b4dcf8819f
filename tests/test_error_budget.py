"""The error budget's tools (validation/error_budget.py): its quadratic what-if is exact for
quadratic fields, and the force balance it measures is exact when the exact solution is linear."""
import numpy as np

from fvcell.geometry import Topology, geometry
from fvcell.mesh import disk_mesh
from validation.error_budget import budget, quadratic_boundary_rows


def test_quadratic_boundary_rows_reproduce_a_quadratic_field_at_the_boundary_vertices():
    d = disk_mesh(600)
    topo = Topology.from_triangles(d.triangles)
    g = geometry(topo, d.points)
    Q = quadratic_boundary_rows(topo, d.points, g.centres, d.boundary)

    def q(x):
        return 0.3 + 1.1 * x[:, 0] - 0.7 * x[:, 1] + 2.0 * x[:, 0] ** 2 - 0.9 * x[:, 0] * x[:, 1] + 1.3 * x[:, 1] ** 2

    err = np.abs((Q @ q(g.centres))[d.boundary] - q(d.points[d.boundary]))
    assert err.max() < 1e-11
    # P's planes miss the curvature there: the what-if is a different reconstruction
    assert np.abs((g.P @ q(g.centres))[d.boundary] - q(d.points[d.boundary])).max() > 1e-4


def test_without_the_ring_the_force_balance_is_exact_and_the_budget_adds_up():
    flat = budget(1000, "total-stress", no_ring=True)
    assert flat["velocity_l2"] < 1e-11 and abs(flat["area_rate"]) < 1e-11
    r = budget(1000, "total-stress")
    assert abs(r["reconstruction"] + r["solve"] - r["area_rate"]) < 1e-12
    assert 1e-3 < r["area_rate"] < 5e-2   # the ring and the boundary planes: measured 2.05e-2 at 1020 cells


def test_the_limited_rows_keep_the_plane_where_the_active_stress_has_a_front():
    d = disk_mesh(600)
    topo = Topology.from_triangles(d.triangles)
    g = geometry(topo, d.points)
    f = np.where(g.centres[:, 0] > 0, 1.0, 0.2)             # a front at x = 0 meeting the boundary at y = ±1
    Q = quadratic_boundary_rows(topo, d.points, g.centres, d.boundary, smooth=f, theta=0.05)
    kept = np.diff(Q.indptr)[d.boundary] > 0
    x = d.points[d.boundary, 0]
    assert not kept[np.abs(x) < 0.05].any()                 # at the front: no quadratic row
    assert kept[np.abs(x) > 0.4].all()                      # away from it: all of them
