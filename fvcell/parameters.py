"""Parameters: the model (paper Table 2 names), the initial state and the numerics.

Three frozen dataclasses, validated on construction, serialisable to and from plain dicts.
Model and numerics are kept apart (design rule 1). Every value is non-dimensional (paper §2.2).

>>> m = Model()
>>> m.e, m.l, m.load
(500.0, 0.8, 'total-stress')
>>> Model(d=-1.0)
Traceback (most recent call last):
...
ValueError: parameter 'd' = -1.0 is out of range: allowed d > 0 (F-actin diffusivity, eq 2.4c)
>>> p = Parameters().with_overrides({"rho_tot": "16", "dt": 5e-4})
>>> p.model.rho_tot, p.numerics.dt
(16.0, 0.0005)
>>> Parameters().with_overrides({"rho_tott": 1})
Traceback (most recent call last):
...
KeyError: "unknown parameter 'rho_tott'; did you mean 'rho_tot'?"
"""
from __future__ import annotations

import difflib
import math
from dataclasses import asdict, dataclass, field, fields, replace

LOADS = ("total-stress", "paper-weak-form")
PERIPHERIES = ("material", "current-radius")
SCHEMES = ("sbdf2", "sbdf2-stiff", "sbdf2-decay", "sbdf2-newton")
EXTRAPOLATIONS = ("auto", "lagged", "linear")
RTOL_RANGE = (1e-10, 0.1)
MIN_CELLS, MAX_CELLS = 200, 60_000


def _positive(name, value, what, allow_zero=False):
    ok = value >= 0 if allow_zero else value > 0
    if not (ok and math.isfinite(value)):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"parameter {name!r} = {value!r} is out of range: allowed {name} {rel} ({what})")


def _choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"parameter {name!r} = {value!r} is not allowed: choose one of {', '.join(allowed)}")


def _coerce(cls, name, value):
    """Convert a string/number to the declared type of field `name` of `cls`, or raise naming it."""
    typ = {f.name: f.type for f in fields(cls)}[name]
    if typ in ("float", float):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name!r}: {value!r} is not a number") from None
        return v
    if typ in ("int", int):
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name!r}: {value!r} is not a number") from None
        if f != int(f):
            raise ValueError(f"parameter {name!r}: {value!r} is not an integer")
        return int(f)
    return str(value)


@dataclass(frozen=True)
class Model:
    """The non-dimensional model, eqs 2.4–2.6, Table 2 values as defaults.

    a: myosin diffusivity damping, D_m = 1/(1 + a ρa) (eq 2.4b)
    k3, k4: feedback and base polymerisation rates; e: depolymerisation rate (eq 3.1b)
    d: F-actin diffusivity; eta1: myosin contraction; eta2: actin protrusion (σ_myo, σ_poly)
    rho_tot: total actin ρtot (eq 2.4c); l: periphery radius of δ (D4)
    load: active-stress load (D1); periphery: δ as material label or current radius (D4)
    xi: cell–substrate friction coefficient ξ ≥ 0 (D2; 0 in the paper)
    """

    a: float = 2.0
    k3: float = 500.0
    k4: float = 5.0
    d: float = 0.4
    e: float = 500.0
    eta1: float = 0.02
    eta2: float = 0.112
    rho_tot: float = 10.0
    l: float = 0.8
    load: str = "total-stress"
    periphery: str = "material"
    xi: float = 0.0

    def __post_init__(self):
        _positive("a", self.a, "myosin diffusivity damping, eq 2.4b", allow_zero=True)
        _positive("k3", self.k3, "feedback polymerisation rate, eq 3.1b", allow_zero=True)
        _positive("k4", self.k4, "base polymerisation rate, eq 3.1b", allow_zero=True)
        _positive("d", self.d, "F-actin diffusivity, eq 2.4c")
        _positive("e", self.e, "depolymerisation rate, eq 2.4c", allow_zero=True)
        _positive("eta1", self.eta1, "myosin contraction coefficient", allow_zero=True)
        _positive("eta2", self.eta2, "actin protrusion coefficient", allow_zero=True)
        _positive("rho_tot", self.rho_tot, "total actin, eq 2.4c")
        if not (0 < self.l < 1):
            raise ValueError(f"parameter 'l' = {self.l!r} is out of range: allowed 0 < l < 1 (periphery radius, D4)")
        _choice("load", self.load, LOADS)
        _choice("periphery", self.periphery, PERIPHERIES)
        _positive("xi", self.xi, "friction coefficient, D2", allow_zero=True)


