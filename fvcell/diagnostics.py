"""Diagnostics of one time level: area, centroid, masses, G-actin, speed, mesh quality (all
integrals are sums over cells of V_i × value, exact for the FV state)."""
from __future__ import annotations

import numpy as np

from .kinetics import rho_cyt

COLUMNS = ("t", "area", "centroid_x", "centroid_y", "myosin_mass", "actin_mass", "rho_cyt", "total_actin",
           "max_speed", "min_quality", "net_force_x", "net_force_y", "net_torque")


def integrals(volumes, centres, rho_a, rho_m, rho_tot) -> dict:
    """Area |Ω|, centroid, ∫ρm, ∫ρa, ρcyt (D3) and total actin ∫ρa + ρcyt|Ω| (D6: ≡ ρtot)."""
    area = float(np.sum(volumes))
    c = volumes @ centres / area
    am = float(volumes @ rho_a)
    rc = float(rho_cyt(am, area, rho_tot))
    return {"area": area, "centroid_x": float(c[0]), "centroid_y": float(c[1]),
            "myosin_mass": float(volumes @ rho_m), "actin_mass": am, "rho_cyt": rc,
            "total_actin": am + rc * area}
