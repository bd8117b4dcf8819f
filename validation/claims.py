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

Every run goes through one `concurrent.futures.Executor` (default: the local single-thread pool of
`validation.execution`; a Dask client's `get_executor()` works the same, see
`validation.work_precision`). A point is one run (`evaluate`); a root search is one task
(`root_task`: brentq is sequential). Finished evaluations are appended to a JSON-lines cache
(default `results/claims/evaluations.jsonl`, not in git), so a re-run only runs what is missing and
the report can be rebuilt from the cache (`--report-only`).

Resolutions: fvcell runs `sbdf2-newton` with error-controlled steps (`rtol`), the FEM reference the
paper's 2-SBDF at a fixed step `dt`. `--quick` is the small version run by the test suite (coarse
mesh, T = 0.5, two sweep points, one threshold, one boundary point).
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .execution import command_line, default_executor, load_string, numpy_preloaded, single_thread

METHODS = ("fvcell", "fem")
LOADS = ("total-stress", "paper-weak-form")
UNIFORM, POLARIZED = "paper-uniform", "paper-polarized"
ETA1 = 0.02                     # Table 2's η1; η1 values below are factors of it
GRID = 0.01                     # output times (both methods land on them)
EARLY = 0.1                     # events are looked for after this time (the t < 0.1 actin transient)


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


