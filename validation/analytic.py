"""Closed-form and ODE reference solutions used by the tests of both solvers.

- `radial_velocity`: the exact force-balance velocity for spatially uniform ρa, ρm on the unit disk
  (ξ = 0), for each load option of decision D1.
- `bessel_mode`: a decaying zero-flux diffusion mode on a fixed disk.
- `uniform_dilution`: a uniform field carried by the expansion β = c x.
- `uniform_kinetics`: ρa(t) of the spatially uniform actin kinetics (eq 2.4c) at fixed area, by a
  stiff ODE solver at tight tolerances.

>>> import numpy as np
>>> from fvcell.parameters import Model
>>> u1 = radial_velocity(np.array([1.0]), 1.0, 1.0, Model(load="paper-weak-form"))
>>> round(float(u1[0]), 6)   # u(1) = 0.32 J with J = eta2 = 0.112
0.03584
>>> u1 = radial_velocity(np.array([1.0]), 1.0, 1.0, Model())
>>> round(float(u1[0]), 6)   # 0.18 J - 0.01 rho_m
0.01016
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.special import j0, jn_zeros

#: First positive zero of J0' = -J1: the slowest zero-flux radial mode of the unit disk.
J1_ZERO = float(jn_zeros(1, 1)[0])


def radial_loads(rho_a: float, rho_m: float, model) -> tuple[float, float]:
    """Outward line force F_i on r = l and outward boundary traction F_b for uniform ρa, ρm (D1).

    With f = δ η2 ρa − η1 ρm and J = η2 ρa (the jump of f across r = l):
    paper-weak-form, load ∫ψ·∇f: F_i = +J, F_b = 0;
    total-stress, load ∫ f ∇·ψ = −∫ψ·∇f + ∮ f ψ·n: F_i = −J, F_b = f(1) = J − η1 ρm.
    """
    J = model.eta2 * rho_a
    if model.load == "paper-weak-form":
        return J, 0.0
    if model.load == "total-stress":
        return -J, J - model.eta1 * rho_m
    raise ValueError(f"unknown load {model.load!r}")


def radial_velocity(r, rho_a: float, rho_m: float, model):
    """Exact radial speed u(r), β = u(r) e_r, for uniform ρa, ρm on the unit disk, ξ = 0.

    Away from r = l, div(∇β + ∇βᵀ) = 2∇(∇·β) = 0 gives u = A r + B/r; regularity at 0, continuity
    at l, the jump 2[u'] = −F_i at r = l and 2u'(1) = F_b give
    u = C r/2 (r < l), u = C r/2 − F_i (r² − l²)/(4r) (r > l), C = F_b + F_i (1 + l²)/2.
    """
    r = np.asarray(r, float)
    Fi, Fb = radial_loads(rho_a, rho_m, model)
    l = model.l
    C = Fb + Fi * (1 + l * l) / 2
    outer = C * r / 2 - Fi * (r * r - l * l) / (4 * np.where(r > 0, r, 1.0))
    return np.where(r > l, outer, C * r / 2)


def bessel_mode(x, y, t, D: float, amplitude: float = 0.5, mean: float = 1.0):
    """mean + amplitude J0(α r) exp(−D α² t), α = first zero of J1: solves ∂ρ/∂t = D Δρ on the
    unit disk with zero flux, ∂ρ/∂r (1) = −α J1(α) = 0."""
    r = np.hypot(x, y)
    return mean + amplitude * j0(J1_ZERO * r) * np.exp(-D * J1_ZERO**2 * t)


def uniform_dilution(t, c: float, rho0: float = 1.0, area0: float = np.pi):
    """Uniform ρ carried by β = c x (∇·β = 2c): ρ(t) = ρ0 exp(−2ct), area(t) = A0 exp(2ct)."""
    t = np.asarray(t, float)
    return rho0 * np.exp(-2 * c * t), area0 * np.exp(2 * c * t)


def kinetics_rhs(rho_a, area: float, model):
    """Uniform-state actin rate (k3 ρ²/(1+ρ²) + k4) ρcyt − e ρ, ρcyt = (ρtot − A ρ)/A (eq 2.4c, D3)."""
    rho_cyt = (model.rho_tot - area * rho_a) / area
    return (model.k3 * rho_a**2 / (1 + rho_a**2) + model.k4) * rho_cyt - model.e * rho_a


def uniform_kinetics(t_eval, model, rho_a0: float = 1.0, area: float = np.pi):
    """ρa(t) at the times `t_eval` for the spatially uniform kinetics at fixed area (Radau,
    rtol 1e-12, atol 1e-14)."""
    t_eval = np.asarray(t_eval, float)
    sol = solve_ivp(lambda t, y: kinetics_rhs(y, area, model), (0.0, float(t_eval[-1])), [rho_a0],
                    method="Radau", t_eval=t_eval, rtol=1e-12, atol=1e-14,
                    jac=lambda t, y: [[_kinetics_jac(y[0], area, model)]])
    if not sol.success:
        raise RuntimeError(f"uniform_kinetics: solve_ivp failed: {sol.message}")
    return sol.y[0]


def _kinetics_jac(rho, area, model):
    g = model.k3 * rho**2 / (1 + rho**2) + model.k4
    dg = model.k3 * 2 * rho / (1 + rho**2) ** 2
    rho_cyt = (model.rho_tot - area * rho) / area
    return dg * rho_cyt - g - model.e
