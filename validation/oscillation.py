"""The period-2 oscillation of a finished run's curve: the signature of 2-SBDF beyond its stability
limit (model notes D7), which can stay positive and finite. Used by the stability map and the
work-precision study to flag such runs."""
from __future__ import annotations

OSC_BOUND = 1e-3          # period-2 amplitude bound (relative to the actin mass), criterion (b)


def period2(t, y):
    """(max over the 2nd half, max over the 3rd quarter, max over the last quarter) of the period-2
    amplitude |y_{n+2} − 3y_{n+1} + 3y_n − y_{n−1}|/8, relative to mean |y|."""
    import numpy as np

    t, y = np.asarray(t, float), np.asarray(y, float)
    if len(y) < 12:
        return 0.0, 0.0, 0.0
    p = np.abs(y[3:] - 3 * y[2:-1] + 3 * y[1:-2] - y[:-3]) / 8 / max(np.mean(np.abs(y)), 1e-300)
    tm, T = t[1:-2], t[-1]
    half, q3, q4 = tm >= T / 2, (tm >= T / 2) & (tm < 0.75 * T), tm >= 0.75 * T
    f = lambda m: float(p[m].max()) if m.any() else 0.0
    return f(half), f(q3), f(q4)