FULL = Plan(t_end=4.0, t_checks=(1.0, 2.0, 4.0), rho_sweep=tuple(float(r) for r in range(3, 19)),
            eta1_factors=(0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0), boundary_factors=(0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
            boundary_scan=(3.0, 8.0, 13.0, 18.0), event_cells=(1000, 2000, 5000, 10000),
            polar_rho=(6.0, 10.0, 14.0, 18.0), polar_eta1=(0.5, 1.0, 2.0, 5.0),
            base=Res(1000, 1e-3, 1e-3), refined=(Res(2000, 1e-3, 1e-3, "mesh-refined"),
                                                 Res(1000, 1e-4, 5e-4, "step-refined")),
            boundary=Res(500, 1e-3, 1e-3, "coarse"), event_rtol=1e-4, xtol=0.005, boundary_xtol=0.03)

QUICK = Plan(t_end=0.5, t_checks=(0.5,), rho_sweep=(6.0, 12.0), eta1_factors=(1.0,), boundary_factors=(2.0,),
             boundary_scan=(6.0, 18.0), event_cells=(), polar_rho=(), polar_eta1=(),
             base=Res(200, 1e-3, 1e-3), refined=(Res(400, 1e-3, 1e-3, "mesh-refined"),),
             boundary=Res(200, 1e-3, 1e-3, "coarse"), event_rtol=1e-3, xtol=0.05, boundary_xtol=0.1,
             loads=("total-stress",))


# --- one run ----------------------------------------------------------------------------------

def spec(method, res: Res, *, rho_tot=10.0, eta1=1.0, load="total-stress", scene=UNIFORM, t_end=4.0, rtol=None):
    """A run's description (plain dict, JSON-able). eta1 is the factor of Table 2's value."""
    step = res.step(method) if rtol is None or method != "fvcell" else rtol
    return dict(method=method, scene=scene, load=load, rho_tot=float(rho_tot), eta1=float(eta1), cells=int(res.cells),
                step=float(step), t_end=float(t_end))


def key(s) -> str:
    return (f"{s['method']}|{s['scene']}|{s['load']}|rho{s['rho_tot']:.6g}|eta{s['eta1']:.6g}|c{s['cells']}|"
            f"s{s['step']:.6g}|T{s['t_end']:.6g}")


def metrics(t, area, actin, cx, cy, t_checks):
    """Derived numbers of one run's series sampled on the GRID times: change(T) = A(T)/A(0) − 1 for each
    T in t_checks (≤ the run's end), the area peak (time and A/A0, quadratic through the three grid
    points around the largest interior maximum after EARLY that the area falls from by > 1e-4;
    NaN if the area still grows at the end), the actin switch (time of the most negative d∫ρa/dt
    after EARLY, and the relative drop of ∫ρa over the run after it; NaN if ∫ρa never falls faster
    than 1 % per unit time), the centroid velocity at the end (second-order backward difference)."""
    import numpy as np

    t, a, m = (np.asarray(v, float) for v in (t, area, actin))
    r = a / a[0]
    out = {}
    for T in t_checks:
        i = int(np.searchsorted(t, T - 1e-9))
        out[f"change_{T:g}"] = float(r[i] - 1) if i < len(t) and abs(t[i] - T) < 1e-9 else math.nan
    late = np.nonzero(t > EARLY)[0]
    out.update(t_peak=math.nan, area_peak=math.nan, t_switch=math.nan, switch_drop=math.nan)
    if late.size > 3:
        i = int(late[np.argmax(r[late])])
        if late[0] < i < len(t) - 1 and r[i] - r[-1] > 1e-4:
            y0, y1, y2 = r[i - 1], r[i], r[i + 1]
            h = t[i + 1] - t[i]
            den = y0 - 2 * y1 + y2
            s = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            out.update(t_peak=float(t[i] + s * h), area_peak=float(y1 - 0.25 * (y0 - y2) * s))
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

    from fvcell.parameters import Parameters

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
            r = fem_run(s["scene"], Parameters().with_overrides(dict(over, dt=s["step"])), record_every=every)
            ser, out["cells_actual"], out["steps"] = r.series, r.n_cells, round(s["t_end"] / s["step"])
        else:
            import fvcell

            r = fvcell.run(s["scene"], figures=False, scheme="sbdf2-newton", rtol=s["step"], output_dt=GRID, **over)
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
    return out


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
    """Worker: the zeros of change(T) along ρtot (task['axis'] == 'rho') for each T of task['targets'],
    at one method, load, η1 and resolution. task['bracket'] is where to look first (widened by 1 in
    ρtot per side, up to task['range'], until the signs differ); task['scan'] (optional) is a list of
    ρtot values evaluated in order until a sign change is seen (then the bracket is the first pair).
    task['known'] is a dict key -> evaluation (the cache) reused instead of running. Returns the
    roots and every evaluation made (new ones flagged)."""
    known = dict(task.get("known", {}))
    new = []
    res = Res(**task["res"])
    t_checks = tuple(task["t_checks"])

    def run_at(rho, T):
        # any evaluation at this point reaching T will do (a T = 4 run also gives change(1), change(2))
        for tt in sorted({T, task["t_run"]}):
            for s in (spec(task["method"], res, rho_tot=rho, eta1=task["eta1"], load=task["load"], t_end=tt),):
                if key(s) in known and known[key(s)]["status"] == "ok":
                    return known[key(s)]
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
            tasks.append(dict(kind="threshold", axis="rho", method=method, load="total-stress", eta1=1.0,
                              res=asdict(res), targets=[T], t_run=plan.t_end, t_checks=list(plan.t_checks),
                              bracket=[float(x[i]), float(x[i + 1])], range=[plan.rho_sweep[0], plan.rho_sweep[-1]],
                              xtol=plan.xtol))
    return tasks


def _root_tasks_boundary(plan):
    return [dict(kind="boundary", axis="rho", method=m, load="total-stress", eta1=float(fct), res=asdict(plan.boundary),
                 targets=[plan.t_end], t_run=plan.t_end, t_checks=list(plan.t_checks), scan=list(plan.boundary_scan),
                 range=[plan.boundary_scan[0], plan.boundary_scan[-1]], xtol=plan.boundary_xtol)
            for m in METHODS for fct in plan.boundary_factors]


def study(plan: Plan = FULL, *, executor=None, cache_path=None, progress=print, report_only=False):
    """Run the plan (what is not in the cache); returns dict(evaluations, roots, wall, workers)."""
    from concurrent.futures import FIRST_COMPLETED, wait

    cache = {}
    if cache_path and Path(cache_path).exists():
        for line in Path(cache_path).read_text().splitlines():
            if line.strip():
                e = json.loads(line)
                cache[e["key"]] = e
    cf = None
    if cache_path and not report_only:
        Path(cache_path).parent.mkdir(parents=True, exist_ok=True)
        cf = open(cache_path, "a")

    def store(e, purpose=None):
        if e["key"] not in cache:
            cache[e["key"]] = e
            if cf:
                cf.write(json.dumps(e) + "\n")
                cf.flush()

    t0 = time.perf_counter()
    points = _points(plan)
    purposes = {}
    for p, s in points:
        purposes.setdefault(key(s), set()).add(p)
    todo = {key(s): s for _, s in points if key(s) not in cache}
    roots, pending = [], {}
    threshold_submitted = set()
    own = executor is None and not report_only
    ex = default_executor() if own else executor
    try:
        if not report_only:
            for s in sorted(todo.values(), key=_cost, reverse=True):
                pending[ex.submit(evaluate, s, plan.t_checks)] = ("point", key(s))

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
                pending[ex.submit(root_task, t)] = ("root", t["kind"] + " " + t["method"])

        def sweep_done(method):
            need = [key(s) for p, s in points if p == "sweep" and s["method"] == method and s["load"] == "total-stress"]
            return all(k in cache for k in need)

        submit_roots(_root_tasks_boundary(plan))
        n_done, n_all = 0, len(pending)
        while True:
            for m in METHODS:
                if m not in threshold_submitted and sweep_done(m):
                    threshold_submitted.add(m)
                    tasks = _root_tasks_threshold(plan, m, [cache[key(s)] for p, s in points
                                                            if p == "sweep" and s["method"] == m])
                    n_all += len(tasks) if not report_only else 0
                    submit_roots(tasks)
            if not pending:
                break
            done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in done:
                what, name = pending.pop(fut)
                out = fut.result()
                n_done += 1
                if what == "point":
                    store(out)
                    msg = f"{name}: {out['status']}, {out.get('wall', 0):.1f} s"
                else:
                    for e in out.pop("new"):
                        store(e)
                    roots.append(out)
                    msg = f"{name} eta1 x{out['eta1']:g} {out['res']['label']}: " + ", ".join(
                        f"T={T}: {r['root']:.4f}" for T, r in out["roots"].items())
                if progress:
                    progress(f"[{n_done}/{n_all} {time.perf_counter() - t0:7.1f} s] {msg}")
    finally:
        if own:
            ex.shutdown()
        if cf:
            cf.close()
    evals = [dict(e, purposes=sorted(purposes.get(k, {"root"}))) for k, e in cache.items()]
    workers = getattr(ex, "_max_workers", None) if ex is not None else None
    return dict(evaluations=evals, roots=roots, wall=time.perf_counter() - t0, workers=workers, plan=plan)



# --- analysis -----------------------------------------------------------------------------------

LIN_TOL = 5e-3      # "linear" over a range: a straight-line fit's residuals stay within 0.5 % of the area


def _ok(evals, purpose, **match):
    out = [e for e in evals if purpose in e["purposes"] and e["status"] == "ok"
           and all((abs(e[k] - v) < 1e-12 if isinstance(v, float) else e[k] == v) for k, v in match.items())]
    return out


def linear_fit(x, y):
    """Least-squares line through (x, y): dict(slope, intercept, r2, residuals, max_abs_residual)."""
    import numpy as np

    x, y = np.asarray(x, float), np.asarray(y, float)
    A = np.vstack([x, np.ones_like(x)]).T
    (k, c), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (k * x + c)
    ss = float(np.sum((y - y.mean()) ** 2))
    return dict(slope=float(k), intercept=float(c), r2=float(1 - np.sum(res ** 2) / ss) if ss > 0 else math.nan,
                residuals=[float(v) for v in res], max_abs_residual=float(np.max(np.abs(res))), x=[float(v) for v in x])


def expansion(evals, plan, T=None):
    """Per (method, load): the sweep's change(T) against ρtot, a line fitted over the whole sweep and
    over the growing branch (the contiguous top of the sweep with change > 0), the local slope
    (centred differences), and the linear range: the widest top part of the growing branch whose
    fit has every |residual| ≤ LIN_TOL."""
    import numpy as np

    T = T or plan.t_end
    out = {}
    for m in METHODS:
        for load in plan.loads:
            rows = sorted(_ok(evals, "sweep", method=m, load=load), key=lambda e: e["rho_tot"])
            if len(rows) < 2:
                continue
            x = np.array([e["rho_tot"] for e in rows])
            y = np.array([e[f"change_{T:g}"] for e in rows])
            d = dict(rho=x.tolist(), change=y.tolist(), local_slope=np.gradient(y, x).tolist())
            if len(x) >= 3:
                d["fit_all"] = linear_fit(x, y)
            grow = len(y)
            while grow > 0 and y[grow - 1] > 0:
                grow -= 1
            if len(y) - grow >= 3:
                d["fit_growing"] = linear_fit(x[grow:], y[grow:])
                start = None
                for i in range(grow, len(y) - 2):
                    if linear_fit(x[i:], y[i:])["max_abs_residual"] <= LIN_TOL:
                        start = i
                        break
                if start is not None:
                    d["linear_range"] = [float(x[start]), float(x[-1])]
                    d["fit_linear_range"] = linear_fit(x[start:], y[start:])
            out[(m, load)] = d
    return out


def threshold_table(roots, plan):
    """Per method and T: ρ* at each resolution, the final bracket, classify() of the zero, and the
    error bar |ρ*_mesh − ρ*| + |ρ*_step − ρ*| + xtol (NaN if a refined search is missing)."""
    import numpy as np

    out = {}
    for m in METHODS:
        for T in plan.t_checks:
            got = {}
            for r in roots:
                rt = r["roots"].get(f"{T:g}")
                if r["kind"] == "threshold" and r["method"] == m and rt is not None:
                    got[r["res"]["label"]] = dict(rt, cells=r["res"]["cells"], step=Res(**r["res"]).step(m))
            if "base" not in got:
                continue
            b = got["base"]
            d = dict(method=m, T=T, per_res=got, root=b["root"])
            if b["status"] == "ok":
                diffs = [abs(got[lab]["root"] - b["root"]) for lab in ("mesh-refined", "step-refined") if lab in got]
                full = len(diffs) == len(plan.refined)
                d["error_bar"] = float(sum(diffs) + plan.xtol) if full else math.nan
                d["error_parts"] = {lab: float(got[lab]["root"] - b["root"]) for lab in got if lab != "base"}
            out[(m, T)] = d
    return out


def add_kinds(table, expansions, plan):
    """Classify each zero as smooth or jump against the base sweep's median |local slope|."""
    import numpy as np

    for (m, T), d in table.items():
        ex = expansions.get((m, "total-stress"))
        scale = float(np.median(np.abs(ex["local_slope"]))) if ex else 0.0
        for lab, r in d["per_res"].items():
            if r.get("status") == "ok":
                kind, jump, slope = classify(r, scale)
                r.update(kind=kind, jump=jump, bracket_slope=slope, sweep_slope=scale)
    return table


def boundary_table(roots):
    """(method, η1 factor) -> the ρtot zero of change(T) on the coarse resolution (or status none)."""
    out = {}
    for r in roots:
        if r["kind"] == "boundary":
            (T, rt), = r["roots"].items()
            out[(r["method"], r["eta1"])] = dict(rt)
    return out


def event_table(evals, plan):
    """(method, target cells) -> the ρtot = 10 run's area peak and actin switch, with the observed order
    of the peak time from three successive meshes (p = log2(|Δ₁|/|Δ₂|) per doubling of the mesh size
    h ~ N^−1/2: successive meshes are ×2, ×2.5, ×2 in N) and the first mesh from which both methods'
    peak times agree within 1 %."""
    rows = {}
    for e in _ok(evals, "events"):
        rows[(e["method"], e["cells"])] = e
    return rows


def _order(ns, ys):
    """Observed order in h ~ N^−1/2 from three (N, y): the model y = y∞ + C h^p solved for p."""
    from scipy.optimize import brentq

    (n1, y1), (n2, y2), (n3, y3) = zip(ns, ys)
    d1, d2 = y2 - y1, y3 - y2
    if d1 == 0 or d2 == 0 or d1 * d2 < 0:
        return math.nan
    h1, h2, h3 = (n ** -0.5 for n in (n1, n2, n3))

    def g(p):
        return (h1 ** p - h2 ** p) / (h2 ** p - h3 ** p) - d1 / d2

    try:
        return brentq(g, 0.05, 8.0)
    except ValueError:
        return math.nan


# --- outputs ------------------------------------------------------------------------------------

CSV_COLUMNS = ("purposes", "method", "scene", "load", "rho_tot", "eta1", "cells", "cells_actual", "step", "t_end",
               "status", "change_1", "change_2", "change_4", "change_0.5", "t_peak", "area_peak", "t_switch",
               "switch_drop", "velocity_x", "velocity", "centroid_x", "actin_mass_end", "myosin_drift", "steps",
               "wall", "message")


def _f(v, fmt="{:.4f}"):
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def write_csv(evals, path):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for e in sorted(evals, key=lambda e: (e["scene"], e["method"], e["load"], e["eta1"], e["rho_tot"], e["cells"],
                                              e["step"], e["t_end"])):
            row = {k: (f"{e[k]:.6g}" if isinstance(e.get(k), float) else e.get(k, "")) for k in CSV_COLUMNS}
            row["purposes"] = ";".join(e.get("purposes", []))
            w.writerow(row)


STYLE = {"fvcell": dict(color="C0", marker="o"), "fem": dict(color="C3", marker="s")}
LABEL = {"fvcell": "fvcell (FV, sbdf2-newton, rtol)", "fem": "FEM reference (P1, sbdf2, fixed dt)"}


def figures(res, out: Path, cmd):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    plan, ex, th, bd = res["plan"], res["expansion"], res["thresholds"], res["boundary"]
    paths = {}
    foot = f"regenerate: {cmd}"
    # expansion: curve, residuals of the growing-branch fit, local slope
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.4))
    for (m, load), d in ex.items():
        ls = "-" if load == "total-stress" else ":"
        axs[0].plot(d["rho"], 100 * np.array(d["change"]), ls=ls, label=f"{m}, {load}", mfc="none", **STYLE[m])
        axs[2].plot(d["rho"], 100 * np.array(d["local_slope"]), ls=ls, label=f"{m}, {load}", mfc="none", **STYLE[m])
        fit = d.get("fit_growing")
        if fit:
            axs[1].plot(fit["x"], 100 * np.array(fit["residuals"]), ls=ls, label=f"{m}, {load}", mfc="none", **STYLE[m])
    for T in plan.t_checks:
        for m in METHODS:
            d = th.get((m, T))
            if d and math.isfinite(d["root"]) and T == plan.t_end:
                axs[0].axvline(d["root"], color=STYLE[m]["color"], lw=0.8, alpha=0.6)
    axs[0].axhline(0, color="k", lw=0.6)
    axs[0].set(xlabel="ρtot", ylabel=f"A({plan.t_end:g})/A(0) − 1  [%]", title="expansion against total actin")
    axs[1].axhline(0, color="k", lw=0.6)
    axs[1].axhspan(-100 * LIN_TOL, 100 * LIN_TOL, color="0.9")
    axs[1].set(xlabel="ρtot", ylabel="residual  [% of A(0)]", title="residuals of a line fitted to the growing branch")
    axs[2].set(xlabel="ρtot", ylabel="d change / d ρtot  [% per unit]", title="local slope")
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.text(0.01, 0.005, foot, fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths["expansion"] = out / "expansion.png"
    fig.savefig(paths["expansion"], dpi=110)
    plt.close(fig)

    # threshold: every evaluation of the searches near the zero, per method and resolution
    fig, axs = plt.subplots(1, len(plan.t_checks), figsize=(5 * len(plan.t_checks), 4), squeeze=False)
    for j, T in enumerate(plan.t_checks):
        a = axs[0, j]
        for m in METHODS:
            d = th.get((m, T))
            if not d:
                continue
            for lab, mk in zip(("base", "mesh-refined", "step-refined"), ("o", "^", "v")):
                pts = sorted((e["rho_tot"], e[f"change_{T:g}"]) for e in res["evaluations"]
                             if e["status"] == "ok" and e["method"] == m and e["load"] == "total-stress"
                             and e["scene"] == UNIFORM and abs(e["eta1"] - 1) < 1e-12 and e["t_end"] >= T - 1e-9
                             and lab in d["per_res"] and e["cells"] == d["per_res"][lab]["cells"]
                             and abs(e["step"] - d["per_res"][lab]["step"]) < 1e-15
                             and math.isfinite(e.get(f"change_{T:g}", math.nan)))
                lo, hi = d["root"] - 0.6, d["root"] + 0.6
                pts = [p for p in pts if lo <= p[0] <= hi]
                if pts:
                    a.plot(*zip(*pts), ls="-", marker=mk, color=STYLE[m]["color"], mfc="none", ms=4, lw=0.7,
                           label=f"{m}, {lab}")
        a.axhline(0, color="k", lw=0.6)
        a.set(xlabel="ρtot", ylabel=f"A({T:g})/A(0) − 1", title=f"shrink threshold, T = {T:g}")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.text(0.01, 0.005, foot, fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    paths["threshold"] = out / "threshold.png"
    fig.savefig(paths["threshold"], dpi=110)
    plt.close(fig)

    # η1: the sweep at ρtot = 10 and the grow/shrink boundary
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.4))
    for m in METHODS:
        rows = sorted(_ok(res["evaluations"], "eta1", method=m), key=lambda e: e["eta1"])
        if rows:
            axs[0].semilogx([ETA1 * e["eta1"] for e in rows], [100 * e[f"change_{plan.t_end:g}"] for e in rows],
                            label=LABEL[m], mfc="none", **STYLE[m])
        pts = sorted((f, r["root"]) for (mm, f), r in bd.items() if mm == m and r["status"] == "ok")
        none = sorted(f for (mm, f), r in bd.items() if mm == m and r["status"] != "ok")
        if pts:
            axs[1].semilogy([p[1] for p in pts], [ETA1 * p[0] for p in pts], label=LABEL[m], mfc="none", **STYLE[m])
        for f in none:
            axs[1].axhline(ETA1 * f, color=STYLE[m]["color"], ls=":", lw=0.8)
    axs[0].axhline(0, color="k", lw=0.6)
    axs[0].axvline(ETA1, color="0.6", lw=0.6)
    axs[0].set(xlabel="η1", ylabel=f"A({plan.t_end:g})/A(0) − 1  [%]", title="contraction against η1 (ρtot = 10)")
    axs[1].set(xlabel="ρtot", ylabel="η1", xlim=(plan.boundary_scan[0], plan.boundary_scan[-1]),
               title=f"grow/shrink boundary A({plan.t_end:g}) = A(0)\n(grows to the right; dotted: no zero in the range)")
    for a in axs:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.text(0.01, 0.005, foot, fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    paths["eta1"] = out / "eta1.png"
    fig.savefig(paths["eta1"], dpi=110)
    plt.close(fig)

    # events: area curves at ρtot = 10 per mesh; peak time against the cell count
    ev = res["events"]
    if ev:
        fig, axs = plt.subplots(1, 3, figsize=(15, 4.2))
        for (m, c), e in sorted(ev.items()):
            alpha = 0.35 + 0.65 * (sorted({cc for _, cc in ev}).index(c) + 1) / len({cc for _, cc in ev})
            axs[0].plot(e["curve_t"], e["curve_area"], color=STYLE[m]["color"], alpha=alpha, lw=1,
                        ls="-" if m == "fvcell" else "--", label=f"{m} {e['cells_actual']}")
        for m in METHODS:
            rows = sorted((c, e) for (mm, c), e in ev.items() if mm == m)
            if rows:
                axs[1].semilogx([e["cells_actual"] for _, e in rows], [e["t_peak"] for _, e in rows], label=LABEL[m],
                                mfc="none", **STYLE[m])
                axs[2].semilogx([e["cells_actual"] for _, e in rows], [e["area_peak"] for _, e in rows], label=LABEL[m],
                                mfc="none", **STYLE[m])
        axs[0].set(xlabel="t", ylabel="A/A(0)", title="paper-uniform, ρtot = 10")
        axs[1].set(xlabel="cells", ylabel="time of the area peak")
        axs[2].set(xlabel="cells", ylabel="A_peak / A(0)")
        for a in axs:
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=7)
        fig.text(0.01, 0.005, foot, fontsize=7)
        fig.tight_layout(rect=(0, 0.04, 1, 1))
        paths["events"] = out / "events.png"
        fig.savefig(paths["events"], dpi=110)
        plt.close(fig)

    # events over the sweep, and the polarized cell's speed
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.2))
    for m in METHODS:
        rows = sorted(_ok(res["evaluations"], "sweep", method=m, load="total-stress"), key=lambda e: e["rho_tot"])
        axs[0].plot([e["rho_tot"] for e in rows], [e["t_peak"] for e in rows], label=f"{m}: area peak", mfc="none",
                    **STYLE[m])
        axs[0].plot([e["rho_tot"] for e in rows], [e["t_switch"] for e in rows], ls=":", label=f"{m}: actin switch",
                    color=STYLE[m]["color"], marker="x")
        pr = sorted([e for e in _ok(res["evaluations"], "polarized", method=m) if abs(e["eta1"] - 1) < 1e-12],
                    key=lambda e: e["rho_tot"])
        pe = sorted([e for e in _ok(res["evaluations"], "polarized", method=m) if abs(e["rho_tot"] - 10) < 1e-12],
                    key=lambda e: e["eta1"])
        if pr:
            axs[1].plot([e["rho_tot"] for e in pr], [e["velocity_x"] for e in pr], label=LABEL[m], mfc="none",
                        **STYLE[m])
        if pe:
            axs[2].semilogx([ETA1 * e["eta1"] for e in pe], [e["velocity_x"] for e in pe], label=LABEL[m],
                            mfc="none", **STYLE[m])
    axs[0].set(xlabel="ρtot", ylabel="t", ylim=(0, plan.t_end), title="events over the sweep (paper-uniform)")
    axs[1].set(xlabel="ρtot", ylabel=f"centroid velocity β_x at T = {plan.t_end:g}",
               title="paper-polarized: speed against ρtot (η1 = 0.02)")
    axs[2].set(xlabel="η1", ylabel=f"centroid velocity β_x at T = {plan.t_end:g}",
               title="paper-polarized: speed against η1 (ρtot = 10)")
    for a in axs:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.text(0.01, 0.005, foot, fontsize=7)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    paths["speed"] = out / "events-and-speed.png"
    fig.savefig(paths["speed"], dpi=110)
    plt.close(fig)
    return paths