@dataclass(frozen=True)
class Initial:
    """The initial perturbation of D5: amplitude epsilon, generator seed, number of Fourier modes."""

    epsilon: float = 0.01
    seed: int = 1
    modes: int = 32

    def __post_init__(self):
        if not (0 <= self.epsilon < 1 and math.isfinite(self.epsilon)):
            raise ValueError(f"parameter 'epsilon' = {self.epsilon!r} is out of range: allowed 0 <= epsilon < 1")
        if self.seed < 0:
            raise ValueError(f"parameter 'seed' = {self.seed!r} is out of range: allowed seed >= 0")
        if not (1 <= self.modes <= 1000):
            raise ValueError(f"parameter 'modes' = {self.modes!r} is out of range: allowed 1 <= modes <= 1000")


@dataclass(frozen=True)
class Numerics:
    """Time step τ (dt), end time T (t_end), target cell count, scheme, field-output and
    checkpoint cadences in steps.

    Step control: rtol = 0 takes the fixed step dt (the paper's); rtol > 0 lets `fvcell.adaptive`
    choose each step from a local error estimate, relative tolerance rtol and absolute atol, steps
    at most dt_max, the first step at most dt. output_dt > 0 writes fields at t = k·output_dt instead
    of every output_every steps (with a fixed step it must be a whole number of steps).

    extrapolation: how the explicit parts reach the new step. "lagged" (the paper's): the mesh moves
    with the level-n velocity, x^{n+1} = xⁿ + τ vⁿ (eq 3.42), and the myosin diffusivity is frozen at
    ρaⁿ (eq 3.38a); both are first order in τ. "linear": both extrapolated from levels n and n−1, the
    motion by the variable-step Adams–Bashforth 2, x^{n+1} = xⁿ + τ ((1 + ω/2) vⁿ − (ω/2) vⁿ⁻¹), and
    Γm = Γmⁿ (Γmⁿ/Γmⁿ⁻¹)^ω (linear in log Γm, so it stays positive), which makes the whole step
    second order. "auto" (default): "lagged" with a fixed step, "linear" with rtol > 0 (a controller
    needs one order for all parts); `explicit_order` says which one a run uses.
    """

    dt: float = 1e-3
    t_end: float = 4.0
    cells: int = 5000
    scheme: str = "sbdf2"
    output_every: int = 100
    checkpoint_every: int = 200
    rtol: float = 0.0
    atol: float = 0.0
    dt_max: float = 0.1
    output_dt: float = 0.0
    extrapolation: str = "auto"

    def __post_init__(self):
        _positive("dt", self.dt, "time step")
        _positive("t_end", self.t_end, "end time")
        if self.t_end < self.dt:
            raise ValueError(f"parameter 't_end' = {self.t_end!r} is out of range: allowed t_end >= dt = {self.dt!r}")
        if not (MIN_CELLS <= self.cells <= MAX_CELLS):
            raise ValueError(
                f"parameter 'cells' = {self.cells!r} is out of range: allowed {MIN_CELLS} <= cells <= {MAX_CELLS}")
        lo, hi = RTOL_RANGE
        if not (self.rtol == 0 or lo <= self.rtol <= hi):
            raise ValueError(f"parameter 'rtol' = {self.rtol!r} is out of range: allowed rtol = 0 (fixed step dt) "
                             f"or {lo:g} <= rtol <= {hi:g}")
        _positive("atol", self.atol, "absolute error tolerance", allow_zero=True)
        _positive("dt_max", self.dt_max, "largest step of the step controller")
        _positive("output_dt", self.output_dt, "field output interval, 0 = every output_every steps", allow_zero=True)
        if self.rtol == 0 and not self._whole(self.t_end):
            raise ValueError(f"parameter 't_end' = {self.t_end!r} is not a whole number of steps of dt = {self.dt!r}: "
                             f"allowed t_end = k * dt")
        if self.rtol == 0 and self.output_dt and not self._whole(self.output_dt):
            raise ValueError(f"parameter 'output_dt' = {self.output_dt!r} is not a whole number of steps of "
                             f"dt = {self.dt!r}: allowed output_dt = k * dt (or rtol > 0)")
        _choice("scheme", self.scheme, SCHEMES)
        if self.output_every < 1:
            raise ValueError(f"parameter 'output_every' = {self.output_every!r} is out of range: allowed >= 1")
        if self.checkpoint_every < 0:
            raise ValueError(f"parameter 'checkpoint_every' = {self.checkpoint_every!r} is out of range: "
                             "allowed >= 0 (0: only on failure)")
        _choice("extrapolation", self.extrapolation, EXTRAPOLATIONS)

    def _whole(self, t) -> bool:
        return abs(t / self.dt - round(t / self.dt)) <= 1e-9 * max(1.0, t / self.dt)

    @property
    def adaptive(self) -> bool:
        """True when the step controller chooses the steps (rtol > 0)."""
        return self.rtol > 0

    @property
    def explicit_order(self) -> str:
        """The extrapolation this run uses: `extrapolation`, with "auto" resolved."""
        if self.extrapolation != "auto":
            return self.extrapolation
        return "linear" if self.adaptive else "lagged"

    @property
    def steps(self) -> int:
        """Number of fixed steps, round(T/τ); T must be a whole number of steps to within 1e-9.
        An adaptive run has no step count before it runs (ValueError)."""
        if self.adaptive:
            raise ValueError("an adaptive run (rtol > 0) has no step count before it runs")
        return round(self.t_end / self.dt)


