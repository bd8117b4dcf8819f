"""A run of the full model: a scene's mesh and initial state, the force-balance flow, the stepper,
and the loop that hands each time level to the observers (section 3.3 of the paper).

>>> r = run("paper-uniform", cells=300, t_end=0.01, dt=1e-3, rtol=0)     # fixed steps of 1e-3
>>> len(r.series["t"]), float(r.series["t"][-1])
(11, 0.01)
>>> bool(abs(r.series["myosin_mass"][-1] / r.series["myosin_mass"][0] - 1) < 1e-12)
True
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import force_balance
from .diagnostics import integrals
from .geometry import Topology
from .mesh import DiskMesh, disk_mesh, shape_quality
from .parameters import Numerics, Parameters
from .scenes import get_scene
from .force_balance import ViscousLU
from .solvers import RTOL, solve_tolerances
from .checks import CheckFailed
from .stepper import Flow, Level, StepFailure, Stepper


RESIDUAL_LIMIT = 1e-8  # relative residual of the force balance beyond which a solve counts as failed


def residual_limit(tolerance: float) -> float:
    """The failure threshold for a viscous solve to relative residual `tolerance`: RESIDUAL_LIMIT, or
    100x the tolerance when that is looser (an adaptive run's tied tolerance, `solvers.solve_tolerances`)."""
    return max(RESIDUAL_LIMIT, 100.0 * tolerance)


class RunError(RuntimeError):
    """A run stopped mid-way; the message says what failed at which step and time. Everything
    written so far stays in the output folder."""


@dataclass(frozen=True)
class Setup:
    """What a run needs before its first step: scene, parameters, mesh, topology, material δ."""

    scene: object
    params: Parameters
    disk: DiskMesh
    topo: Topology
    delta0: np.ndarray


def make_setup(scene: str = "paper-uniform", params: Parameters | None = None, *, mesh=None, smooth_mesh=False,
               **overrides) -> Setup:
    """Validate everything (scene name, parameters, mesh file) and build the mesh; raises before any
    step. `mesh`: a meshio-readable triangle mesh file to use instead of the generated disk; it must
    pass the step's shape check at t = 0 (`checks.check_start`), after `smooth_mesh`
    (`mesh.smooth_interior`) if asked."""
    sc = get_scene(scene)
    params = (params or Parameters()).with_overrides({**sc.overrides, **overrides})
    if smooth_mesh and mesh is None:
        raise ValueError("smooth_mesh without a mesh file: it improves a user's mesh; generated disks need none")
    if mesh is not None:
        from .checks import check_start
        from .mesh import read_mesh, smooth_interior, validate_triangulation

        src = f"mesh file {str(mesh)!r}"
        disk = validate_triangulation(*read_mesh(mesh), source=src)
        if smooth_mesh:
            disk = smooth_interior(disk)
        check_start(disk, source=src, smoothed=smooth_mesh)
    else:
        disk = disk_mesh(params.numerics.cells, l=params.model.l)
    topo = Topology.from_triangles(disk.triangles)
    centres0 = disk.points[disk.triangles].mean(1)
    return Setup(sc, params, disk, topo, force_balance.periphery(centres0, params.model.l))


def setup_from_checkpoint(data: dict, meta: dict, **overrides) -> Setup:
    """The Setup of a checkpointed run (its own mesh, δ and parameters; `overrides` may extend
    numerics such as t_end)."""
    params = meta["params"].with_overrides(overrides)
    disk = DiskMesh(points=data["points0"], triangles=data["triangles"], boundary=data["boundary"],
                    ring=data["ring"], l=params.model.l, seconds=0.0)
    return Setup(get_scene(meta["scene"]), params, disk, Topology.from_triangles(disk.triangles), data["delta0"])


@dataclass
class ForceBalanceFlow:
    """The flow of the paper: β from the force balance on the current mesh and state (eq 3.38c),
    δ the material label (D4) or the current radius; the viscous solve to relative residual
    `tolerance` (`force_balance.ViscousLU`; a solve whose residual exceeds `residual_limit` of it fails).

    `prefetch(geom)`: the stepper calls it once a step's new geometry is known; the viscous
    operator's values for it (`terms.ViscousStress`, which depend on the geometry and δ only, not on
    ρ) are then computed in a second thread while the stepper solves the transport, and the next
    call waits for them. The same numbers in the same order as without it (the thread computes what
    the solve would have); numpy and scipy release the GIL in their kernels, so on 2 cores a step
    took 5-7 % less at 5k cells and 12 % less at 50k (12.3-12.9 against 13.0-13.9 ms; 155 against
    177 ms; 2026-12-24)."""

    topo: Topology
    model: object
    delta0: np.ndarray
    tolerance: float = RTOL
    boundary: str = Numerics.boundary_velocity
    last: object = None
    balance: force_balance.ForceBalance | None = None
    _pending: object = field(default=None, repr=False, compare=False)
    _threads: object = field(default=None, repr=False, compare=False)

    def prefetch(self, geom):
        """Start computing the viscous operator's values on `geom` (the mesh's geometry from now on)."""
        self._wait()
        if self.balance is None:
            return
        if self._threads is None:
            from concurrent.futures import ThreadPoolExecutor

            self._threads = ThreadPoolExecutor(1, thread_name_prefix="fvcell-prefetch")
        self._pending = self._threads.submit(self.balance.stress.values, geom)

    def _wait(self):
        """Wait for a prefetch under way (its error, if any, is raised here)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def attach(self, mesh):
        """Write the force balance on the stepper's mesh (once per run)."""
        solver = ViscousLU(rigid=self.model.xi == 0, tolerance=self.tolerance)
        self.balance = force_balance.ForceBalance(mesh, self.model, self.delta0, solver=solver,
                                                  boundary=self.boundary)

    def reset(self):
        """Drop the viscous solver's kept factor and warm start (`force_balance.ViscousLU.reset`)."""
        self._wait()
        self.balance.solver.reset()

    def delta(self, level: Level) -> np.ndarray:
        if self.model.periphery == "material":
            return self.delta0
        return force_balance.periphery(level.geom.centres, self.model.l)

    def __call__(self, level: Level) -> Flow:
        self._wait()
        if self.balance is None or self.balance.mesh.geom is not level.geom:
            raise RuntimeError("ForceBalanceFlow: not attached to a mesh at this level (give it to a Stepper)")
        v = self.balance.solve(level.rho_a, level.rho_m, self.delta(level))
        limit = residual_limit(self.tolerance)
        if not (v.residual <= limit) or not np.all(np.isfinite(v.beta)):
            raise CheckFailed("force balance", f"the viscous solve's relative residual is {v.residual:.2e}, above "
                                               f"the bound {limit:g}" + ("" if np.all(np.isfinite(v.beta)) else
                                                                         "; the velocity is not finite"))
        self.last = v
        return Flow(beta=v.beta, vertex=v.vertex, net_force=tuple(v.net_force), net_torque=v.net_torque)


def initial_stepper(setup: Setup) -> Stepper:
    """The stepper at t = 0: the scene's initial fields at the cell centroids, the force-balance flow."""
    p = setup.params
    c = setup.disk.points[setup.topo.triangles].mean(1)
    ra = setup.scene.rho_a0(c[:, 0], c[:, 1], p.initial)
    rm = setup.scene.rho_m0(c[:, 0], c[:, 1], p.initial)
    flow, kw = _flow_and_options(setup)
    return Stepper.start(setup.topo, setup.disk.points, ra, rm, p.model, p.numerics.dt, flow, **kw)


def _flow_and_options(setup: Setup):
    """The run's force-balance flow and the Stepper options of its numerics: scheme, extrapolation
    and the solve tolerances tied to its rtol (`solvers.solve_tolerances`)."""
    num = setup.params.numerics
    viscous, transport = solve_tolerances(num.rtol)
    flow = ForceBalanceFlow(setup.topo, setup.params.model, setup.delta0, tolerance=viscous,
                            boundary=num.boundary_velocity)
    return flow, dict(scheme=num.scheme, extrapolation=num.explicit_order, transport_tolerance=transport)


def row(level: Level, flow: Flow, model, triangles) -> dict:
    """The series row of one level (columns `diagnostics.COLUMNS`)."""
    g = level.geom
    r = {"t": level.t, **integrals(g.volumes, g.centres, level.rho_a, level.rho_m, model.rho_tot)}
    r["max_speed"] = float(np.max(np.hypot(flow.vertex[:, 0], flow.vertex[:, 1])))
    q = level.quality   # the step's mesh check computed it already
    r["min_quality"] = float(shape_quality(level.points, triangles).min()) if q is None else q
    r["net_force_x"], r["net_force_y"] = (float(v) for v in flow.net_force)
    r["net_torque"] = float(flow.net_torque)
    return r


@dataclass(frozen=True)
class Result:
    """series: column -> array (one entry per step, t = 0 included); final: the last Level;
    snapshots: {t: (points, rho_a, rho_m, |β| per cell)} kept for figures; timings: seconds per part;
    stepping: steps taken and, for an adaptive run, the controller's counts and step sizes."""

    scene: str
    params: Parameters
    series: dict
    final: Level
    triangles: np.ndarray
    snapshots: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    wall_time: float = 0.0
    out: Path | None = None
    stepping: dict = field(default_factory=dict)


def run(scene: str | None = None, params: Parameters | None = None, *, out=None, progress: bool = False,
        figures: bool = True, command: str | None = None, mesh=None, smooth_mesh: bool = False, resume=None,
        overwrite: bool = False, link_latest=None, **overrides) -> Result:
    """Run `scene` (default paper-uniform) to t_end. `overrides`: any parameter by name (e.g.
    t_end=1.0, rho_tot=16; rtol=1e-4 for error-controlled steps, `fvcell.control`).

    With `out` (a folder), writes series.csv (flushed every step), run.json, fields/ (VTU + .pvd),
    checkpoint.npz every `checkpoint_every` steps and at the end, and PNG figures. A folder that
    holds another run's files is refused unless `overwrite` (which removes that run's files first,
    and only those); a folder a live run is writing is always refused (lock file `.fvcell.lock`
    with the pid; a killed run's lock is stale and taken over). `link_latest`: a path (runs/latest)
    to point at `out` once the run starts.

    `resume`: a run folder with a checkpoint; the same run continues there from its last
    checkpoint. Only t_end (not below the series' end), output_every and checkpoint_every may
    change; a change of the model, the initial state, the mesh (cells, `mesh`), the scene, the
    scheme or dt is refused naming it (`check_resume`). run.json keeps one segment per start/resume.

    Everything is validated before any work (ValueError/KeyError naming the parameter or option).
    On a mid-run failure raises RunError naming the step and time, after writing what it has
    (series, a checkpoint of the last good state, figures, run.json with the error).
    """
    from . import checkpoint, output
    from .scenes import DEFAULT_SCENE

    changed = None
    if resume is not None:
        if out is not None and Path(out).absolute() != Path(resume).absolute():
            raise ValueError(f"--out {out} with --resume {resume}: a resume continues in its own folder; leave out "
                             f"--out (to continue there) or start a new run")
        if overwrite:
            raise ValueError(f"--overwrite with --resume {resume}: a resume continues the run and keeps its files")
        out = Path(resume)
        output.check_out(out, resume=True, option="--resume")
        data, meta = checkpoint.load(resume)
        changed = check_resume(resume, data, meta, scene=scene, mesh=mesh, params=params, overrides=overrides)
        setup = setup_from_checkpoint(data, meta, **overrides)
    else:
        scene = DEFAULT_SCENE if scene is None else scene
        if out is not None:
            output.check_out(out, overwrite=overwrite)
        setup = make_setup(scene, params, mesh=mesh, smooth_mesh=smooth_mesh, **overrides)
    lock = None
    if out is not None:
        out = Path(out)
        lock = output.Lock(out).acquire("--resume" if resume is not None else "--out")
    try:
        if out is not None and overwrite:
            output.remove_run_files(out)
        if link_latest is not None and out is not None:
            said = output.point_latest(link_latest, out)
            if "renamed" in said:
                import logging

                logging.getLogger("fvcell").warning(f"fvcell: {said}")
        return _run_loop(setup, out, resume, progress, figures, command, changed, data if resume else None)
    finally:
        if lock is not None:
            lock.release()


def _run_loop(setup, out, resume, progress, figures, command, changed, data) -> Result:
    """The time loop of `run` (inputs validated, output folder locked): one loop for every step-size
    policy (`fvcell.control`: fixed steps, or error-controlled ones landing on their stop times);
    the outputs are observers of the levels it passes them (`fvcell.output`)."""
    from . import checkpoint, control, output

    p = setup.params
    num = p.numerics
    if resume is not None:
        flow, kw = _flow_and_options(setup)
        stepper = checkpoint.restore(setup.topo, data, p.model, num.dt, flow, **kw)
    else:
        stepper = initial_stepper(setup)
    policy = control.policy(num, p.model, checkpoint.policy_state(data) if resume is not None else None)
    n0, t0_run = stepper.level.n, stepper.level.t
    resumed = n0 if resume is not None else None
    snapshots = output.Snapshots(control.figure_times(num.t_end), policy)
    observers = [output.Memory(), snapshots]
    if out is not None:
        csv = output.SeriesCSV(out, resume_from=resumed)
        observers += [output.RunInfo(out, setup, command, resumed_from=resumed, changed=changed, t_from=t0_run), csv,
                      output.Fields(out, setup, num.output_every, resume_from=resumed, times=control.output_times(num)),
                      output.Checkpoints(out, stepper, setup, policy, num.checkpoint_every, n0)]
        if resumed is not None:
            observers[0].rows = csv.kept_rows()  # the series before the checkpoint
    if progress:
        observers.append(output.Progress(None if num.adaptive else num.steps, start=n0, t_end=num.t_end,
                                         t_start=t0_run,
                                         header=f"{setup.scene.name}, {setup.disk.n_cells} cells, {num.stepping}"))
    if out is not None and figures:
        observers.append(output.Figures(out))
    t_start, t_out, error = time.perf_counter(), 0.0, None
    try:
        while True:
            lev = stepper.level
            flow = stepper.flow_now()
            t0 = time.perf_counter()
            r = row(lev, flow, p.model, setup.topo.triangles)
            for o in observers:
                o.on_level(lev, flow, r)
            t_out += time.perf_counter() - t0
            if policy.done(lev):
                break
            policy.advance(stepper)
    except StepFailure as err:   # a step's own failure; the last good level is the stepper's
        error = err
        snapshots.keep(stepper.level)
    except BaseException as err:   # not a step's failure (an interrupt, a bug): close the files, then re-raise
        _finish(observers, stepper, policy, setup, n0, t_start, t_out, snapshots, out, err)
        raise
    res = _finish(observers, stepper, policy, setup, n0, t_start, t_out, snapshots, out, error)
    if error is not None:
        raise RunError(f"run of {setup.scene.name!r} failed: {error}" + (f"; outputs so far and a checkpoint of the "
                                                                          f"last good state are in {out}" if out else "")) from error
    return res


def _finish(observers, stepper, policy, setup, n0, t_start, t_out, snapshots, out, error) -> Result:
    """The Result of the loop so far, handed to every observer's `finish` (which closes its file)."""
    series = observers[0].series()
    timings = {**stepper.timings, "output": t_out}
    res = Result(setup.scene.name, setup.params, series, stepper.level, setup.topo.triangles, snapshots.snaps, timings,
                 time.perf_counter() - t_start, out, stepping(stepper, policy, n0, series["t"]))
    for o in observers:
        o.finish(res, error)
    return res


def stepping(stepper, policy, n0, t) -> dict:
    """What run.json says of the steps: how many this segment took, the policy's own numbers (for
    error-controlled steps the controller's counts: accepted, rejected for accuracy, failed and
    retried) and the median and mean step of the series' times `t`; `solves`: the linear solves'
    tolerances and the viscous factor's counts (factorisations, reuses) over the segment."""
    d = {"steps": int(stepper.level.n - n0), **policy.stats()}
    balance = getattr(stepper.flow, "balance", None)
    if balance is not None:
        d["solves"] = {"viscous_rtol": balance.solver.tolerance, "transport_rtol": stepper.transport_tolerance,
                       **balance.solver.stats}
    if d["adaptive"] and len(t) > 1:
        taken = np.diff(t)
        d.update(dt_median=float(np.median(taken)), dt_mean=float(np.mean(taken)))
    return d


# What a resume may change: the end time and the output cadences. Everything else defines the run.
RESUMABLE = ("t_end", "output_every", "checkpoint_every")


def check_resume(folder, data, meta, *, scene=None, mesh=None, params=None, overrides=None) -> dict:
    """Refuse (ValueError naming them) the changes a resume of the run in `folder` cannot make;
    return the allowed changes {name: [old, new]}.

    Refused: another scene, a mesh file, a Parameters object, any model or initial-state
    parameter, cells (the mesh), scheme, dt (2-SBDF keeps the previous level at the run's step:
    continuing with another step would need a restart of the multistep history, which resume does
    not do, and the step numbering of the series, frames and checkpoint is the run's), and a t_end
    before the end of the series already written (a resume never shortens the run). An adaptive
    run's tolerances (rtol, atol, dt_max) and output_dt define its steps and are refused too; a
    longer t_end moves the times it lands on (T/4, T/2, 3T/4), so the steps after such a resume
    differ from those of a run started with that t_end (within the tolerance)."""
    overrides = dict(overrides or {})
    old = meta["params"]
    problems = []
    if scene is not None and scene != meta["scene"]:
        problems.append(f"scene {meta['scene']!r} -> {scene!r}")
    if mesh is not None:
        problems.append(f"--mesh {mesh} (the run's mesh is in its checkpoint)")
    if params is not None:
        problems.append("a Parameters object (give only t_end, output_every or checkpoint_every)")
    new = old.with_overrides(overrides)   # unknown names and bad values: KeyError/ValueError here
    groups = {"model": "model", "initial": "initial state", "numerics": "numerics"}
    od, nd = old.to_dict(), new.to_dict()
    changed = {}
    dt_msg = None
    for g, what in groups.items():
        for k, v in od[g].items():
            w = nd[g][k]
            if v == w:
                continue
            if k in RESUMABLE:
                changed[k] = [v, w]
            elif k == "dt":
                dt_msg = (f"dt {v!r} -> {w!r}: the step cannot change on resume (scheme {old.numerics.scheme!r} "
                          f"continues from the two levels of its history at the run's step {v!r}; a changed step "
                          f"would need a restart of that history, which no scheme here does on resume)")
            else:
                label = {"cells": "mesh", "scheme": "scheme"}.get(k, what)
                problems.append(f"{k} {v!r} -> {w!r} ({label})")
    if dt_msg:
        problems.append(dt_msg)
    if problems:
        raise ValueError(f"--resume {folder}: a resume continues the same run, so it cannot change: "
                         f"{'; '.join(problems)}. Start a new run (--out NEW) for a different one")
    n = int(data["n"])
    t_ckpt = float(data["t"]) if "t" in data else n * old.numerics.dt
    t_series, n_series = _series_end(Path(folder))
    t_last, n_last = max((t_ckpt, n), (t_series, n_series))
    if new.numerics.t_end < t_last - 1e-12:
        raise ValueError(f"--resume {folder}: --t-end {new.numerics.t_end:g} is before the end of the run so far "
                         f"(t = {t_last:g}, step {n_last}): a resume never shortens the "
                         f"run; give --t-end >= {t_last:g}")
    return changed


def _series_end(folder: Path) -> tuple:
    """(last time, its step) in folder/series.csv (row k is step k; (0, 0) if none)."""
    path = folder / "series.csv"
    if not path.exists():
        return 0.0, 0
    last, step = 0.0, 0
    for k, ln in enumerate(path.read_text().splitlines()[1:]):
        try:
            t = float(ln.split(",", 1)[0])
        except ValueError:
            continue
        if t >= last:
            last, step = t, k
    return last, step
