"""Actin kinetics of eq 2.4c / 3.1b as pure functions of arrays (with the D3 and D8 readings).

f(ρa, ρcyt) = (k3 ρa²/(1 + ρa²) + k4) ρcyt − e ρa, with the well-mixed G-actin concentration
ρcyt = (ρtot − ∫Ω ρa) / |Ω| (D3: a concentration, as eq 2.4c says; eq 3.34's k2 is k3, D8).

>>> from fvcell.parameters import Model
>>> m = Model()
>>> float(rho_cyt(actin_mass=3.0, area=3.0, rho_tot=10.0))
2.3333333333333335
>>> float(reaction(1.0, 0.0, m))   # no G-actin: pure depolymerisation -e
-500.0
"""
from __future__ import annotations

import numpy as np


def rho_cyt(actin_mass, area, rho_tot):
    """G-actin concentration ρcyt = (ρtot − ∫ρa)/|Ω| (eq 2.4c, D3)."""
    return (rho_tot - actin_mass) / area


def reaction(rho_a, rho_cyt_value, model):
    """Actin reaction rate f(ρa, ρcyt) per unit area (eq 3.1b)."""
    rho_a = np.asarray(rho_a, float)
    return (model.k3 * rho_a**2 / (1 + rho_a**2) + model.k4) * rho_cyt_value - model.e * rho_a


def myosin_diffusivity(rho_a, model):
    """D_m(ρa) = 1/(1 + a ρa) (eq 2.4b; eq 3.1a's ρ is ρa, D8)."""
    return 1.0 / (1.0 + model.a * np.asarray(rho_a, float))


def newton_rate(rho_a, rho_cyt_value, model) -> np.ndarray:
    """k = g'(ρa) ρcyt = 2 k3 ρa/(1 + ρa²)² ρcyt per cell (1/time): the derivative of the
    polymerisation g(ρa) ρcyt in ρa at fixed ρcyt (eq 3.1b)."""
    rho = np.asarray(rho_a, float)
    return 2 * model.k3 * rho / (1 + rho**2) ** 2 * rho_cyt_value