_GROUPS = {"model": Model, "initial": Initial, "numerics": Numerics}


@dataclass(frozen=True)
class Parameters:
    """Everything a run needs besides the scene's initial-field functions."""

    model: Model = field(default_factory=Model)
    initial: Initial = field(default_factory=Initial)
    numerics: Numerics = field(default_factory=Numerics)

    @staticmethod
    def names() -> dict[str, str]:
        """Map each settable name to the group that owns it."""
        return {f.name: g for g, cls in _GROUPS.items() for f in fields(cls)}

    def with_overrides(self, values: dict) -> "Parameters":
        """A copy with `values` (name -> value, strings allowed) applied; unknown names are errors."""
        owners = self.names()
        changes: dict[str, dict] = {g: {} for g in _GROUPS}
        for name, value in values.items():
            if name not in owners:
                close = difflib.get_close_matches(name, owners, n=3, cutoff=0.6)
                hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else \
                    f"; valid names: {', '.join(sorted(owners))}"
                raise KeyError(f"unknown parameter {name!r}{hint}")
            g = owners[name]
            changes[g][name] = _coerce(_GROUPS[g], name, value)
        return Parameters(**{g: replace(getattr(self, g), **changes[g]) for g in _GROUPS})

    def to_dict(self) -> dict:
        return {g: asdict(getattr(self, g)) for g in _GROUPS}

    @classmethod
    def from_dict(cls, d: dict) -> "Parameters":
        flat = {k: v for g in _GROUPS for k, v in d.get(g, {}).items()}
        extra = set(d) - set(_GROUPS)
        if extra:
            raise KeyError(f"unknown parameter group(s) {sorted(extra)}; expected {sorted(_GROUPS)}")
        return cls().with_overrides(flat)
