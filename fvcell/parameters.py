"""Parameters: the model (paper Table 2 names), the initial state and the numerics.

Three frozen dataclasses, validated on construction, serialisable to and from plain dicts.
Model and numerics are kept apart (design rule 1). Every value is non-dimensional (paper §2.2).

>>> m = Model()
>>> m.e, m.l, m.load
(500.0, 0.8, 'total-stress')
>>> Model(d=-1.0)
Traceback (most recent call last):
...
ValueError: parameter 'd' = -1.0 is out of range: allowed 0 < d <= 1e+06 (F-actin diffusivity, eq 2.4c)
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
import numbers
from dataclasses import asdict, dataclass, field, fields, replace

LOADS = ("total-stress", "paper-weak-form")
PERIPHERIES = ("material", "current-radius")
SCHEMES = ("sbdf2", "sbdf2-stiff", "sbdf2-newton")
EXTRAPOLATIONS = ("auto", "lagged", "linear")
RTOL_RANGE = (1e-10, 0.1)
MIN_CELLS, MAX_CELLS = 200, 120_000
MAX_FIXED_STEPS = 10**8
MAX_FRAMES = 10**6   # field outputs a run may write with output_dt (each is a file)
# The paper's own time stepping (eqs 3.38–3.40): 2-SBDF at the fixed step dt. `fvcell run
# --paper-stepping`, `fvcell.run(**PAPER_STEPPING)`. The defaults are error-controlled steps instead.
PAPER_STEPPING = {"rtol": 0.0, "scheme": "sbdf2"}


@dataclass(frozen=True)
class Bound:
    """The allowed range of one number: lo < x (lo <= x if closed_lo) and x < hi (x <= hi if
    closed_hi); `what` says what it is (and where the paper has it)."""

    lo: float
    hi: float
    what: str
    closed_lo: bool = True
    closed_hi: bool = True

    def text(self, name) -> str:
        lo = "" if self.lo == -math.inf else f"{_fmt(self.lo)} {'<=' if self.closed_lo else '<'} "
        hi = "" if self.hi == math.inf else f" {'<=' if self.closed_hi else '<'} {_fmt(self.hi)}"
        return f"{lo}{name}{hi}"

    def holds(self, x) -> bool:
        return ((x >= self.lo if self.closed_lo else x > self.lo) and (x <= self.hi if self.closed_hi else x < self.hi))


def _fmt(v) -> str:
    return str(int(v)) if isinstance(v, int) else f"{v:g}"


# Upper bounds are far outside the paper's values (Table 2) and keep every rate, step count and
# array size finite in double precision; a value beyond them is a typo, not a study.
BOUNDS = {
    "a": Bound(0, 1e6, "myosin diffusivity damping, eq 2.4b"),
    "k3": Bound(0, 1e6, "feedback polymerisation rate, eq 3.1b"),
    "k4": Bound(0, 1e6, "base polymerisation rate, eq 3.1b"),
    "d": Bound(0, 1e6, "F-actin diffusivity, eq 2.4c", closed_lo=False),
    "e": Bound(0, 1e6, "depolymerisation rate, eq 2.4c"),
    "eta1": Bound(0, 1e6, "myosin contraction coefficient, sigma_myo"),
    "eta2": Bound(0, 1e6, "actin protrusion coefficient, sigma_poly"),
    "rho_tot": Bound(0, 1e4, "total actin, eq 2.4c", closed_lo=False),
    "l": Bound(0.05, 1, "periphery radius of delta, D4 (and 1 - l at least half a mesh spacing: fvcell.mesh.disk_mesh)", closed_hi=False),
    "xi": Bound(0, 1e6, "cell-substrate friction coefficient, D2"),
    "epsilon": Bound(0, 1, "amplitude of the initial perturbation, D5", closed_hi=False),
    "seed": Bound(0, 2**63 - 1, "seed of the initial perturbation, D5"),
    "modes": Bound(1, 1000, "Fourier modes of the initial perturbation, D5"),
    "front_width": Bound(0, 0.5, "width of the polarized scene's actin front; 0: the paper's jump"),
    "dt": Bound(1e-8, 1, "time step: the fixed step, or with rtol > 0 the first step's cap"),
    "t_end": Bound(0, 1e4, "end time T", closed_lo=False),
    "cells": Bound(MIN_CELLS, MAX_CELLS, "target number of triangles"),
    "output_every": Bound(1, 10**9, "field output every N steps"),
    "checkpoint_every": Bound(0, 10**9, "checkpoint every N steps and at the end; 0: only on failure"),
    "rtol": Bound(0, RTOL_RANGE[1], "relative tolerance of error-controlled steps; 0: fixed steps of dt"),
    "atol": Bound(0, 1e3, "absolute error tolerance of error-controlled steps"),
    "dt_max": Bound(1e-8, 1e3, "largest step of error-controlled steps"),
    "output_dt": Bound(0, 1e4, "field output interval; 0: every output_every steps"),
}
BOUNDARY_VELOCITIES = ("plane", "quadratic")   # Numerics.boundary_velocity, fvcell.boundary_rows
CHOICES = {"load": LOADS, "periphery": PERIPHERIES, "scheme": SCHEMES, "extrapolation": EXTRAPOLATIONS,
           "boundary_velocity": BOUNDARY_VELOCITIES}


def _out_of_range(name, value, allowed):
    return ValueError(f"parameter {name!r} = {value!r} is out of range: allowed {allowed}")


def _validate(obj, checked=()):
    """Check every field of the dataclass `obj` (but those `checked` already): its type (a bool is
    not a number), finiteness, its `BOUNDS` or `CHOICES`; raise ValueError naming the parameter and
    the allowed range."""
    for f in fields(obj):
        name, value, typ = f.name, getattr(obj, f.name), f.type
        if name in checked:
            continue
        if name in CHOICES:
            if value not in CHOICES[name]:
                raise ValueError(f"parameter {name!r} = {value!r} is not allowed: choose one of "
                                 f"{', '.join(CHOICES[name])}")
            continue
        number = numbers.Integral if typ in ("int", int) else numbers.Real
        if isinstance(value, bool) or not isinstance(value, number):
            kind = "an integer" if number is numbers.Integral else "a number"
            raise ValueError(f"parameter {name!r}: {value!r} is not {kind}")
        b = BOUNDS[name]
        if not (math.isfinite(value) and b.holds(value)):
            raise _out_of_range(name, value, f"{b.text(name)} ({b.what})")


def _coerce(cls, name, value):
    """Convert a string/number to the declared type of field `name` of `cls`, or raise naming it."""
    typ = {f.name: f.type for f in fields(cls)}[name]
    if typ in ("str", str):
        return str(value)
    if isinstance(value, bool):
        raise ValueError(f"parameter {name!r}: {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name!r}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"parameter {name!r} = {value!r} is not finite: allowed {BOUNDS[name].text(name)}")
    if typ in ("int", int):
        if v != int(v):
            raise ValueError(f"parameter {name!r}: {value!r} is not an integer")
        return int(value) if isinstance(value, int) else int(v)
    return v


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
        _validate(self)


@dataclass(frozen=True)
class Initial:
    """The initial state (D5): the perturbation's amplitude epsilon, generator seed and number of
    Fourier modes; and front_width w, the width of the polarized scene's actin front at x = 0
    (ρa(0) = (1 + p)(1 + tanh(x/w))/2; w = 0 is the paper's jump, which no mesh resolves:
    `fvcell.scenes.front`)."""

    epsilon: float = 0.01
    seed: int = 1
    modes: int = 32
    front_width: float = 0.02

    def __post_init__(self):
        _validate(self)


@dataclass(frozen=True)
class Numerics:
    """Time stepping, mesh size and output cadences.

    Step control (default: error-controlled steps, the best accuracy per second measured on both
    paper scenes, docs/performance.md): rtol > 0 lets `fvcell.control` choose each step from a
    local error estimate, relative tolerance rtol and absolute atol, steps at most dt_max, the first
    step at most dt. rtol = 0 takes the fixed step dt; the paper's own stepping is rtol = 0 with
    scheme sbdf2 (`PAPER_STEPPING`). output_dt > 0 writes fields at t = k·output_dt instead of every
    output_every steps (with a fixed step it must be a whole number of steps).

    scheme: the time scheme (`fvcell.schemes`): sbdf2 (the paper's 2-SBDF, eq 3.38), sbdf2-stiff,
    sbdf2-newton (default: the actin kinetics' feedback linearised, stable at the
    steps the controller takes).

    extrapolation: how the explicit parts reach the new step. "lagged" (the paper's): the mesh moves
    with the level-n velocity, x^{n+1} = xⁿ + τ vⁿ (eq 3.42), and the myosin diffusivity is frozen at
    ρaⁿ (eq 3.38a); both are first order in τ. "linear": both extrapolated from levels n and n−1, the
    motion by the variable-step Adams–Bashforth 2, x^{n+1} = xⁿ + τ ((1 + ω/2) vⁿ − (ω/2) vⁿ⁻¹), and
    Γm = Γmⁿ (Γmⁿ/Γmⁿ⁻¹)^ω (linear in log Γm, so it stays positive), which makes the whole step
    second order. "auto" (default): "lagged" with a fixed step, "linear" with rtol > 0 (a controller
    needs one order for all parts); `explicit_order` says which one a run uses.

    boundary_velocity: how the boundary vertices, which the area follows, get their velocity from
    the cell-centred β: "quadratic" (default: a weighted least-squares quadratic through two cell
    rings, `fvcell.boundary_rows`; 2.5–10 times smaller area errors than the plane on the uniform
    scene, and on the polarized one over t ≤ 2, but not at T = 4 from 10k cells on,
    docs/validation.md) or "plane" (P's one-sided weighted least-squares plane, as every interior
    vertex; the default before issue 33).
    """

    dt: float = 1e-3
    t_end: float = 4.0
    cells: int = 5000
    scheme: str = "sbdf2-newton"
    output_every: int = 100
    checkpoint_every: int = 200
    rtol: float = 1e-3
    atol: float = 0.0
    dt_max: float = 2e-2
    output_dt: float = 0.0
    extrapolation: str = "auto"
    boundary_velocity: str = "quadratic"

    def __post_init__(self):
        lo, hi = RTOL_RANGE
        if isinstance(self.rtol, bool) or not isinstance(self.rtol, numbers.Real):
            raise ValueError(f"parameter 'rtol': {self.rtol!r} is not a number")
        if not (self.rtol == 0 or lo <= self.rtol <= hi):   # (nan fails both)
            raise _out_of_range("rtol", self.rtol, f"rtol = 0 (fixed step dt) or {lo:g} <= rtol <= {hi:g} "
                                "(relative tolerance of error-controlled steps)")
        _validate(self, checked=("rtol",))
        if self.t_end < self.dt:
            raise _out_of_range("t_end", self.t_end, f"t_end >= dt = {self.dt!r}")
        if self.output_dt and self.t_end / self.output_dt > MAX_FRAMES:
            raise _out_of_range("output_dt", self.output_dt, f"output_dt = 0 or output_dt >= t_end / {MAX_FRAMES:g} = "
                                f"{self.t_end / MAX_FRAMES:g} (at most {MAX_FRAMES:g} field outputs)")
        if self.output_dt > self.t_end:
            raise _out_of_range("output_dt", self.output_dt, f"output_dt <= t_end = {self.t_end!r} (0: every "
                                "output_every steps)")
        if self.rtol == 0:
            if self.t_end / self.dt > MAX_FIXED_STEPS:
                raise _out_of_range("t_end", self.t_end, f"t_end / dt <= {MAX_FIXED_STEPS:g} fixed steps (dt = "
                                    f"{self.dt!r}); take error-controlled steps (rtol > 0) or a larger dt")
            if not self._whole(self.t_end):
                raise ValueError(f"parameter 't_end' = {self.t_end!r} is not a whole number of steps of dt = "
                                 f"{self.dt!r}: allowed t_end = k * dt")
            if self.output_dt and (not self._whole(self.output_dt) or round(self.output_dt / self.dt) < 1):
                raise ValueError(f"parameter 'output_dt' = {self.output_dt!r} is not a whole number of steps of "
                                 f"dt = {self.dt!r}: allowed output_dt = k * dt, k >= 1 (or rtol > 0)")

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
    def stepping(self) -> str:
        """One line on the stepping this run takes (run.json, the progress line).

        >>> Numerics().stepping
        'error-controlled steps: rtol 0.001, atol 0, dt_max 0.02, first step <= 0.001, scheme sbdf2-newton, extrapolation linear'
        >>> Numerics(**PAPER_STEPPING).stepping
        'fixed steps: dt 0.001 (4000 steps), scheme sbdf2, extrapolation lagged'
        """
        if self.adaptive:
            return (f"error-controlled steps: rtol {self.rtol:g}, atol {self.atol:g}, dt_max {self.dt_max:g}, "
                    f"first step <= {self.dt:g}, scheme {self.scheme}, extrapolation {self.explicit_order}")
        return f"fixed steps: dt {self.dt:g} ({self.steps} steps), scheme {self.scheme}, extrapolation {self.explicit_order}"

    @property
    def steps(self) -> int:
        """Number of fixed steps, round(T/τ); T must be a whole number of steps to within 1e-9.
        An adaptive run has no step count before it runs (ValueError)."""
        if self.adaptive:
            raise ValueError("an adaptive run (rtol > 0) has no step count before it runs")
        return round(self.t_end / self.dt)


_GROUPS = {"model": Model, "initial": Initial, "numerics": Numerics}


def parse_assignments(items, option="--set") -> dict:
    """{NAME: VALUE} from command-line items "NAME=VALUE" (values stay strings: `with_overrides`
    converts and checks them); ValueError for an item without "=" or a name given twice.

    >>> parse_assignments(["rho_tot=16", "load = paper-weak-form"])
    {'rho_tot': '16', 'load': 'paper-weak-form'}
    >>> parse_assignments(["dt=1e-3", "dt=2e-3"])
    Traceback (most recent call last):
    ...
    ValueError: --set dt=1e-3 and --set dt=2e-3: the parameter 'dt' is given twice; give it once
    """
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{option} expects NAME=VALUE, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if k in out:
            raise ValueError(f"{option} {k}={out[k]} and {option} {k}={v}: the parameter {k!r} is given twice; "
                             f"give it once")
        out[k] = v
    return out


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
