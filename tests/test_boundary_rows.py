"""The boundary vertices' quadratic velocities (`fvcell.boundary_rows`, Numerics.boundary_velocity):
the area rate at t = 0 against the exact radial solution, through the run's own force balance, and
a run that asks for them moves its boundary with them."""
import numpy as np
import pytest

from fvcell.boundary_rows import BoundaryQuadratic
from fvcell.force_balance import ForceBalance, periphery
from fvcell.fvmesh import FVMesh
from fvcell.geometry import Topology
from fvcell.mesh import disk_mesh
from fvcell.parameters import Model
from fvcell.simulation import initial_stepper, make_setup
from validation.analytic import radial_velocity


def area_rate_errors(cells, load):
    """Relative error of dA/dt(0) as the mesh motion sees it (the polygon's rate from the vertex
    velocities) on uniform ρa = ρm = 1, against the exact radial β at the vertices: (plane, quadratic)."""
    d = disk_mesh(cells, l=0.8)
    topo = Topology.from_triangles(d.triangles)
    mesh = FVMesh(d.points, d.triangles, topo=topo)
    g, m, one = mesh.geom, Model(load=load), np.ones(topo.n_cells)
    bf = np.flatnonzero(topo.right < 0)
    a, b = g.a[bf], g.b[bf]

    def rate(V):
        return float(np.sum(g.lengths[bf] * np.sum(g.normals[bf] * 0.5 * (V[a] + V[b]), 1)))

    r = np.hypot(*d.points.T)
    exact = rate((radial_velocity(r, 1.0, 1.0, m) / np.where(r > 0, r, 1.0))[:, None] * d.points)
    return [(rate(ForceBalance(mesh, m, periphery(g.centres, 0.8), boundary=bnd).solve(one, one).vertex) - exact)
            / exact for bnd in ("plane", "quadratic")]


@pytest.mark.parametrize("load", ["total-stress", "paper-weak-form"])
def test_quadratic_rows_cut_the_area_rate_error(load):
    # measured at 3828 cells: total-stress 4.4e-3 (plane) -> 4.7e-4, weak form -1.2e-3 -> -1.3e-4
    plane, quad = area_rate_errors(4000, load)
    assert abs(quad) < 1e-3                     # issue 33's target: dA/dt(0) within 0.1 %
    assert abs(quad) < 0.2 * abs(plane)
    assert np.sign(quad) == np.sign(plane)      # the same one-sided bias, smaller


def test_a_run_moves_its_boundary_with_the_quadratic_rows():
    setup = make_setup("paper-uniform", cells=400, dt=1e-3, rtol=0.0, scheme="sbdf2",
                       boundary_velocity="quadratic")
    st = initial_stepper(setup)
    st.step()                       # a step on, the flow of the level the run is at
    v, mesh = st.flow(st.level), st.flow.balance.mesh
    q = BoundaryQuadratic.of(setup.topo)
    P = mesh.geom.P
    inner = np.setdiff1d(np.arange(len(v.vertex)), q.vertices)
    assert np.allclose(v.vertex[q.vertices], q.apply(q.weights(mesh.points, mesh.geom.centres), v.beta), rtol=0,
                       atol=1e-14)
    # inside, P's planes as with "plane" (P split at the ring: compare away from it)
    ring = np.flatnonzero(np.abs(np.hypot(*mesh.points.T) - 0.8) < 0.2)
    far = np.setdiff1d(inner, ring)
    assert np.allclose(v.vertex[far], (P @ v.beta)[far], rtol=0, atol=1e-14)
    plain = initial_stepper(make_setup("paper-uniform", cells=400, dt=1e-3, rtol=0.0, scheme="sbdf2",
                                       boundary_velocity="plane"))
    plain.step()
    assert not np.allclose(plain.flow(plain.level).vertex[q.vertices], v.vertex[q.vertices], rtol=0, atol=1e-9)
