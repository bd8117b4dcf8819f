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
from dataclasses import dataclass, field

import numpy as np

from . import checks, transport
from .fvmesh import FVMesh
from .geometry import Geometry, Topology, geometry
from .kinetics import myosin_diffusivity
from .motion import advance, vertex_velocity
from .schemes import SCHEMES, first_step
from .solvers import TRANSPORT_RTOL, SolveError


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
    """A step failed; the message names the check, the step and the time. `level` is the last good
    level, `check` the name of the check that failed (`fvcell.checks`; None: not a check's);
    `retry`: whether a smaller step can pass it (not for a failure of level n's own flow)."""

    def __init__(self, message, level, check=None, retry=True):
        super().__init__(message)
        self.level, self.check, self.retry = level, check, retry


@dataclass(frozen=True)
class History:
    """What the two-level schemes keep of level n−1 for the step from n: the masses V ρa, V ρm and
    the actin history Q (`Scheme.history`), and, for variable steps and the error estimate, the
    cell volumes V, the vertex velocities v and the step τ_{n−1} that led from level n−1 to n."""

    va: np.ndarray
    vm: np.ndarray
    q: np.ndarray
    volumes: np.ndarray
    vertex: np.ndarray
    dt: float


@dataclass(frozen=True)
class Trial:
    """A computed but not yet accepted step: the candidate `level`, the `history` it leaves (level
    n) and its step `dt` (a controller estimates its error: `fvcell.control.local_error`)."""

    level: Level
    history: History
    dt: float


