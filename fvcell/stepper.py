"""The time stepper: owns the time levels and the history the multistep scheme needs (section 3.3).

One step, data travelling one way: level n (mesh xⁿ, ρaⁿ, ρmⁿ) → flow βⁿ on the mesh at tⁿ (force
balance, or a prescribed velocity) → vertex velocities → x^{n+1} = xⁿ + τ vⁿ (eq 3.42) → geometry of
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


@dataclass(frozen=True)
class Level:
    """One time level: step number n, time tⁿ, vertices xⁿ (Nv, 2), geometry, ρaⁿ, ρmⁿ per cell."""

    n: int
    t: float
    points: np.ndarray
    geom: Geometry
    rho_a: np.ndarray
    rho_m: np.ndarray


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


@dataclass
class Stepper:
    """Advance the state by `step()`; `level` is the current level, `flow_now()` its flow (cached).

    model: fvcell.parameters.Model; scheme: a name in fvcell.schemes.SCHEMES (the first step is
    always BE, eq 3.39–3.40); mesh: the FVMesh at the current level (built from `level` if None);
    transport: the FiPy equations of both species on it (written at construction).

    Checks after every step (a failure raises StepFailure naming the step and time): non-finite
    values, ρ < −negative_tolerance, inverted or badly shaped cells (quality < min_quality), and a
    period-2 oscillation of the actin mass M = Σ Vᵢρaᵢ, the signature of 2-SBDF beyond its
    stability limit (model notes D7; it can stay positive and finite, so the other checks miss
    it): the amplitude pₙ = |Mₙ − 3Mₙ₋₁ + 3Mₙ₋₂ − Mₙ₋₃| / (8|Mₙ|) (exactly a for a component
    a(−1)ⁿ, τ³|M‴|/8 for a smooth curve) above `period2_bound` at each of the last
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
    timings: dict = field(default_factory=dict)
    _flow_cache: Flow | None = None
    _history: tuple | None = None  # (Vρa, Vρm, VRa) at level n−1
    # The period-2 check's memory: the last 4 actin masses and the last period2_steps + 1 amplitudes
    # (not checkpointed: after a restore the check re-arms within period2_steps + 4 steps).
    _masses: deque = field(default_factory=lambda: deque(maxlen=4))
    _period2: deque | None = None

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme = {self.scheme!r}: choose one of {', '.join(SCHEMES)}")
        if self.level is None:  # a stepper without a state (unit tests of its checks): no mesh, no equations
            return
        if self.mesh is None:
            self.mesh = FVMesh(self.level.points, self.topo.triangles, topo=self.topo)
        if self.mesh.geom is not self.level.geom:
            self.mesh.set_geometry(self.level.points, self.level.geom)
        if self.transport is None:
            self.transport = transport.Transport(self.mesh, self.model, SCHEMES[self.scheme].implicit)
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

    def step(self) -> Level:
        lev, m, dt = self.level, self.model, self.dt
        n1, t1 = lev.n + 1, (lev.n + 1) * dt
        where = f" at step {n1}, t = {t1:.6g}"
        try:
            vel = self.flow_now().vertex
            if not np.all(np.isfinite(vel)):
                raise FloatingPointError(f"non-finite velocity at step {lev.n}, t = {lev.t:.6g}")
            t0 = time.perf_counter()
            pts = advance(lev.points, vel, dt)
            check_mesh(pts, self.topo.triangles, min_quality=self.min_quality, where=where, old_points=lev.points, dt=dt)
            g = geometry(self.topo, pts)
            self.mesh.set_geometry(pts, g)  # FiPy's mesh is at the new level from here on
            t0 = self._tick("geometry", t0)
            scheme = first_step(self.scheme) if self._history is None else SCHEMES[self.scheme]
            V = lev.geom.volumes
            Ra = scheme.history(V, lev.rho_a, m)  # what the scheme keeps of the actin reaction (V R for sbdf2)
            hist = self._history or (None, None, None)
            gam_m = transport.face_average(self.topo, myosin_diffusivity(lev.rho_a, m))
            rho_m = self.transport.myosin_step(scheme, dt, (V * lev.rho_m, hist[1]), gam_m)
            rho_a = self.transport.actin_step(scheme, dt, (V * lev.rho_a, hist[0]), (Ra, hist[2]))
            self._tick("transport", t0)
            for name, rho in (("rho_a", rho_a), ("rho_m", rho_m)):
                if not np.all(np.isfinite(rho)):
                    raise FloatingPointError(f"{name} is not finite{where}")
                lo = float(rho.min())
                if lo < -self.negative_tolerance:
                    raise FloatingPointError(
                        f"{name} = {lo:.3g} below -{self.negative_tolerance:g} in cell {int(rho.argmin())}{where}")
            self._check_period2(float(g.volumes @ rho_a), where)
        except (RuntimeError, FloatingPointError, np.linalg.LinAlgError) as err:
            if self.mesh.geom is not lev.geom:  # back to the last good level
                self.mesh.set_geometry(lev.points, lev.geom)
            msg = str(err) if "step" in str(err) else f"{err}{where}"
            raise StepFailure(msg, lev) from err
        self._history = (V * lev.rho_a, V * lev.rho_m, Ra)
        self.level = Level(n1, t1, pts, g, rho_a, rho_m)
        self._flow_cache = None
        return self.level

    def _check_period2(self, mass, where):
        """Record the actin mass of the new level; raise if a period-2 oscillation persists."""
        if self._period2 is None:
            self._period2 = deque(maxlen=self.period2_steps + 1)
        ms = self._masses
        ms.append(mass)
        if len(ms) < 4:
            return
        scale = 8 * abs(ms[3])   # zero only for an actin-free state, which cannot oscillate
        p = abs(ms[3] - 3 * ms[2] + 3 * ms[1] - ms[0]) / scale if scale > 0 else 0.0
        amp = self._period2
        amp.append(p)
        if len(amp) == amp.maxlen and min(amp) > self.period2_bound and amp[-1] >= amp[0]:
            raise FloatingPointError(
                f"period-2 oscillation of the actin mass: amplitude {p:.2g} of the mass, above "
                f"{self.period2_bound:g} for the last {len(amp)} steps and not decaying{where}. The time step "
                f"{self.dt:g} is beyond the stability limit of scheme {self.scheme!r} (model notes D7): use a "
                f"smaller --dt or --scheme sbdf2-stiff")

    def history_state(self) -> dict:
        """Everything needed to continue exactly: step n, vertices, ρaⁿ, ρmⁿ and the n−1 history
        (V ρa, V ρm, V Ra at n−1; absent before the first step)."""
        lev, h = self.level, self._history
        state = {"n": np.array(lev.n), "points": lev.points, "rho_a": lev.rho_a, "rho_m": lev.rho_m}
        if h is not None:
            state.update(prev_va=h[0], prev_vm=h[1], prev_vra=h[2])
        return state

    @classmethod
    def restore(cls, topo, state: dict, model, dt, flow, **kw) -> "Stepper":
        """A stepper that continues from `history_state()` output (the inverse of it)."""
        n = int(state["n"])
        pts = np.asarray(state["points"], float)
        mesh = FVMesh(pts, topo.triangles, topo=topo)
        level = Level(n, n * dt, pts, mesh.geom, np.asarray(state["rho_a"], float), np.asarray(state["rho_m"], float))
        st = cls(topo=topo, level=level, model=model, dt=dt, flow=flow, mesh=mesh, **kw)
        if "prev_va" in state:
            st._history = (np.asarray(state["prev_va"]), np.asarray(state["prev_vm"]), np.asarray(state["prev_vra"]))
        return st
