"""The paper's claims as numbers, by fvcell and the FEM reference: expansion against total actin ρtot,
the shrink threshold ρtot*, contraction against the myosin coefficient η1, the events after t = 2, and
the polarized cell's speed.

    python -m validation claims [--workers 2] [--quick] [--out docs/claims] [--cache PATH]

The paper (§4) says, of runs it shows one at a time: "a linear relationship between the cell expansion
and total amount of actin"; "a decrease in the total amount of actin beyond a certain threshold leads
to cell shrinking"; "by varying the contraction coefficient for myosin II, we observed contraction of
the cell". Here each is a number that two independent methods give:

- **Expansion** `change(T) = A(T)/A(0) − 1` (A the area) at T = 4 for ρtot = 3 … 18 (`RHO_SWEEP`),
  paper-uniform, both loads of D1, both methods, at the base resolution (`BASE`).
- **Shrink threshold** ρtot*(T): the zero of change(T) in ρtot, by `scipy.optimize.brentq` from the
  sweep's first sign change, for T = 1, 2, 4, at the base resolution, a mesh-refined one and a
  step-refined one (`REFINED`); `bracket_root` records every evaluation, so the final bracket
  [a, b] with f(a) f(b) < 0 is known and says whether the zero is smooth or a jump (`classify`).
  Error bar: |ρ*(mesh-refined) − ρ*| + |ρ*(step-refined) − ρ*| + xtol.
- **Contraction** change(4) for η1 × `ETA1_FACTORS` at ρtot = 10, and the grow/shrink boundary
  ρtot*(η1) for η1 × `BOUNDARY_FACTORS` (root along ρtot on the coarse `BOUNDARY` resolution).
- **Events** at ρtot = 10: the area peak (time, height) and the actin switch (time of the fastest
  fall of ∫ρa) on `EVENT_CELLS` meshes, both methods; the same event times over the sweep.
- **Speed** of the paper-polarized cell: the centroid velocity at T = 4 against ρtot and η1.

The plan is data: a list of run specs (`_points`) and of root searches (tasks), handed to
`fvcell.batch.Runner`, the machinery of `fvcell sweep`, on one `concurrent.futures.Executor`
(default: the local single-thread pool of `fvcell.pool`; a Dask client's `get_executor()` works the
same, see `validation.work_precision`). A point is one run (`evaluate`); a root search is one task
(`root_task`: brentq is sequential). A run that fails is an evaluation with status "failed"; a task
whose worker dies is run again once, alone. Finished evaluations are appended to a JSON-lines cache
(`fvcell.batch.JsonLines`; default `results/claims/evaluations.jsonl`, not in git), so a re-run
only runs what is missing and the report can be rebuilt from the cache (`--report-only`).

Resolutions: fvcell runs `sbdf2-newton` with error-controlled steps (`rtol`), the FEM reference the
paper's 2-SBDF at a fixed step `dt`. `--quick` is the small version run by the test suite (coarse
mesh, T = 0.5, two sweep points, one threshold, one boundary point).

This module runs the study; `validation.claims_analysis` makes its tables (fits, error bars, the
event table) and `validation.claims_report` writes them (claims.md / .csv / .json, figures).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from fvcell.sweep_metrics import EARLY, PROMINENCE, first_peak  # noqa: F401  (events after the t < 0.1 transient)

from .execution import command_line, default_executor, load_string, numpy_preloaded, single_thread  # noqa: F401

METHODS = ("fvcell", "fem")
LOADS = ("total-stress", "paper-weak-form")
UNIFORM, POLARIZED = "paper-uniform", "paper-polarized"
ETA1 = 0.02                     # Table 2's η1; η1 values below are factors of it
GRID = 0.01                     # output times (both methods land on them)


@dataclass(frozen=True)
class Res:
    """One resolution: target cell count, fvcell's rtol (adaptive sbdf2-newton) and FEM's fixed dt."""
    cells: int
    rtol: float
    dt: float
    label: str = "base"

    def step(self, method):
        return self.rtol if method == "fvcell" else self.dt


@dataclass(frozen=True)
class Plan:
    """What the study runs. `FULL` is the committed study, `QUICK` the test suite's small version."""
    t_end: float
    t_checks: tuple             # times T of change(T) and of the thresholds ρtot*(T)
    rho_sweep: tuple
    eta1_factors: tuple
    boundary_factors: tuple
    boundary_scan: tuple        # ρtot values that bracket the boundary's root, per η1
    event_cells: tuple
    polar_rho: tuple
    polar_eta1: tuple
    base: Res
    refined: tuple              # (mesh-refined, step-refined)
    boundary: Res
    event_rtol: float
    xtol: float                 # brentq's tolerance in ρtot (threshold)
    boundary_xtol: float
    loads: tuple = LOADS
    polar_event_cells: tuple = ()   # paper-polarized at ρtot = 10 on these meshes (its switch), at event_rtol
    #   like event_cells (with the smoothed front of decision D9; the paper's jump needed fixed steps)