@dataclass
class Stepper:
    """Advance the state by `step()`; `level` is the current level, `flow_now()` its flow (cached).

    model: fvcell.parameters.Model; scheme: a name in fvcell.schemes.SCHEMES (the first step is
    always BE, eq 3.39–3.40; later steps take the step ratio ω into the coefficients,
    `Scheme.at`); dt: the fixed step of `step()`; extrapolation: "lagged" (eqs 3.38a, 3.42) or
    "linear" (`fvcell.parameters.Numerics`); mesh: the FVMesh at the current level (built from
    `level` if None); transport: the FiPy equations of both species on it (written at construction),
    solved to relative residual `transport_tolerance` (`solvers.solve_tolerances`).

    `step(dt)` = `accept(attempt(dt))`; a step controller (`fvcell.control`) calls `attempt`,
    estimates the trial's error, then `accept`s it or `reject()`s it and tries a smaller step.
    `history` is level n−1 (None before the first step); `flow_cache` the flow of level n once
    computed (both set by a checkpoint's restore, `fvcell.checkpoint`); `reset_solvers()` drops what
    the flow's solver keeps across steps.

    Checks after every step (`fvcell.checks`; a failure raises StepFailure naming the check, the
    cell, by how much, the step and the time): finite, motion, shape (quality below `min_quality`),
    positivity (ρ below −`negative_tolerance`) and period-2 (`period2`, a `checks.Period2`).
    """

    topo: Topology
    level: Level
    model: object
    dt: float
    flow: object
    scheme: str = "sbdf2"
    mesh: FVMesh | None = None
    transport: transport.Transport | None = None
    negative_tolerance: float = checks.NEGATIVE_TOLERANCE
    min_quality: float = checks.MIN_QUALITY
    period2: checks.Period2 = field(default_factory=checks.Period2)
    extrapolation: str = "lagged"
    transport_tolerance: float = TRANSPORT_RTOL
    timings: dict = field(default_factory=dict)
    flow_cache: Flow | None = None
    history: History | None = None  # level n−1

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
        """The flow of the current level (computed once). Its failures (the force balance's check,
        a non-finite velocity) raise StepFailure with retry=False: they do not depend on the step."""
        if self.flow_cache is None:
            lev = self.level
            t0 = time.perf_counter()
            try:
                f = self.flow(lev)
                t0 = self._tick("force_balance", t0)
                if f.vertex is None:
                    f = Flow(f.beta, vertex_velocity(lev.geom, f.beta), f.net_force, f.net_torque)
                    self._tick("interpolation", t0)
                checks.finite("the vertex velocity", f.vertex)
            except (checks.CheckFailed, SolveError) as err:
                if not isinstance(err, checks.CheckFailed):
                    err = checks.CheckFailed("force balance", str(err))
                raise StepFailure(err.at(f" at step {lev.n}, t = {lev.t:.6g}"), lev, err.check, retry=False) from err
            self.flow_cache = f
        return self.flow_cache

    def step(self, dt: float | None = None) -> Level:
        """Take one step of `dt` (default the fixed step: tⁿ⁺¹ = (n+1) τ) and accept it."""
        return self.accept(self.attempt(dt))

    def attempt(self, dt: float | None = None, t_new: float | None = None) -> Trial:
        """Compute the step from the current level without accepting it: the step `dt`, or the one
        that ends at `t_new` (exactly), or the fixed step. The mesh is left at the candidate's
        geometry; `accept(trial)` makes it the current level, `reject()` moves the mesh back.

        """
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
        h = self.history
        omega = dt / h.dt if h is not None else 1.0
        linear = self.extrapolation == "linear"
        vel = self.flow_now().vertex
        try:
            t0 = time.perf_counter()
            move = vel
            if linear and h is not None:
                move = (1 + omega / 2) * vel - (omega / 2) * h.vertex   # Adams–Bashforth 2
            pts = advance(lev.points, move, dt)
            checks.motion(lev.points, pts, self.topo.triangles, dt)
            quality = checks.shape(pts, self.topo.triangles, self.min_quality)
            g = geometry(self.topo, pts)
            self.mesh.set_geometry(pts, g)  # FiPy's mesh is at the new level from here on
            if hasattr(self.flow, "prefetch"):   # the next flow's geometry-only work, beside the transport
                self.flow.prefetch(g)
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
                checks.finite(name, rho)
                checks.positivity(name, rho, self.negative_tolerance)
        except (checks.CheckFailed, SolveError) as err:
            self.reject()
            if not isinstance(err, checks.CheckFailed):
                err = checks.CheckFailed("transport solve", str(err))
            raise StepFailure(err.at(where), lev, err.check) from err
        new = Level(n1, t1, pts, g, rho_a, rho_m, quality)
        return Trial(new, History(V * lev.rho_a, V * lev.rho_m, Ra, V, vel, dt), dt)

    def accept(self, trial: Trial) -> Level:
        """Make the trial the current level (its mesh geometry is the FiPy mesh's already)."""
        lev = trial.level
        try:
            self.period2(float(lev.geom.volumes @ lev.rho_a), lev.t,
                         hint=f": the step {trial.dt:g} is beyond the stability limit of scheme {self.scheme!r} "
                              f"(model decision D7); use a smaller --dt, --scheme sbdf2-stiff or sbdf2-newton, or "
                              f"the default error-controlled steps")
        except checks.CheckFailed as err:
            self.reject()
            raise StepFailure(err.at(f" at step {lev.n}, t = {lev.t:.6g}"), self.level, err.check) from err
        if self.mesh.geom is not lev.geom:
            self.mesh.set_geometry(lev.points, lev.geom)
        self.history = trial.history
        self.level = lev
        self.flow_cache = None
        return lev

    def reject(self):
        """Forget an attempted step: the mesh back at the current level."""
        lev = self.level
        if self.mesh.geom is not lev.geom:
            self.mesh.set_geometry(lev.points, lev.geom)

    def reset_solvers(self):
        """Drop what the solvers keep across steps (the viscous factor and warm start, the
        transport's last solutions), so the steps after a checkpoint are the same whether the run
        goes on or is resumed from it."""
        if hasattr(self.flow, "reset"):
            self.flow.reset()
        if self.transport is not None:
            self.transport.reset()
