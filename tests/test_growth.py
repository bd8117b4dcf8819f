"""The growth rate the step controller bounds (`fvcell.growth`): the largest eigenvalue λ of the
linearised actin kinetics J = V⁻¹K_d + diag(g'ρcyt − e) − g Vᵀ/|Ω| (eqs 2.4c, 3.1b).

`GrowthMode`'s inverse-iteration estimate against the dense eigenvalues of J on a small disk, for a
state whose top mode has a non-zero mean (so the G-actin pool's rank one enters λ) and for one whose
top mode is non-radial; and the bound's form, τ ≤ √rtol/λ.
"""
import math

import numpy as np
import pytest

from fvcell.geometry import Topology, geometry
from fvcell.growth import GrowthMode, local_rates, step_limit
from fvcell.mesh import disk_mesh
from fvcell.parameters import Model
from fvcell.schemes import feedback
from fvcell.terms import diffusion_matrix


@pytest.fixture(scope="module")
def disk():
    d = disk_mesh(400)
    return geometry(Topology.from_triangles(d.triangles), d.points)


def dense_top(g, rho, m):
    """Largest real part of the eigenvalues of J, dense."""
    V = g.volumes
    K = diffusion_matrix(g, np.full(len(g.lengths), m.d)).toarray()
    J = K / V[:, None] + np.diag(local_rates(g, rho, m)) - np.outer(feedback(rho, m), V) / V.sum()
    return float(np.max(np.linalg.eigvals(J).real))


@pytest.mark.parametrize("profile", ["radial", "tilted"])
def test_growth_rate_matches_the_dense_eigenvalue(disk, profile):
    m = Model()
    x, y = disk.centres.T
    rho = 0.95 + (0.05 * (x**2 + y**2) if profile == "radial" else 0.03 * x)
    exact = dense_top(disk, rho, m)
    lam = GrowthMode().rate(disk, rho, m)
    print(f"\n{profile}: λ = {lam:.4f}, dense {exact:.4f}, largest local rate {local_rates(disk, rho, m).max():.2f}")
    assert lam == pytest.approx(exact, rel=5e-4)   # the pool moves λ by 2.4e-3 (radial): a wrong sign fails
    assert exact < local_rates(disk, rho, m).max()   # diffusion and the pool hold it below the local rate


def test_step_limit_is_sqrt_rtol_over_lambda():
    assert step_limit(100.0, 1e-4) == pytest.approx(1e-4)
    assert step_limit(0.0, 1e-3) == math.inf and step_limit(-5.0, 1e-3) == math.inf
