"""Time schemes as coefficients: one registry, read by the stepper.

A multistep IMEX step for d/dt(V ρ) = K ρ + V R (eqs 3.36–3.40) is

    (c[0] V^{n+1} ρ^{n+1} + c[1] V^n ρ^n + c[2] V^{n-1} ρ^{n-1}) / τ = K^{n+1} ρ^{n+1}
                                                    + r[0] V^n R^n + r[1] V^{n-1} R^{n-1}

with diffusion implicit on the new mesh and the reaction extrapolated. `be` is eq 3.39–3.40 (the
first step), `sbdf2` is eq 3.38a–b (2-SBDF: 3/2, −2, 1/2 and 2Rⁿ − Rⁿ⁻¹).

>>> SCHEMES["sbdf2"].c, SCHEMES["sbdf2"].r
((1.5, -2.0, 0.5), (2.0, -1.0))
>>> sum(SCHEMES["sbdf2"].c)   # consistency: a constant history is stationary
0.0
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Scheme:
    """Coefficients c (new, n, n−1) of the mass history and r (n, n−1) of the reaction."""

    name: str
    c: tuple
    r: tuple
    levels: int  # how many past levels it needs


BE = Scheme("be", (1.0, -1.0, 0.0), (1.0, 0.0), 1)
SBDF2 = Scheme("sbdf2", (1.5, -2.0, 0.5), (2.0, -1.0), 2)
SCHEMES = {s.name: s for s in (BE, SBDF2)}
