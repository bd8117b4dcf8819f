"""Myosin and actin transport on the moving P1 mesh: BE first step and 2-SBDF (paper eqs 3.36–3.40).

Semi-discrete (nodal values are Lagrangian, so d/dt acts on M(t) ω(t)):
    d/dt (M ω) = −S(ρ) ω,                        S(ρ) = ∫ ∇φi·∇φj / (1 + a ρ)
    d/dt (M ρ) = −d K ρ + R(ρ),                  R(ρ) = −e M ρ + k4 a_mon H + k3 a_mon L(ρ)
with a_mon = ρcyt = (ρtot − ∫ρa) / |Ω| (decision D3).

First step (3.39, 3.40):
    (M¹ + τ S¹(ρ⁰)) ω¹ = M⁰ ω⁰
    (M¹ + dτ K¹) ρ¹     = M⁰ ρ⁰ + τ R⁰
Then (3.38a, 3.38b), exactly as written:
    (3Mⁿ⁺¹ + 2τ Sⁿ⁺¹(ρⁿ)) ωⁿ⁺¹  = 4Mⁿωⁿ − Mⁿ⁻¹ωⁿ⁻¹
    (3Mⁿ⁺¹ + 2dτ Kⁿ⁺¹) ρⁿ⁺¹     = 4Mⁿρⁿ − Mⁿ⁻¹ρⁿ⁻¹ + 4τ Rⁿ − 2τ Rⁿ⁻¹
where a superscript on a matrix names the mesh it is assembled on and Rᵏ uses the mesh at tᵏ.
S on the new mesh takes its coefficient from the nodal ρaⁿ (the same nodal vector on any mesh).
Because 1ᵀS = 0, Σ(Mⁿ⁺¹ωⁿ⁺¹) = Σ(Mⁿωⁿ): the myosin mass is conserved to round-off.

Note: S(ρⁿ) in 3.38a lags the coefficient by one step, an O(τ) error whenever ρa changes in
time, so the paper's scheme is only first order for myosin (tests/test_reference.py measures it).
`myosin_coefficient="extrapolated"` (not the paper's) uses S(2ρⁿ − ρⁿ⁻¹) instead and is second
order; the default "lagged" is the paper's.

The stepper here owns the history (Mⁿ⁻¹ωⁿ⁻¹, Mⁿ⁻¹ρⁿ⁻¹, Rⁿ⁻¹, ρⁿ⁻¹).
"""
from __future__ import annotations

import numpy as np

from .assembly import Geometry, P1Space
from .linear import FixedSolver


class Transport:
    """Owns the previous time level and advances (ρa, ρm) from the mesh at tⁿ to tⁿ⁺¹."""

    def __init__(self, space: P1Space, model, dt: float, myosin_coefficient: str = "lagged"):
        if myosin_coefficient not in ("lagged", "extrapolated"):
            raise ValueError(f"myosin_coefficient = {myosin_coefficient!r}: use 'lagged' (paper) "
                             "or 'extrapolated'")
        self.space, self.model, self.dt = space, model, float(dt)
        self.extrapolate = myosin_coefficient == "extrapolated"
        self.solver = FixedSolver(space.rows, space.cols, space.n)
        self.prev = None          # (M ω, M ρ, R, ρ) at tⁿ⁻¹

    def reaction(self, geo: Geometry, rho_a: np.ndarray):
        """(Rⁿ, Mⁿρⁿ, a_mon) on mesh `geo`."""
        m, s = self.model, self.space
        h = s.integrate_basis(geo)
        m_rho = s.mass_apply(geo, rho_a)
        a_mon = (m.rho_tot - m_rho.sum()) / geo.area.sum()
        r = -m.e * m_rho + a_mon * (m.k4 * h + m.k3 * s.feedback(geo, rho_a))
        return r, m_rho, a_mon

    def step(self, geo_n: Geometry, geo_new: Geometry, rho_a: np.ndarray, rho_m: np.ndarray):
        """Return (ρaⁿ⁺¹, ρmⁿ⁺¹) on the mesh `geo_new`, given the state at tⁿ on `geo_n`."""
        s, m, tau = self.space, self.model, self.dt
        r_n, m_rho, _ = self.reaction(geo_n, rho_a)
        m_om = s.mass_apply(geo_n, rho_m)
        mass = s.mass_local(geo_new)
        grad2 = s.stiffness_local(geo_new)
        rho_coef = rho_a
        if self.prev is None:                     # backward Euler, eqs 3.39–3.40
            c0, rhs_m, rhs_a = 1.0, m_om, m_rho + tau * r_n
            tau_eff = tau
        else:                                     # 2-SBDF, eqs 3.38a–3.38b
            pm_om, pm_rho, pr, p_rho = self.prev
            if self.extrapolate:
                rho_coef = 2 * rho_a - p_rho
            c0, tau_eff = 3.0, 2.0 * tau
            rhs_m = 4 * m_om - pm_om
            rhs_a = 4 * m_rho - pm_rho + 4 * tau * r_n - 2 * tau * pr
        coef = s.myosin_coefficient(rho_coef, m.a)[:, None, None]
        om_new = self.solver.factor(c0 * mass + tau_eff * coef * grad2)(rhs_m)
        rho_new = self.solver.factor(c0 * mass + tau_eff * m.d * grad2)(rhs_a)
        self.prev = (m_om, m_rho, r_n, rho_a)
        return rho_new, om_new