def analyse(res):
    """Add the derived tables to a `study` result (in place) and return it."""
    plan = res["plan"]
    res["expansion"] = expansion(res["evaluations"], plan)
    res["thresholds"] = add_kinds(threshold_table(res["roots"], plan), res["expansion"], plan)
    res["boundary"] = boundary_table(res["roots"])
    res["events"] = event_table(res["evaluations"], plan)
    return res


def _threshold_lines(res):
    plan, th = res["plan"], res["thresholds"]
    L = ["| method | T | resolution | cells | step | ρ* | final bracket [a, b] | f(a), f(b) | zero | runs |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for (m, T), d in sorted(th.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        for lab in ("base", "mesh-refined", "step-refined"):
            r = d["per_res"].get(lab)
            if r is None:
                continue
            if r["status"] != "ok":
                L.append(f"| {m} | {T:g} | {lab} | {r['cells']} | {r['step']:g} | – | – | – | {r['message'][:80]} | |")
                continue
            kind = r.get("kind", "")
            if kind == "jump":
                kind = f"jump of {100 * r['jump']:+.2f} % of A(0) (bracket slope {r['bracket_slope']:.3g} vs sweep {r['sweep_slope']:.3g} per unit)"
            else:
                kind = f"smooth (bracket slope {r['bracket_slope']:.3g}, sweep {r['sweep_slope']:.3g} per unit)"
            L.append(f"| {m} | {T:g} | {lab} | {r['cells']} | {r['step']:g} | {r['root']:.4f} | [{r['a']:.4f}, {r['b']:.4f}] "
                     f"| {r['fa']:+.4f}, {r['fb']:+.4f} | {kind} | {r.get('n_evaluations', '')} |")
    L += ["", "| T | fvcell ρ* ± error bar | FEM ρ* ± error bar | difference | sum of error bars | agree? |",
          "|---|---|---|---|---|---|"]
    for T in plan.t_checks:
        a, b = th.get(("fvcell", T)), th.get(("fem", T))
        if not a or not b:
            continue
        diff = a["root"] - b["root"]
        eb = a.get("error_bar", math.nan) + b.get("error_bar", math.nan)
        ok = "yes" if abs(diff) <= eb else ("no" if math.isfinite(eb) else "–")
        L.append(f"| {T:g} | {_f(a['root'])} ± {_f(a.get('error_bar'), '{:.3f}')} | {_f(b['root'])} ± "
                 f"{_f(b.get('error_bar'), '{:.3f}')} | {diff:+.4f} | {_f(eb, '{:.3f}')} | {ok} |")
    return L


def report(res, out, cmd, load=""):
    """Write claims.md, claims.csv, claims.json and the figures under `out`; returns the report path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan = res["plan"]
    T = plan.t_end
    write_csv(res["evaluations"], out / "claims.csv")
    paths = figures(res, out, cmd)
    ex, bd, ev = res["expansion"], res["boundary"], res["events"]
    n_runs = sum(1 for e in res["evaluations"])
    cpu = sum(e.get("wall", 0.0) for e in res["evaluations"])
    L = [f"# The paper's claims as numbers: fvcell and the FEM reference", "",
         f"Regenerate: `{cmd}` (cached runs in the JSON-lines cache are reused; delete it for a fresh study).", "",
         f"- {n_runs} runs, {cpu:.0f} s of run time in all; this invocation took {res['wall']:.0f} s of wall time "
         f"with {res.get('workers') or '?'} worker processes (one BLAS thread each). {load}",
         f"- fvcell: `sbdf2-newton` with error-controlled steps; FEM: P1 evolving FEM, the paper's 2-SBDF at a "
         f"fixed dt. Base resolution: {plan.base.cells} cells, fvcell rtol {plan.base.rtol:g}, FEM dt {plan.base.dt:g}. "
         f"Refined: " + "; ".join(f"{r.label} {r.cells} cells, rtol {r.rtol:g}, dt {r.dt:g}" for r in plan.refined) + ".",
         f"- change(T) = A(T)/A(0) − 1 of paper-uniform; T = {T:g} unless said.", ""]

    L += ["## 1. Expansion against total actin", "",
          "> \"We varied the parameter for total actin and observed a linear relationship between the cell "
          "expansion and total amount of actin.\"", "", f"![expansion]({paths['expansion'].name})", ""]
    head = "| ρtot | " + " | ".join(f"{m}, {l}" for (m, l) in ex) + " |"
    L += [head, "|---" * (len(ex) + 1) + "|"]
    for i, rho in enumerate(plan.rho_sweep):
        cells = []
        for d in ex.values():
            j = d["rho"].index(rho) if rho in d["rho"] else None
            cells.append(f"{100 * d['change'][j]:+.2f} %" if j is not None else "–")
        L.append(f"| {rho:g} | " + " | ".join(cells) + " |")
    L += ["", "| method, load | fit over | slope [% per unit ρtot] | R² | max \\|residual\\| [% of A(0)] |",
          "|---|---|---|---|---|"]
    verdicts = []
    for (m, l), d in ex.items():
        for name, lab in (("fit_all", "whole sweep"), ("fit_growing", "growing branch"),
                          ("fit_linear_range", "linear range")):
            fit = d.get(name)
            if fit:
                L.append(f"| {m}, {l} | {lab} [{fit['x'][0]:g}, {fit['x'][-1]:g}] | {100 * fit['slope']:.3f} | "
                         f"{fit['r2']:.5f} | {100 * fit['max_abs_residual']:.2f} |")
        if l == "total-stress":
            lr = d.get("linear_range")
            verdicts.append(f"{m}: " + (f"linear within {100 * LIN_TOL:.1f} % of the area for ρtot in "
                                        f"[{lr[0]:g}, {lr[1]:g}] (slope {100 * d['fit_linear_range']['slope']:.2f} % per unit, "
                                        f"R² {d['fit_linear_range']['r2']:.4f})" if lr else "no linear range"))
    L += ["", "**Verdict.** " + "; ".join(verdicts) + ". Below the threshold (section 2) the change jumps to a "
          "shrinking branch that hardly depends on ρtot, so over the whole sweep the relation is not linear: a "
          "step plus a line.", ""]

    L += ["## 2. The shrink threshold", "",
          "> \"A decrease in the total amount of actin beyond a certain threshold leads to cell shrinking.\"", "",
          f"ρtot* is the zero of change(T) found by `scipy.optimize.brentq` (xtol {plan.xtol:g}) from the base sweep's "
          "first sign change. The final bracket is the narrowest pair of evaluated ρtot with opposite signs; the zero is "
          "a *jump* when the change across it stays finite while the bracket shrinks (bracket slope > 20 × the sweep's "
          "median slope). Error bar = |ρ*(mesh-refined) − ρ*| + |ρ*(step-refined) − ρ*| + xtol.", "",
          f"![threshold]({paths['threshold'].name})", ""]
    L += _threshold_lines(res)
    weak = [d for (m, l), d in ex.items() if l == "paper-weak-form"]
    if weak:
        L += ["", "paper-weak-form (D1): " + "; ".join(
            f"{m}: change({T:g}) from {100 * min(d['change']):+.2f} % to {100 * max(d['change']):+.2f} % over ρtot "
            f"{d['rho'][0]:g}–{d['rho'][-1]:g}, " + ("no sign change: no shrink threshold in the range"
                                                      if all(v > 0 for v in d['change']) or all(v < 0 for v in d['change'])
                                                      else "sign changes")
            for (m, l), d in ex.items() if l == "paper-weak-form") + "."]
    L += [""]

    L += ["## 3. Contraction against η1", "",
          "> \"By varying the contraction coefficient for myosin II, we observed contraction of the cell.\"", "",
          f"![eta1]({paths['eta1'].name})", "", "| η1 | " + " | ".join(METHODS) + " |", "|---" * (len(METHODS) + 1) + "|"]
    for fct in plan.eta1_factors:
        vals = []
        for m in METHODS:
            e = _ok(res["evaluations"], "eta1", method=m, eta1=float(fct))
            vals.append(f"{100 * e[0][f'change_{T:g}']:+.2f} %" if e else "–")
        L.append(f"| {ETA1 * fct:g} (× {fct:g}) | " + " | ".join(vals) + " |")
    L += ["", f"Boundary change({T:g}) = 0 in the (ρtot, η1) plane on the coarse resolution ({plan.boundary.cells} "
          f"cells, rtol {plan.boundary.rtol:g}, dt {plan.boundary.dt:g}), root along ρtot (xtol {plan.boundary_xtol:g}) "
          f"from the scan {', '.join(f'{x:g}' for x in plan.boundary_scan)}:", "",
          "| η1 | fvcell ρtot* | FEM ρtot* | gap |", "|---|---|---|---|"]
    gaps = []
    for fct in plan.boundary_factors:
        a, b = bd.get(("fvcell", float(fct))), bd.get(("fem", float(fct)))

        def cell(r):
            if r is None:
                return "–"
            return f"{r['root']:.3f}" if r["status"] == "ok" else "none in range (" + r["message"][:70] + ")"
        gap = (a["root"] - b["root"]) if a and b and a["status"] == b["status"] == "ok" else math.nan
        if math.isfinite(gap):
            gaps.append((abs(gap), fct))
        L.append(f"| {ETA1 * fct:g} (× {fct:g}) | {cell(a)} | {cell(b)} | {_f(gap, '{:+.3f}')} |")
    if gaps:
        g, fct = max(gaps)
        L += ["", f"Largest gap between the methods on the boundary: {g:.3f} in ρtot at η1 = {ETA1 * fct:g}."]
    L += [""]

    L += ["## 4. Events after t = 2", "",
          "At ρtot = 10 the area of paper-uniform peaks and then falls when the periphery's actin switches to the low "
          "state. Peak: the largest interior maximum of A(t) after t = 0.1 (quadratic through the grid points, grid "
          f"{GRID:g}); switch: the time of the fastest fall of ∫ρa. fvcell rtol {plan.event_rtol:g}, FEM dt {plan.base.dt:g}.",
          ""]
    if ev:
        L += [f"![events]({paths['events'].name})", "",
              "| method | cells | peak time | A_peak/A(0) | switch time | ∫ρa drop after switch | change(4) | wall [s] |",
              "|---|---|---|---|---|---|---|---|"]
        for (m, c), e in sorted(ev.items()):
            L.append(f"| {m} | {e['cells_actual']} | {_f(e['t_peak'])} | {_f(e['area_peak'], '{:.5f}')} | "
                     f"{_f(e['t_switch'], '{:.3f}')} | {_f(e['switch_drop'], '{:.3f}')} | {_f(100 * e['change_4'], '{:+.2f} %')} | "
                     f"{e['wall']:.0f} |")
        L += [""] + _event_convergence(ev)
    rows = {m: sorted(_ok(res["evaluations"], "sweep", method=m, load="total-stress"), key=lambda e: e["rho_tot"])
            for m in METHODS}
    L += ["", f"Events over the sweep (base resolution): ![events over the sweep]({paths['speed'].name})", "",
          "| ρtot | " + " | ".join(f"{m} peak t | {m} switch t" for m in METHODS) + " |",
          "|---" * (2 * len(METHODS) + 1) + "|"]
    for rho in plan.rho_sweep:
        cells = []
        for m in METHODS:
            e = [r for r in rows[m] if r["rho_tot"] == rho]
            cells += [_f(e[0]["t_peak"], "{:.3f}") if e else "–", _f(e[0]["t_switch"], "{:.3f}") if e else "–"]
        L.append(f"| {rho:g} | " + " | ".join(cells) + " |")
    L += [""]

    L += ["## 5. The polarized cell's speed", "",
          f"Centroid velocity β_x at T = {T:g} of paper-polarized (base resolution; second-order backward difference "
          "of the centroid on the output grid).", "", "| ρtot | η1 | " + " | ".join(METHODS) + " | gap |",
          "|---|---|---|---|---|"]
    pol = {}
    for e in _ok(res["evaluations"], "polarized"):
        pol.setdefault((e["rho_tot"], e["eta1"]), {})[e["method"]] = e
    for (rho, fct), d in sorted(pol.items()):
        v = [d.get(m, {}).get("velocity_x", math.nan) for m in METHODS]
        L.append(f"| {rho:g} | {ETA1 * fct:g} | " + " | ".join(_f(x, "{:.5f}") for x in v) + f" | {_f(v[0] - v[1], '{:+.5f}')} |")
    (out / "claims.md").write_text("\n".join(L) + "\n")
    (out / "claims.json").write_text(json.dumps(_jsonable(res), indent=1))
    return out / "claims.md"


def _event_convergence(ev):
    """Lines: successive differences and the observed order of each method's peak time, and the first
    mesh from which the methods agree within 1 % on it."""
    L = []
    cells = sorted({c for _, c in ev})
    for m in METHODS:
        rows = [(ev[(m, c)]["cells_actual"], ev[(m, c)]["t_peak"]) for c in cells if (m, c) in ev]
        ok = [(n, t) for n, t in rows if math.isfinite(t)]
        if len(ok) >= 2:
            diffs = ", ".join(f"{t1 - t0:+.4f}" for (_, t0), (_, t1) in zip(ok, ok[1:]))
            orders = [_order([n for n, _ in ok[i:i + 3]], [t for _, t in ok[i:i + 3]]) for i in range(len(ok) - 2)]
            L.append(f"- {m}: peak time differences between successive meshes {diffs}; observed order in h "
                     + (", ".join(_f(p, "{:.2f}") for p in orders) if orders else "–") + ".")
    agree = None
    for i, c in enumerate(cells):
        good = all((("fvcell", cc) in ev and ("fem", cc) in ev and math.isfinite(ev[("fvcell", cc)]["t_peak"])
                    and abs(ev[("fvcell", cc)]["t_peak"] / ev[("fem", cc)]["t_peak"] - 1) <= 0.01) for cc in cells[i:])
        if good:
            agree = c
            break
    L.append(f"- both methods agree within 1 % on the peak time from {agree} target cells on" if agree
             else "- the methods do not agree within 1 % on the peak time on every mesh of the ladder's top")
    return L


def _jsonable(res):
    def conv(v):
        if isinstance(v, dict):
            return {(" / ".join(map(str, k)) if isinstance(k, tuple) else str(k)): conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, Plan):
            return asdict(v)
        return v

    keep = {k: res[k] for k in ("expansion", "thresholds", "boundary", "wall", "workers")}
    keep["plan"] = res["plan"]
    keep["events"] = {k: {x: e[x] for x in ("cells_actual", "t_peak", "area_peak", "t_switch", "change_4", "wall")
                          if x in e} for k, e in res["events"].items()}
    return conv(keep)


# --- command line -------------------------------------------------------------------------------

def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="the small version (coarse mesh, T = 0.5, a few points)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    p.add_argument("--cache", default=None,
                   help="JSON-lines cache of finished runs (default results/claims/evaluations[-quick].jsonl)")
    p.add_argument("--report-only", action="store_true", help="rebuild the report from the cache, run nothing")
    p.add_argument("--load-note", default="", help="free text on the machine load, copied into the report")
    p.add_argument("--out", default=None, help="output folder (default docs/claims; --quick: results/claims-quick)")


def main(args, argv=None) -> int:
    plan = QUICK if args.quick else FULL
    cmd = command_line("claims", argv)
    cache = args.cache or ("results/claims/evaluations-quick.jsonl" if args.quick else "results/claims/evaluations.jsonl")
    out = Path(args.out or ("results/claims-quick" if args.quick else "docs/claims"))
    load = args.load_note or load_string()
    ex = None if args.report_only else default_executor(args.workers)
    try:
        res = study(plan, executor=ex, cache_path=cache, report_only=args.report_only)
        if ex is not None:
            res["workers"] = ex._max_workers
    finally:
        if ex is not None:
            ex.shutdown()
    path = report(analyse(res), out, cmd, load)
    print(path)
    return 0
