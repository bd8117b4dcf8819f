"""The time stepper: owns the time levels and the history the multistep scheme needs (section 3.3).

One step, data travelling one way: level n (mesh xⁿ, ρaⁿ, ρmⁿ) → flow βⁿ on the mesh at tⁿ (force
balance, or a prescribed velocity) → vertex velocities → x^{n+1} = xⁿ + τ vⁿ (eq 3.42; or the
Adams–Bashforth 2 move with extrapolation "linear") → geometry of
the new mesh (computed once, reused by the next step's flow) → myosin and actin on the new mesh
(BE for the first step, then the chosen scheme, eqs 3.38–3.40).

Nothing else keeps old values. The flow is a callable `flow(level) -> Flow`; the stepper does not
know whether it is a force balance or a prescribed field (a flow with an `attach(mesh)` method is
given the stepper's mesh, to write its equation on).

FiPy carries the step: the stepper owns one `FVMesh` (`mesh`), moved once a step to the new level's
geometry (`FVMesh.set_geometry`, from the one `geometry()` call of the step), and the transport
equations (`fvcell.transport.Transport`), written once and solved by `eq.solve` each step.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import transport
from .fvmesh import FVMesh
from .geometry import Geometry, Topology, geometry
from .kinetics import myosin_diffusivity
from .motion import advance, check_mesh, vertex_velocity
from .schemes import SCHEMES, first_step
from .solvers import TRANSPORT_RTOL


@dataclass(frozen=True)
class Level:
    """One time level: step number n, time tⁿ, vertices xⁿ (Nv, 2), geometry, ρaⁿ, ρmⁿ per cell;
    quality: the smallest shape quality of its cells when the step's mesh check computed it (None:
    not computed, `simulation.row` computes it)."""

    n: int
    t: float
    points: np.ndarray
    geom: Geometry
    rho_a: np.ndarray
    rho_m: np.ndarray
    quality: float | None = None


@dataclass(frozen=True)
class Flow:
    """The flow at one level: cell velocities β (Nc, 2) and/or vertex velocities (Nv, 2), plus the
    load diagnostics of the force balance (zero for a prescribed flow)."""

    beta: np.ndarray | None = None
    vertex: np.ndarray | None = None
    net_force: tuple = (0.0, 0.0)
    net_torque: float = 0.0


class StepFailure(RuntimeError):
    """A step failed; the message names the step and time. `level` is the last good level."""

    def __init__(self, message, level):
        super().__init__(message)
        self.level = level


@dataclass(frozen=True)
class History:
    """What the two-level schemes keep of level n−1 for the step from n: the masses V ρa, V ρm and
    the actin history Q (`Scheme.history`), and, for variable steps and the error estimate, the
    cell volumes V, the vertex velocities v and the step τ_{n−1} that led from level n−1 to n
    (None in a checkpoint written before they were kept: then only fixed lagged steps continue)."""

    va: np.ndarray
    vm: np.ndarray
    q: np.ndarray
    volumes: np.ndarray | None = None
    vertex: np.ndarray | None = None
    dt: float | None = None


@dataclass(frozen=True)
class Trial:
    """A computed but not yet accepted step: the candidate `level`, the `history` it leaves (level n),
    its step `dt` and, when the step had a history, `change`: {part: (estimate, value, weight)} of
    the local error estimate (`Stepper.attempt`), arrays per cell or vertex, for the controller."""

    level: Level
    history: History
    dt: float
    change: dict | None = None


@dataclass
class Stepper:
    """Advance the state by `step()`; `level` is the current level, `flow_now()` its flow (cached).

    model: fvcell.parameters.Model; scheme: a name in fvcell.schemes.SCHEMES (the first step is
    always BE, eq 3.39–3.40; later steps take the step ratio ω into the coefficients,
    `Scheme.at`); dt: the fixed step of `step()`; extrapolation: "lagged" (eqs 3.38a, 3.42) or
    "linear" (`fvcell.parameters.Numerics`); mesh: the FVMesh at the current level (built from
    `level` if None); transport: the FiPy equations of both species on it (written at construction),
    solved to relative residual `transport_tolerance` (`solvers.solve_tolerances`).

    `step(dt)` = `accept(attempt(dt))`; a step controller (`fvcell.adaptive`) calls `attempt`, reads
    the trial's error estimate, then `accept`s it or `reject()`s it and tries a smaller step.

    Checks after every step (a failure raises StepFailure naming the step and time): non-finite
    values, ρ < −negative_tolerance, inverted or badly shaped cells (quality < min_quality), and a
    period-2 oscillation of the actin mass M = Σ Vᵢρaᵢ, the signature of 2-SBDF beyond its
    stability limit (model notes D7; it can stay positive and finite, so the other checks miss
    it): the amplitude pₙ = |Mₙ − 3Mₙ₋₁ + 3Mₙ₋₂ − Mₙ₋₃| / (8|Mₙ|) at equal steps (exactly a for a
    component a(−1)ⁿ, τ³|M‴|/8 for a smooth curve; `_check_period2` for variable steps) above `period2_bound` at each of the last
    `period2_steps` + 1 steps and not smaller than `period2_steps` steps ago. A decaying
    transient, however large, passes (the stiff start does give pₙ > 1 at step 3). The bound
    and window were chosen on the stability-map trials (500 cells, T = 1): every trial the map
    calls stable passes, and the runs that end in a sustained oscillation stop by step 25.
    """

    topo: Topology
    level: Level
    model: object
    dt: float
    flow: object
    scheme: str = "sbdf2"
    mesh: FVMesh | None = None
    transport: transport.Transport | None = None
    negative_tolerance: float = 1e-8
    min_quality: float = 0.05
    period2_bound: float = 1e-2
    period2_steps: int = 20
    extrapolation: str = "lagged"
    transport_tolerance: float = TRANSPORT_RTOL
    timings: dict = field(default_factory=dict)
    _flow_cache: Flow | None = None
    _history: History | None = None  # level n−1
    # The period-2 check's memory: the last 4 actin masses and the last period2_steps + 1 amplitudes
    # (not checkpointed: after a restore the check re-arms within period2_steps + 4 steps).
    _masses: deque = field(default_factory=lambda: deque(maxlen=4))
    _period2: deque | None = None

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme = {self.scheme!r}: choose one of {', '.join(SCHEMES)}")
        if self.extrapolation not in ("lagged", "linear"):
            raise ValueError(f"extrapolation = {self.extrapolation!r}: choose one of lagged, linear")
        if self.level is None:  # a stepper without a state (unit tests of its checks): no mesh, no equations
            return
        if self.mesh is None:
            self.mesh = FVMesh(self.level.points, self.topo.triangles, topo=self.topo)
        if self.mesh.geom is not self.level.geom:
            self.mesh.set_geometry(self.level.points, self.level.geom)
        if self.transport is None:
            self.transport = transport.Transport(self.mesh, self.model, SCHEMES[self.scheme].implicit,
                                                 rtol=self.transport_tolerance)
        if hasattr(self.flow, "attach"):
            self.flow.attach(self.mesh)

    @classmethod
    def start(cls, topo, points, rho_a, rho_m, model, dt, flow, **kw) -> "Stepper":
        mesh = FVMesh(points, topo.triangles, topo=topo)  # computes the level's geometry once
        level = Level(0, 0.0, np.asarray(points, float), mesh.geom, np.asarray(rho_a, float), np.asarray(rho_m, float))
        return cls(topo=topo, level=level, model=model, dt=dt, flow=flow, mesh=mesh, **kw)

    def _tick(self, key, t0):
        now = time.perf_counter()
        self.timings[key] = self.timings.get(key, 0.0) + now - t0
        return now

    def flow_now(self) -> Flow:
        if self._flow_cache is None:
            t0 = time.perf_counter()
            f = self.flow(self.level)
            t0 = self._tick("force_balance", t0)
            if f.vertex is None:
                f = Flow(f.beta, vertex_velocity(self.level.geom, f.beta), f.net_force, f.net_torque)
                self._tick("interpolation", t0)
            self._flow_cache = f
        return self._flow_cache

    def step(self, dt: float | None = None) -> Level:
        """Take one step of `dt` (default the fixed step: tⁿ⁺¹ = (n+1) τ) and accept it."""
        return self.accept(self.attempt(dt))

    def attempt(self, dt: float | None = None, t_new: float | None = None) -> Trial:
        """Compute the step from the current level without accepting it: the step `dt`, or the one
        that ends at `t_new` (exactly), or the fixed step. The mesh is left at the candidate's
        geometry; `accept(trial)` makes it the current level, `reject()` moves the mesh back.

        Local error estimate (`Trial.change`, from the second step on): the new level against the
        linear extrapolation of levels n−1 and n to tⁿ⁺¹, per cell mass for ρa and ρm
        (Vρ)ⁿ⁺¹ − [(1 + ω)(Vρ)ⁿ − ω (Vρ)ⁿ⁻¹], and for the vertices the difference of the Euler
        and the Adams–Bashforth 2 moves, τ (ω/2)(vⁿ − vⁿ⁻¹) (`fvcell.adaptive.Controller.error`
        weighs them). Each is τ (τ + τ_{n−1}) y''/2 + O(τ³): an error per unit step of the second-order step
        (and the error of the Euler move), so a controller that keeps it at rtol gets a global
        error proportional to rtol for `extrapolation` = "linear"."""
        lev, m = self.level, self.model
        if t_new is not None:
            dt, t1 = t_new - lev.t, t_new
        elif dt is None:
            dt, t1 = self.dt, (lev.n + 1) * self.dt
        else:
            t1 = lev.t + dt
        if not dt > 0:
            raise ValueError(f"step dt = {dt!r}: allowed dt > 0")
        n1 = lev.n + 1
        where = f" at step {n1}, t = {t1:.6g}"
        h = self._history
        omega = dt / h.dt if h is not None and h.dt is not None else 1.0
        linear = self.extrapolation == "linear"
        try:
            vel = self.flow_now().vertex
            if not np.all(np.isfinite(vel)):
                raise FloatingPointError(f"non-finite velocity at step {lev.n}, t = {lev.t:.6g}")
            t0 = time.perf_counter()
            move = vel
            if linear and h is not None:
                if h.vertex is None:
                    raise ValueError("extrapolation 'linear' needs the previous level's velocities, which this "
                                     "checkpoint does not hold")
                move = (1 + omega / 2) * vel - (omega / 2) * h.vertex   # Adams–Bashforth 2
            pts = advance(lev.points, move, dt)
            quality = check_mesh(pts, self.topo.triangles, min_quality=self.min_quality, where=where,
                                 old_points=lev.points, dt=dt)
            g = geometry(self.topo, pts)
            self.mesh.set_geometry(pts, g)  # FiPy's mesh is at the new level from here on
            t0 = self._tick("geometry", t0)
            scheme = first_step(self.scheme) if h is None else SCHEMES[self.scheme].at(omega)
            V = lev.geom.volumes
            Ra = scheme.history(V, lev.rho_a, m)  # what the scheme keeps of the actin reaction (V R for sbdf2)
            va, vm, q = (None, None, None) if h is None else (h.va, h.vm, h.q)
            gam = myosin_diffusivity(lev.rho_a, m)
            if linear and h is not None:   # Γm extrapolated to tⁿ⁺¹, linear in log Γm
                gam = gam * (gam / myosin_diffusivity(h.va / h.volumes, m)) ** omega
            gam_m = transport.face_average(self.topo, gam)
            rho_m = self.transport.myosin_step(scheme, dt, (V * lev.rho_m, vm), gam_m)
            rho_a = self.transport.actin_step(scheme, dt, (V * lev.rho_a, va), (Ra, q))
            self._tick("transport", t0)
            for name, rho in (("rho_a", rho_a), ("rho_m", rho_m)):
                if not np.all(np.isfinite(rho)):
                    raise FloatingPointError(f"{name} is not finite{where}")
                lo = float(rho.min())
                if lo < -self.negative_tolerance:
                    raise FloatingPointError(
                        f"{name} = {lo:.3g} below -{self.negative_tolerance:g} in cell {int(rho.argmin())}{where}")
        except (RuntimeError, FloatingPointError, np.linalg.LinAlgError) as err:
            self.reject()
            msg = str(err) if "step" in str(err) else f"{err}{where}"
            raise StepFailure(msg, lev) from err
        change = None
        if h is not None and h.dt is not None:
            change = self._estimate(lev, h, omega, dt, g, pts, rho_a, rho_m, vel)
        new = Level(n1, t1, pts, g, rho_a, rho_m, quality)
        return Trial(new, History(V * lev.rho_a, V * lev.rho_m, Ra, V, vel, dt), dt, change)

    @staticmethod
    def _estimate(lev, h, omega, dt, g, pts, rho_a, rho_m, vel) -> dict:
        """{part: (estimate, value, weight)} of `attempt`'s local error estimate, per cell (ρa, ρm;
        weights V/|Ω|) and per vertex (x: |Δx| against the RMS radius, equal weights)."""
        V1 = g.volumes
        w = V1 / V1.sum()
        out = {}
        for name, new, now, old in (("rho_a", rho_a, lev.rho_a, h.va), ("rho_m", rho_m, lev.rho_m, h.vm)):
            pred = (1 + omega) * lev.geom.volumes * now - omega * old
            out[name] = ((V1 * new - pred) / V1, new, w)
        dx = (dt * omega / 2) * (vel - h.vertex)
        radius = np.sqrt(np.mean(np.sum(pts * pts, 1)))
        out["x"] = (np.hypot(dx[:, 0], dx[:, 1]), np.full(len(pts), radius), np.full(len(pts), 1.0 / len(pts)))
        return out

    def accept(self, trial: Trial) -> Level:
        """Make the trial the current level (its mesh geometry is the FiPy mesh's already)."""
        lev = trial.level
        try:
            self._check_period2(float(lev.geom.volumes @ lev.rho_a), f" at step {lev.n}, t = {lev.t:.6g}", lev.t)
        except FloatingPointError as err:
            self.reject()
            raise StepFailure(str(err), self.level) from err
        if self.mesh.geom is not lev.geom:
            self.mesh.set_geometry(lev.points, lev.geom)
        self._history = trial.history
        self.level = lev
        self._flow_cache = None
        return lev

    def reject(self):
        """Forget an attempted step: the mesh back at the current level."""
        lev = self.level
        if self.mesh.geom is not lev.geom:
            self.mesh.set_geometry(lev.points, lev.geom)

    def _check_period2(self, mass, where, t=None):
        """Record the actin mass of the new level (at time t; default: equal steps); raise if a
        period-2 oscillation persists. The amplitude is the residual of the mass against the
        quadratic through the previous three, divided by 1 + Σ|ℓ| (ℓ: that quadratic's Lagrange
        weights at the new time), which is exactly a for a component a(−1)ⁿ at any steps and
        |M − 3M₁ + 3M₂ − M₃|/8 for equal steps."""
        if self._period2 is None:
            self._period2 = deque(maxlen=self.period2_steps + 1)
        ms = self._masses
        ms.append((len(ms) if t is None else t, mass))
        if len(ms) < 4:
            return
        if t is None:
            weights = (1.0, -3.0, 3.0)  # ℓ at equal steps, for Mₙ₋₃, Mₙ₋₂, Mₙ₋₁
        else:
            ts = [p[0] for p in ms]
            weights = tuple(np.prod([(ts[3] - ts[k]) / (ts[j] - ts[k]) for k in range(3) if k != j]) for j in range(3))
        resid = ms[3][1] - sum(wj * ms[j][1] for j, wj in enumerate(weights))
        scale = (1 + sum(abs(wj) for wj in weights)) * abs(ms[3][1])   # zero only for an actin-free state
        p = abs(resid) / scale if scale > 0 else 0.0
        amp = self._period2
        amp.append(p)
        if len(amp) == amp.maxlen and min(amp) > self.period2_bound and amp[-1] >= amp[0]:
            raise FloatingPointError(
                f"period-2 oscillation of the actin mass: amplitude {p:.2g} of the mass, above "
                f"{self.period2_bound:g} for the last {len(amp)} steps and not decaying{where}. The time step "
                f"{self.dt:g} is beyond the stability limit of scheme {self.scheme!r} (model notes D7): use a "
                f"smaller --dt or --scheme sbdf2-stiff")

    def history_state(self) -> dict:
        """Everything needed to continue exactly: step n, time tⁿ, vertices, ρaⁿ, ρmⁿ, the n−1
        history (V ρa, V ρm, Q, V, v at n−1 and the step τ_{n−1}; absent before the first step) and
        the flow at level n when it has been computed (so a resumed run takes the same step)."""
        lev, h = self.level, self._history
        state = {"n": np.array(lev.n), "t": np.array(lev.t), "points": lev.points, "rho_a": lev.rho_a,
                 "rho_m": lev.rho_m}
        if h is not None:
            state.update(prev_va=h.va, prev_vm=h.vm, prev_vra=h.q)
            if h.dt is not None:
                state.update(prev_volumes=h.volumes, prev_vertex=h.vertex, prev_dt=np.array(h.dt))
        f = self._flow_cache
        if f is not None:
            state.update(flow_vertex=f.vertex, flow_force=np.asarray(f.net_force, float), flow_torque=np.array(f.net_torque))
            if f.beta is not None:
                state["flow_beta"] = f.beta
        return state

    @classmethod
    def restore(cls, topo, state: dict, model, dt, flow, **kw) -> "Stepper":
        """A stepper that continues from `history_state()` output (the inverse of it)."""
        n = int(state["n"])
        pts = np.asarray(state["points"], float)
        mesh = FVMesh(pts, topo.triangles, topo=topo)
        t = float(state["t"]) if "t" in state else n * dt
        level = Level(n, t, pts, mesh.geom, np.asarray(state["rho_a"], float), np.asarray(state["rho_m"], float))
        st = cls(topo=topo, level=level, model=model, dt=dt, flow=flow, mesh=mesh, **kw)
        if "prev_va" in state:
            extra = {}
            if "prev_dt" in state:
                extra = dict(volumes=np.asarray(state["prev_volumes"], float),
                             vertex=np.asarray(state["prev_vertex"], float), dt=float(state["prev_dt"]))
            st._history = History(np.asarray(state["prev_va"], float), np.asarray(state["prev_vm"], float),
                                  np.asarray(state["prev_vra"], float), **extra)
        if "flow_vertex" in state:
            st._flow_cache = Flow(np.asarray(state["flow_beta"], float) if "flow_beta" in state else None,
                                  np.asarray(state["flow_vertex"], float), tuple(np.asarray(state["flow_force"], float)),
                                  float(state["flow_torque"]))
        return st