FULL = Plan(t_end=4.0, t_checks=(1.0, 2.0, 4.0), rho_sweep=tuple(float(r) for r in range(3, 19)),
            eta1_factors=(0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0), boundary_factors=(0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
            boundary_scan=(3.0, 8.0, 13.0, 18.0), event_cells=(1000, 2000, 5000, 10000),
            polar_rho=(6.0, 8.0, 10.0, 12.0, 14.0, 18.0), polar_eta1=(0.5, 1.0, 2.0, 5.0),
            base=Res(1000, 1e-3, 1e-3), refined=(Res(2000, 1e-3, 1e-3, "mesh-refined"),
                                                 Res(1000, 1e-4, 5e-4, "step-refined")),
            boundary=Res(500, 1e-3, 1e-3, "coarse"), event_rtol=1e-4, xtol=0.005, boundary_xtol=0.03,
            polar_event_cells=(1000, 2000, 5000))

QUICK = Plan(t_end=0.5, t_checks=(0.5,), rho_sweep=(6.0, 12.0), eta1_factors=(1.0,), boundary_factors=(2.0,),
             boundary_scan=(6.0, 18.0), event_cells=(), polar_rho=(), polar_eta1=(),
             base=Res(200, 1e-3, 1e-3), refined=(Res(400, 1e-3, 1e-3, "mesh-refined"),),
             boundary=Res(200, 1e-3, 1e-3, "coarse"), event_rtol=1e-3, xtol=0.05, boundary_xtol=0.1)


# --- one run ----------------------------------------------------------------------------------

def spec(method, res: Res, *, rho_tot=10.0, eta1=1.0, load="total-stress", scene=UNIFORM, t_end=4.0, rtol=None):
    """A run's description (plain dict, JSON-able). eta1 is the factor of Table 2's value. fvcell's
    `step` is its rtol, or with res.rtol = 0 the fixed step res.dt (then `fixed` is set)."""
    step = res.step(method) if rtol is None or method != "fvcell" else rtol
    s = dict(method=method, scene=scene, load=load, rho_tot=float(rho_tot), eta1=float(eta1), cells=int(res.cells),
             step=float(step), t_end=float(t_end))
    if method == "fvcell" and step == 0.0:
        s.update(step=float(res.dt), fixed=True)
    return s


def key(s) -> str:
    return (f"{s['method']}|{s['scene']}|{s['load']}|rho{s['rho_tot']:.6g}|eta{s['eta1']:.6g}|c{s['cells']}|"
            f"s{s['step']:.6g}|T{s['t_end']:.6g}" + ("|fixed" if s.get("fixed") else ""))


def metrics(t, area, actin, cx, cy, t_checks):
    """Derived numbers of one run's series sampled on the GRID times: change(T) = A(T)/A(0) − 1 for each
    T in t_checks (≤ the run's end); the area peak: `first_peak` after EARLY (time and A/A0 from the
    parabola through the three grid points around it; NaN if none) and `after_peak` = A(end)/A_peak − 1
    (positive when the area grows again after it); the actin switch (time of the most negative
    d∫ρa/dt after EARLY, on the grid, and the relative drop of ∫ρa from 0.2 before it to the end; NaN
    if ∫ρa never falls faster than 1 % per unit time); the centroid velocity at the end (second-order
    backward difference)."""
    import numpy as np

    t, a, m = (np.asarray(v, float) for v in (t, area, actin))
    r = a / a[0]
    out = {}
    for T in t_checks:
        i = int(np.searchsorted(t, T - 1e-9))
        out[f"change_{T:g}"] = float(r[i] - 1) if i < len(t) and abs(t[i] - T) < 1e-9 else math.nan
    late = np.nonzero(t > EARLY)[0]
    out.update(t_peak=math.nan, area_peak=math.nan, after_peak=math.nan, t_switch=math.nan, switch_drop=math.nan)
    if late.size > 3:
        i = first_peak(r, start=int(late[0]))
        if i is not None:
            y0, y1, y2 = r[i - 1], r[i], r[i + 1]
            h = t[i + 1] - t[i]
            den = y0 - 2 * y1 + y2
            s = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            out.update(t_peak=float(t[i] + s * h), area_peak=float(y1 - 0.25 * (y0 - y2) * s),
                       after_peak=float(r[-1] / y1 - 1))
        dm = np.gradient(m, t) / m[0]
        j = int(late[np.argmin(dm[late])])
        if dm[j] < -1e-2 and 0 < j < len(t) - 1:
            out.update(t_switch=float(t[j]), switch_drop=float(1 - m[-1] / m[max(0, j - int(round(0.2 / GRID)))]))
    cx, cy = np.asarray(cx, float), np.asarray(cy, float)
    h = t[-1] - t[-2]
    vx = (3 * cx[-1] - 4 * cx[-2] + cx[-3]) / (2 * h)
    vy = (3 * cy[-1] - 4 * cy[-2] + cy[-3]) / (2 * h)
    out.update(velocity_x=float(vx), velocity=float(math.hypot(vx, vy)), centroid_x=float(cx[-1]),
               centroid_y=float(cy[-1]), actin_mass_end=float(m[-1]))
    return out


def evaluate(s: dict, t_checks=None) -> dict:
    """Worker: one run of spec `s`; returns the spec, status, cost and `metrics` (plain dict) plus the
    area curve A/A0 every 0.05 (for the figures)."""
    preloaded = numpy_preloaded()
    single_thread()
    import numpy as np

    from fvcell.parameters import PAPER_STEPPING, Parameters

    t_checks = tuple(t_checks or FULL.t_checks)
    out = dict(s, key=key(s), status="ok", message="", numpy_preloaded=preloaded)
    over = dict(cells=s["cells"], t_end=s["t_end"], rho_tot=s["rho_tot"], eta1=s["eta1"] * ETA1, load=s["load"])
    t0 = time.perf_counter()
    try:
        if s["method"] == "fem":
            from validation.reference import run as fem_run

            every = round(GRID / s["step"])
            if abs(every * s["step"] - GRID) > 1e-12:
                raise ValueError(f"FEM dt = {s['step']:g} must divide the output step {GRID:g}")
            r = fem_run(s["scene"], Parameters().with_overrides(dict(over, **PAPER_STEPPING, dt=s["step"])),
                        record_every=every)
            ser, out["cells_actual"], out["steps"] = r.series, r.n_cells, round(s["t_end"] / s["step"])
        else:
            import fvcell

            step = dict(dt=s["step"], rtol=0.0) if s.get("fixed") else dict(rtol=s["step"], output_dt=GRID)
            r = fvcell.run(s["scene"], figures=False, scheme="sbdf2-newton", **step, **over)
            ser, out["cells_actual"], out["steps"] = r.series, len(r.triangles), r.stepping["steps"]
    except Exception as err:     # fvcell.RunError / StepFailure, FEM RuntimeError, a solver's error: one bad run
        out.update(status="failed", message=f"{type(err).__name__}: " + str(err).replace("\n", " "),
                   wall=time.perf_counter() - t0)
        return out
    out["wall"] = time.perf_counter() - t0
    t = np.asarray(ser["t"])
    grid = GRID * np.arange(round(s["t_end"] / GRID) + 1)
    idx = np.minimum(np.searchsorted(t, grid - 1e-9), len(t) - 1)
    if not np.allclose(t[idx], grid, atol=1e-9):
        raise RuntimeError(f"{key(s)}: series not recorded on the output grid")
    col = {k: np.asarray(ser[k])[idx] for k in ("area", "actin_mass", "centroid_x", "centroid_y", "myosin_mass")}
    out.update(metrics(grid, col["area"], col["actin_mass"], col["centroid_x"], col["centroid_y"],
                       [T for T in t_checks if T <= s["t_end"] + 1e-9]))
    out["myosin_drift"] = float(np.max(np.abs(col["myosin_mass"] / col["myosin_mass"][0] - 1)))
    stride = round(0.05 / GRID)
    out["curve_t"] = [round(float(v), 6) for v in grid[::stride]]
    out["curve_area"] = [float(v) for v in (col["area"] / col["area"][0])[::stride]]
    # the series on the whole grid, so that `refresh` can derive the metrics again without a run
    out["grid"] = {k: [float(v) for v in col[k]] for k in ("area", "actin_mass", "centroid_x", "centroid_y")}
    return out


def refresh(e: dict, t_checks) -> dict:
    """An evaluation with its `metrics` derived again from its stored grid series (unchanged if it has
    none: cache entries written before the series were stored)."""
    g = e.get("grid")
    if e.get("status") != "ok" or not g:
        return e
    import numpy as np

    t = GRID * np.arange(len(g["area"]))
    return dict(e, **metrics(t, g["area"], g["actin_mass"], g["centroid_x"], g["centroid_y"],
                             [T for T in t_checks if T <= e["t_end"] + 1e-9]))


# --- roots --------------------------------------------------------------------------------------

def bracket_root(f, a, b, xtol, evaluations=None):
    """Zero of f in [a, b] (f(a) f(b) < 0) by scipy.optimize.brentq to `xtol`, recording every
    evaluation in `evaluations` (x -> f). Returns dict(root, a, b, fa, fb, evaluations): [a, b] is the
    narrowest bracket among all evaluations (it contains the root and is at most ~2 xtol wide)."""
    from scipy.optimize import brentq

    ev = {} if evaluations is None else evaluations

    def g(x):
        if x not in ev:
            ev[x] = float(f(x))
        return ev[x]

    fa, fb = g(a), g(b)
    if not (fa * fb < 0):
        raise ValueError(f"no sign change in [{a:g}, {b:g}]: f = {fa:.4g}, {fb:.4g}")
    root = brentq(g, a, b, xtol=xtol)
    if g(root) == 0.0:
        return dict(root=root, a=root, b=root, fa=0.0, fb=0.0, evaluations=dict(ev))
    xs = sorted(x for x in ev if min(a, b) <= x <= max(a, b))
    # narrowest adjacent pair of evaluations with opposite signs around the root
    best = None
    for x0, x1 in zip(xs, xs[1:]):
        if ev[x0] * ev[x1] < 0 and x0 - xtol * 1e-9 <= root <= x1 + xtol * 1e-9:
            best = (x0, x1)
    if best is None:     # the root is an evaluated point's neighbour; take the sign change nearest to it
        pairs = [(x0, x1) for x0, x1 in zip(xs, xs[1:]) if ev[x0] * ev[x1] < 0]
        best = min(pairs, key=lambda p: abs(0.5 * (p[0] + p[1]) - root))
    return dict(root=root, a=best[0], b=best[1], fa=ev[best[0]], fb=ev[best[1]], evaluations=dict(ev))


def classify(found, scale, jump_min=1e-3):
    """'jump' or 'smooth' for a `bracket_root` result. `scale`: the typical |df/dx| away from the zero
    (the sweep's median local slope). A jump: |f(b) − f(a)| > jump_min and the bracket's slope is more
    than 20 × `scale` (the function changes by a finite amount across a vanishing interval); returns
    (kind, f(b) − f(a), slope)."""
    df = found["fb"] - found["fa"]
    w = found["b"] - found["a"]
    slope = abs(df) / w if w > 0 else math.inf
    kind = "jump" if abs(df) > jump_min and slope > 20 * scale else "smooth"
    return kind, df, slope


def root_task(task: dict) -> dict:
    """Worker: the zeros of change(T) along ρtot for each T of task['targets'],
    at one method, load, η1 and resolution. task['bracket'] is where to look first (widened by 1 in
    ρtot per side, up to task['range'], until the signs differ); task['scan'] (optional) is a list of
    ρtot values evaluated in order until a sign change is seen (then the bracket is the first pair).
    task['known'] is a dict key -> evaluation (the cache) reused instead of running; with
    task['offline'] a missing one raises LookupError instead. Returns the task with 'roots'
    (T -> result) and 'new' (the evaluations it ran)."""
    known = dict(task.get("known", {}))
    new = []
    res = Res(**task["res"])
    t_checks = tuple(task["t_checks"])

    def run_at(rho, T):
        # any evaluation at this point reaching T will do (a T = 4 run also gives change(1), change(2))
        for tt in sorted({T, task["t_run"]}):
            k = key(spec(task["method"], res, rho_tot=rho, eta1=task["eta1"], load=task["load"], t_end=tt))
            if k in known and known[k]["status"] == "ok":
                return known[k]
        s = spec(task["method"], res, rho_tot=rho, eta1=task["eta1"], load=task["load"], t_end=T)
        if task.get("offline"):
            raise LookupError(f"{key(s)} is not in the cache")
        e = evaluate(s, t_checks)
        known[e["key"]] = e
        new.append(e)
        if e["status"] != "ok":
            raise RuntimeError(f"{e['key']}: {e['message']}")
        return e

    out = dict(task, known=None, roots={})
    lo_lim, hi_lim = task["range"]
    for T in sorted(task["targets"], reverse=True):
        def f(rho, T=T):
            return run_at(round(rho, 10), T)[f"change_{T:g}"]

        r = dict(T=T, status="ok", message="")
        try:
            if task.get("scan"):
                vals = []
                for x in task["scan"]:
                    vals.append((x, f(x)))
                    if len(vals) > 1 and vals[-1][1] * vals[-2][1] < 0:
                        break
                pairs = [(p[0], q[0]) for p, q in zip(vals, vals[1:]) if p[1] * q[1] < 0]
                if not pairs:
                    raise ValueError("no sign change over " + ", ".join(f"{x:g}: {v:+.4f}" for x, v in vals))
                a, b = pairs[0]
            else:
                a, b = task["bracket"]
                while f(a) * f(b) > 0 and (a > lo_lim or b < hi_lim):
                    a, b = max(lo_lim, a - 1.0), min(hi_lim, b + 1.0)
            found = bracket_root(f, a, b, task["xtol"])
            r.update(root=found["root"], a=found["a"], b=found["b"], fa=found["fa"], fb=found["fb"],
                     n_evaluations=len(found["evaluations"]))
        except ValueError as err:           # no sign change
            r.update(status="none", message=str(err), root=math.nan)
        except RuntimeError as err:         # a run failed (its message says at which step and time)
            r.update(status="failed", message=str(err), root=math.nan)
        out["roots"][f"{T:g}"] = r
    out["new"] = new
    return out


# --- the study ----------------------------------------------------------------------------------

def _points(plan: Plan):
    """Single runs: (purpose, spec)."""
    pts = []
    for c in plan.event_cells:
        for m in METHODS:
            pts.append(("events", spec(m, Res(c, plan.event_rtol, plan.base.dt), t_end=plan.t_end)))
    for load in plan.loads:
        for m in METHODS:
            for rho in plan.rho_sweep:
                pts.append(("sweep", spec(m, plan.base, rho_tot=rho, load=load, t_end=plan.t_end)))
    for m in METHODS:
        for fct in plan.eta1_factors:
            pts.append(("eta1", spec(m, plan.base, eta1=fct, t_end=plan.t_end)))
        for rho in plan.polar_rho:
            pts.append(("polarized", spec(m, plan.base, rho_tot=rho, scene=POLARIZED, t_end=plan.t_end)))
        for fct in plan.polar_eta1:
            pts.append(("polarized", spec(m, plan.base, eta1=fct, scene=POLARIZED, t_end=plan.t_end)))
        for c in plan.polar_event_cells:
            pts.append(("polar-events", spec(m, Res(c, plan.event_rtol, plan.base.dt), scene=POLARIZED,
                                             t_end=plan.t_end)))
    return pts


def _cost(s):
    """Guess of a run's cost, for ordering (most expensive first)."""
    per_step = s["cells"] ** 1.1
    steps = s["t_end"] / s["step"] if s["method"] == "fem" else s["t_end"] * 250 / math.sqrt(1e3 * s["step"])
    return per_step * steps * (3.0 if s["scene"] == POLARIZED and s["method"] == "fvcell" else 1.0)


def _matching(cache, method, res, eta1, load):
    """Cache entries of one root task (its method, resolution, η1, load, paper-uniform)."""
    return {k: v for k, v in cache.items() if v["method"] == method and v["cells"] == res.cells
            and abs(v["step"] - res.step(method)) < 1e-15 and abs(v["eta1"] - eta1) < 1e-12
            and v["load"] == load and v["scene"] == UNIFORM}


def _root_tasks_threshold(plan, method, sweep):
    """The threshold searches of one method: at the base and refined resolutions, bracket from the
    base sweep's first sign change of change(T) (T = max of t_checks; the other T reuse the runs
    and are bracketed by their own sweep sign change)."""
    import numpy as np

    tasks = []
    rows = sorted([e for e in sweep if e["method"] == method and e["load"] == "total-stress" and e["status"] == "ok"],
                  key=lambda e: e["rho_tot"])
    for T in plan.t_checks:
        x = np.array([e["rho_tot"] for e in rows])
        y = np.array([e[f"change_{T:g}"] for e in rows])
        ch = np.nonzero(y[:-1] * y[1:] < 0)[0]
        if not ch.size:
            continue
        i = int(ch[0])
        for res in (plan.base,) + tuple(plan.refined):
            tasks.append(dict(kind="threshold", method=method, load="total-stress", eta1=1.0,
                              res=asdict(res), targets=[T], t_run=plan.t_end, t_checks=list(plan.t_checks),
                              bracket=[float(x[i]), float(x[i + 1])], range=[plan.rho_sweep[0], plan.rho_sweep[-1]],
                              xtol=plan.xtol))
    return tasks


def _root_tasks_boundary(plan):
    return [dict(kind="boundary", method=m, load="total-stress", eta1=float(fct), res=asdict(plan.boundary),
                 targets=[plan.t_end], t_run=plan.t_end, t_checks=list(plan.t_checks), scan=list(plan.boundary_scan),
                 range=[plan.boundary_scan[0], plan.boundary_scan[-1]], xtol=plan.boundary_xtol)
            for m in METHODS for fct in plan.boundary_factors]


def _print(msg):
    print(msg, flush=True)


def _failed_roots(task, message) -> dict:
    """A root task whose task itself failed (its worker died twice, or an error outside a run)."""
    return dict(task, known=None, new=[], roots={f"{T:g}": dict(T=T, status="failed", message=message, root=math.nan)
                                                 for T in task["targets"]})


def study(plan: Plan = FULL, *, executor=None, workers=None, cache_path=None, progress=_print, report_only=False):
    """Run the plan (what is not in the cache); returns dict(evaluations, roots, wall, workers).

    The plan is data: the single runs (`_points`: specs) and the root searches (tasks), handed to
    `fvcell.batch.Runner` on `executor` (default: a local single-thread pool), the machinery of
    `fvcell sweep`, on `executor` or else a local pool of `workers` processes (replaced if one of
    them dies); finished evaluations go to the JSON-lines cache as they arrive. A run that fails
    is an evaluation with status "failed"; a task whose worker dies is retried once."""
    from contextlib import nullcontext
    from functools import partial

    from fvcell.batch import JsonLines, Runner
    from fvcell.pool import Workers, capacity

    cache_file = JsonLines(cache_path, transform=lambda e: refresh(e, plan.t_checks),
                           append=bool(cache_path) and not report_only)
    cache = cache_file.entries
    t0 = time.perf_counter()
    load_at_start = load_string()
    n_cached = len(cache)
    points = _points(plan)
    purposes = {}
    for p, s in points:
        purposes.setdefault(key(s), set()).add(p)
    todo = {key(s): s for _, s in points if key(s) not in cache}
    roots, kinds = [], {}
    threshold_submitted = set()
    count = dict(done=0, all=0)
    with (nullcontext() if report_only else Workers(workers, executor=executor)) as w:
        runner = None if w is None else Runner(w.executor, restart=w.restart)

        def submit_roots(tasks):
            for t in tasks:
                t["known"] = _matching(cache, t["method"], Res(**t["res"]), t["eta1"], t["load"])
                if report_only:     # replay from the cache; a search with a missing run is left out
                    try:
                        out = root_task(dict(t, offline=True))
                    except LookupError:
                        continue
                    out.pop("new")
                    roots.append(out)
                    continue
                k = f"root {len(kinds)}"
                kinds[k] = ("root", t["kind"] + " " + t["method"])
                runner.submit(k, root_task, t)
                count["all"] += 1

        def sweep_done(method):
            need = [key(s) for p, s in points if p == "sweep" and s["method"] == method and s["load"] == "total-stress"]
            return all(k in cache for k in need)

        def submit_thresholds():
            for m in METHODS:
                if m not in threshold_submitted and sweep_done(m):
                    threshold_submitted.add(m)
                    submit_roots(_root_tasks_threshold(plan, m, [cache[key(s)] for p, s in points
                                                                 if p == "sweep" and s["method"] == m and key(s) in cache]))

        if runner is not None:
            run_point = partial(evaluate, t_checks=plan.t_checks)
            for s in sorted(todo.values(), key=_cost, reverse=True):
                kinds[key(s)] = ("point", key(s))
                runner.submit(key(s), run_point, s)
                count["all"] += 1
        submit_roots(_root_tasks_boundary(plan))
        submit_thresholds()
        try:
            for oc in (runner.results() if runner is not None else ()):
                what, name = kinds[oc.key]
                count["done"] += 1
                if what == "point":
                    out = oc.value if oc.ok else dict(oc.spec, key=oc.key, status="failed", message=oc.error)
                    cache_file.add(out)
                    msg = f"{name}: {out['status']}, {out.get('wall') or 0:.1f} s"
                else:
                    out = oc.value if oc.ok else _failed_roots(oc.spec, oc.error)
                    for e in out.pop("new"):
                        cache_file.add(e)
                    roots.append(out)
                    msg = f"{name} eta1 x{out['eta1']:g} {out['res']['label']}: " + ", ".join(
                        f"T={T}: {r['root']:.4f}" for T, r in out["roots"].items())
                if progress:
                    progress(f"[{count['done']}/{count['all']} {time.perf_counter() - t0:7.1f} s] {msg}")
                submit_thresholds()
        except BaseException:
            if runner is not None:   # do not wait for queued runs whose results would be dropped
                runner.cancel()
            raise
        finally:
            cache_file.close()
        workers = capacity(w.executor) if w is not None else (capacity(executor) if executor is not None else None)
    evals = [dict(e, purposes=sorted(purposes.get(k, {"root"}))) for k, e in cache.items()]
    wall = time.perf_counter() - t0
    sessions = _sessions(cache_path)
    if cache_path and not report_only:     # what this invocation cost, beside the cache
        sessions.append(dict(wall=wall, workers=workers, new_runs=len(cache) - n_cached, load=load_at_start,
                             date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())))
        Path(str(cache_path) + ".sessions.json").write_text(json.dumps(sessions, indent=1))
    return dict(evaluations=evals, roots=roots, wall=wall, workers=workers, plan=plan, sessions=sessions)


def _sessions(cache_path):
    """The invocations that filled the cache (wall time, workers, new runs, load), oldest first."""
    p = Path(str(cache_path) + ".sessions.json") if cache_path else None
    return json.loads(p.read_text()) if p is not None and p.exists() else []


# --- command line -------------------------------------------------------------------------------
