"""Work-precision study: error of the area and actin-mass curves against wall time, fvcell and the FEM reference.

    python -m validation work-precision [SCENE ...] [--cells 500 1000 ...] [--dt 4e-3 ...] [--full]
                                        [--repeats 3] [--repeat-budget 60] [--workers 2] [--quick] [--out DIR]

Runs (`cases`): for each scene (default paper-uniform on [0, 1], paper-polarized on [0, 0.5]) and each
method — `fvcell` (the paper's 2-SBDF, `sbdf2`), `fvcell-stiff` (`sbdf2-stiff`: decay and G-actin
coupling implicit) and `fem` (validation.reference, P1 evolving FEM, the paper's 2-SBDF) — a ladder of
mesh sizes (target 500 … 20 000 cells) and time steps (4e-3 … 2.5e-4). `fvcell-stiff` also takes the
steps only it can take (2e-2, 1e-2, 5e-3) and none below 1e-3 (there it is sbdf2's twin). Without
--full, meshes of 5 000 cells and more are run only at dt ≥ 2e-3 (`fvcell-stiff`: 2e-2, 1e-2, 4e-3):
the full dt sweeps on the coarser meshes show that the time-step error of the area is far below the
spatial error there (the report prints the measured size), so a smaller step on a fine mesh only
costs more. A run that stops (StepFailure / RuntimeError: e.g. sbdf2 beyond its stability limit) is
a row with status "failed" and its message; it is left out of the figure.

Cost: wall time of the time loop (mesh generation excluded, the same for both methods), the fastest of
up to `repeats` repeats, repeating only while the case's total time stays under `repeat_budget`
seconds (so the many cheap runs get the full number of repeats and the 20 000-cell runs one or two;
the CSV says how many). One thread: the worker processes get OMP_NUM_THREADS=1 (and the OpenBLAS, MKL,
vecLib, numexpr equivalents) before numpy is imported (spawned processes, environment set in the
parent for the executor's lifetime and again by the worker initializer); each row records the
setting it saw. This matters: multithreaded OpenBLAS level-1 calls on a busy 2-core machine made
fvcell's BiCGSTAB transport solve 40× slower at 20 000 cells (3 s a step instead of 0.09 s).

Error: on the times t = 0.02 k of the window (steps of every run), max_t |q̂(t) − q̂_ref(t)| / |q̂_ref(t)|
for q = area and actin mass, q̂ = q(t)/q(0) (`_normalised`: the initial polygon's area deficit, common to
both methods, would otherwise be the whole area error; the raw errors are in the CSV). Reference: Richardson extrapolation in the mesh size of each method
separately, from its three finest meshes at dt = 2e-3 (model q_N = q_∞ + C N^(−s), one s per
quantity fitted to the max-norm differences), then the mean of the two extrapolations. The FV and FEM
extrapolations are independent (no shared numerical code), so their gap δ (reported) bounds the
reference's own error; errors below ~δ are not resolved. The finest run alone would not do: at
20 000 cells the area is still ~5e-5 off, the size of the smallest errors of interest (1e-4). The
time-step error at dt = 2e-3 is estimated from the coarse meshes' dt sweeps (|q(2e-3) − q(2.5e-4)|)
and printed in the report.

Executors: the runs are independent, so the cases (a list of dicts, `cases`) go to
`fvcell.batch.Runner`, the machinery of `fvcell sweep`, on a `concurrent.futures.Executor` — by
default a local ProcessPoolExecutor with single-threaded workers (`fvcell.pool`; a case whose
worker dies is run again once, alone, then is a failed row). Any other Executor works, e.g. a Dask cluster (`pip install fvcell[dask]`, i.e. `distributed`):

    from distributed import Client, LocalCluster
    from validation import work_precision as wp
    client = Client(LocalCluster(n_workers=2, threads_per_worker=1))   # or Client("tcp://scheduler:8786")
    rows, refs = wp.study(["paper-uniform"], executor=client.get_executor())
    wp.report(rows, "docs/performance", "python -m validation work-precision ...", refs)

Dask's nanny sets OMP_NUM_THREADS / MKL_NUM_THREADS / OPENBLAS_NUM_THREADS = 1 in its worker processes
before they start (config `distributed.nanny.pre-spawn-environ`), and each task calls `single_thread`
too; the workers need fvcell and validation importable (the same checkout or `pip install`). There is
no scheduler here: the executor's `submit` is all that is used, and results come back as plain dicts.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

from .execution import (command_line, default_executor, executor_or_default, load_string,  # noqa: F401
                        numpy_preloaded, single_thread)
from .oscillation import OSC_BOUND, period2
from .docs import code_version

METHODS = ("fvcell", "fvcell-stiff", "fvcell-adaptive", "fem")
SCHEME_OF = {"fvcell": "sbdf2", "fvcell-stiff": "sbdf2-stiff", "fvcell-adaptive": "sbdf2-newton", "fem": "sbdf2"}
LABEL = {"fvcell": "fvcell, sbdf2 (paper)", "fvcell-stiff": "fvcell, sbdf2-stiff",
         "fvcell-adaptive": "fvcell, sbdf2-newton, --rtol", "fem": "P1-FEM reference, sbdf2"}
RTOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)   # fvcell-adaptive's ladder (steps chosen by fvcell.control)
RTOL_FINE = (1e-3, 1e-4)                 # on meshes from FINE_FROM cells (unless --full)
# paper-polarized's transient is a bistable front along x = 0 that the pointwise error control
# resolves step by step: 10 896 steps to T = 0.5 at 500 cells and rtol 1e-6 (paper-uniform: 1 445
# to T = 1), and more than 10 minutes for one run at 2 000 cells, rtol 1e-5 (stopped). The
# default study runs paper-polarized's adaptive ladder on the meshes up to ADAPTIVE_MAX_CELLS only
# (--full: all), enough for its tolerance proportionality.
ADAPTIVE_SCENES = ("paper-uniform", "paper-polarized")
ADAPTIVE_MAX_CELLS = {"paper-polarized": 1000}
SCENES = {"paper-uniform": 1.0, "paper-polarized": 0.5}   # scene -> window end T (window [0, T])
CELLS = (500, 1000, 2000, 5000, 10000, 20000)
DTS = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)
STIFF_EXTRA_DTS = (2e-2, 1e-2, 5e-3)
STIFF_SMALL_DT = 1e-3       # fvcell-stiff: no steps below this (it matches sbdf2 there)
FINE_FROM = 5000          # meshes from this size: dt >= REF_DT only (unless --full)
STIFF_FINE_DTS = (2e-2, 1e-2, 4e-3)  # fvcell-stiff on those meshes (its large steps)
REF_DT = 2e-3
GRID = 0.02               # error-evaluation times t = GRID k
LATE = 0.1                # the "late" errors leave out the initial actin transient (t < LATE)
LEVELS = (1e-2, 1e-3, 1e-4)
# the error levels the fronts are compared at, per quantity: the area relative to its start moves by
# ~1e-3 over the window, so its levels sit a decade lower than the actin mass's
AREA_LEVELS = (1e-3, 1e-4, 1e-5)


def levels_of(q) -> tuple:
    """The error levels at which the report compares the methods on quantity q."""
    return AREA_LEVELS if q.startswith("area") else LEVELS
QUANTITIES = ("area", "actin_mass")
CSV_COLUMNS = ("scene", "method", "scheme", "target_cells", "cells", "dt", "rtol", "steps", "rejected", "t_end",
               "status", "osc", "repeats",
               "wall_time", "wall_times", "area_error", "actin_mass_error", "area_error_late",
               "actin_mass_error_late", "area_error_raw", "actin_mass_error_raw", "area_T", "actin_mass_T",
               "myosin_drift", "min_quality", "threads", "numpy_preloaded", "message")


# --- the runs -------------------------------------------------------------------------------

def cases(scenes=None, cells=CELLS, dts=DTS, *, full=False, methods=METHODS, repeats=3, repeat_budget=60.0,
          windows=None, rtols=RTOLS) -> list:
    """The list of runs (dicts). `scenes` default: SCENES; windows: scene -> T. fvcell-adaptive runs
    have dt = nan and an rtol from `rtols` (on meshes from FINE_FROM cells only RTOL_FINE unless
    `full`)."""
    scenes = list(scenes or SCENES)
    windows = {**SCENES, **(windows or {})}
    out = []
    for sc in scenes:
        T = windows.get(sc, 1.0)
        for m in methods:
            if m == "fvcell-adaptive":
                if not full and sc not in ADAPTIVE_SCENES:
                    continue
                for c in cells:
                    if not full and c > ADAPTIVE_MAX_CELLS.get(sc, math.inf):
                        continue
                    for rt in sorted(rtols, reverse=True):
                        if not full and c >= FINE_FROM and rt not in RTOL_FINE:
                            continue
                        out.append(dict(scene=sc, method=m, cells=int(c), dt=math.nan, rtol=float(rt), t_end=float(T),
                                        repeats=repeats, repeat_budget=repeat_budget))
                continue
            m_dts = set(dts)
            if m == "fvcell-stiff":
                m_dts = {d for d in m_dts | set(STIFF_EXTRA_DTS) if d >= STIFF_SMALL_DT - 1e-15}
            m_dts = sorted(m_dts, reverse=True)
            for c in cells:
                for dt in m_dts:
                    if not full and c >= FINE_FROM and (dt < REF_DT - 1e-15 if m != "fvcell-stiff"
                                                        else dt not in STIFF_FINE_DTS):
                        continue
                    if abs(T / dt - round(T / dt)) > 1e-9:
                        continue
                    out.append(dict(scene=sc, method=m, cells=int(c), dt=float(dt), t_end=float(T), repeats=repeats,
                                    repeat_budget=repeat_budget))
    # the most expensive first, so that the pool is not left with one long run at the end
    out.sort(key=lambda k: -k["cells"] * k["t_end"] * _steps_per_time(k) * (0.5 if k["method"] == "fem" else 1.0))
    return out


def _steps_per_time(case):
    """Steps per unit time of a case, for ordering (an adaptive run's guess: 1e3 / (1e3 rtol)^0.5)."""
    if case["method"] == "fvcell-adaptive":
        return 1e3 / math.sqrt(1e3 * case["rtol"])
    return 1.0 / case["dt"]


def _grid(t_end):
    n = round(t_end / GRID)
    return [GRID * k for k in range(n + 1)]


def run_case(case: dict) -> dict:
    """Worker: one run (repeated), returning a plain dict (CSV row + the curves on the error grid)."""
    preloaded = numpy_preloaded()
    single_thread()
    import numpy as np

    method, dt, T = case["method"], case["dt"], case["t_end"]
    rtol = case.get("rtol", math.nan)
    row = dict(scene=case["scene"], method=method, scheme=SCHEME_OF[method], target_cells=case["cells"], dt=dt,
               rtol=rtol, t_end=T, status="ok", message="", threads=os.environ.get("OMP_NUM_THREADS", ""),
               numpy_preloaded=preloaded)
    walls, series, cells = [], None, None
    t_spent = time.perf_counter()
    for rep in range(max(1, case["repeats"])):
        try:
            if method == "fem":
                from fvcell.parameters import PAPER_STEPPING, Parameters
                from validation.reference import run as fem_run

                p = Parameters().with_overrides(dict(PAPER_STEPPING, cells=case["cells"], dt=dt, t_end=T))
                r = fem_run(case["scene"], p)
                s, w, cells = r.series, r.wall_time, r.n_cells
            else:
                import fvcell

                step = dict(rtol=rtol, output_dt=GRID) if method == "fvcell-adaptive" else dict(dt=dt, rtol=0.0)
                r = fvcell.run(case["scene"], cells=case["cells"], t_end=T, scheme=SCHEME_OF[method], figures=False,
                               **step)   # an adaptive run lands on the error grid (output_dt)
                s, w, cells = r.series, r.wall_time, len(r.triangles)
                row.update(steps=r.stepping["steps"], rejected=r.stepping.get("rejected", 0))
        except (RuntimeError, FloatingPointError) as err:  # fvcell.RunError, reference RuntimeError
            return failed_row(case, str(err), row, wall_time=time.perf_counter() - t_spent, repeats=rep + 1,
                              cells=cells or "")
        walls.append(w)
        series = s
        if time.perf_counter() - t_spent + w > case["repeat_budget"]:
            break
    t = np.asarray(series["t"])
    idx = np.searchsorted(t, np.asarray(_grid(T)) - 1e-9)
    if not np.allclose(t[np.minimum(idx, len(t) - 1)], _grid(T), atol=1e-9):
        raise RuntimeError("series not recorded on the error grid")
    curves = {q: [float(v) for v in np.asarray(series[q])[idx]] for q in QUANTITIES}
    mm = np.asarray(series["myosin_mass"])

    row["osc_full"] = period2(series["t"], series["actin_mass"])[0]
    row.update(cells=int(cells), repeats=len(walls), wall_time=float(min(walls)),
               wall_times=";".join(f"{w:.4g}" for w in walls), area_T=float(series["area"][-1]),
               actin_mass_T=float(series["actin_mass"][-1]), myosin_drift=float(np.max(np.abs(mm / mm[0] - 1))),
               min_quality=float(np.min(series["min_quality"])), curves=curves)
    return row


def failed_row(case, message, row=None, **more) -> dict:
    """The row of a case that did not complete: status "failed" and the message (a run's error, or
    its worker's death); no curves."""
    row = dict(row or dict(scene=case["scene"], method=case["method"], scheme=SCHEME_OF[case["method"]],
                           target_cells=case["cells"], dt=case["dt"], rtol=case.get("rtol", math.nan),
                           t_end=case["t_end"], threads="", numpy_preloaded=""))
    row.update(dict(status="failed", message=message.replace("\n", " "), wall_time=math.nan, repeats=0,
                    wall_times="", cells="", curves=None), **more)
    return row


def study(scenes=None, *, executor=None, workers=None, progress=None, **case_kw) -> list:
    """Run every case through `executor` (default: a local pool of `workers` single-thread
    processes); returns (rows, references) with the errors filled in (see `add_errors`). The cases
    are data (`cases`), run by `fvcell.batch.Runner`, the machinery of `fvcell sweep`: a case
    whose worker dies is run again once, alone, then is a failed row."""
    from fvcell.batch import Runner
    from fvcell.pool import Workers

    todo = cases(scenes, **case_kw)
    rows = []
    with Workers(workers, executor=executor) as w:
        runner = Runner(w.executor, restart=w.restart)
        for i, c in enumerate(todo):
            runner.submit(i, run_case, c)
        for oc in runner.results():
            rows.append(oc.value if oc.ok else failed_row(oc.spec, oc.error))
            if progress:
                progress(len(rows), len(todo), rows[-1])
    return add_errors(rows)


# --- the reference and the errors -----------------------------------------------------------

def _richardson(ns, curves):
    """q_∞(t) from three meshes (cell counts ns, ascending) by q_N = q_∞ + C N^−s; returns (q_∞, s)."""
    import numpy as np

    q1, q2, q3 = (np.asarray(c, float) for c in curves)
    d12, d23 = np.max(np.abs(q2 - q1)), np.max(np.abs(q3 - q2))
    n1, n2, n3 = ns

    def ratio(s):
        return (n1 ** -s - n2 ** -s) / (n2 ** -s - n3 ** -s)

    target = d12 / d23 if d23 > 0 else math.inf
    lo, hi = 0.25, 4.0
    if not (ratio(lo) <= target <= ratio(hi)):
        s = lo if target < ratio(lo) else hi          # outside the model's range: clip (reported)
    else:
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ratio(mid) < target else (lo, mid)
        s = 0.5 * (lo + hi)
    q_inf = q3 + (q3 - q2) * n3 ** -s / (n2 ** -s - n3 ** -s)
    return q_inf, s


def _normalised(curve):
    """q(t)/q(0): the curve relative to its initial value. Why the errors are measured on these: the
    initial mesh's polygon is short of the unit disk's area by ~(2π/n_b)²/6 (2.4e-3 at 500 cells,
    7e-5 at 20k), the same for both methods on the same mesh generator, and that offset, carried
    unchanged through the run, was the whole of the raw area error at every size (measured on the
    study of fabf75a: max over t at t = 0 for every fixed-step run), so it hid the solvers' errors.
    It also enters the actin mass (ρa⁰ times the polygon's area). The raw errors stay in the CSV."""
    import numpy as np

    c = np.asarray(curve, float)
    return c / c[0]


def reference(rows, scene):
    """The reference curves of `scene`, q(t)/q(0) (`_normalised`), and how they were made (dict)."""
    import numpy as np

    out = {"scene": scene, "per_method": {}}
    ext, raw0 = {}, {}
    for m in ("fvcell", "fem"):
        cand = sorted([r for r in rows if r["scene"] == scene and r["method"] == m and r["status"] == "ok"
                       and abs(r["dt"] - REF_DT) < 1e-15], key=lambda r: r["cells"])
        if len(cand) < 3:
            continue
        c3 = cand[-3:]
        info = {}
        for q in QUANTITIES:
            q_inf, s = _richardson([r["cells"] for r in c3], [_normalised(r["curves"][q]) for r in c3])
            ext.setdefault(m, {})[q] = q_inf
            raw0.setdefault(q, []).append(float(_richardson([r["cells"] for r in c3],
                                                            [r["curves"][q][:1] for r in c3])[0][0]))
            finest = _normalised(c3[-1]["curves"][q])
            info[q] = dict(s=s, cells=[r["cells"] for r in c3],
                           finest_vs_extrapolated=float(np.max(np.abs(finest / q_inf - 1))))
        out["per_method"][m] = info
    if not ext:
        raise ValueError(f"{scene}: no method has three meshes at dt = {REF_DT:g}; cannot build the reference")
    out["curves"] = {q: np.mean([ext[m][q] for m in ext], axis=0) for q in QUANTITIES}
    out["methods"] = sorted(ext)
    out["raw0"] = {q: float(np.mean(v)) for q, v in raw0.items()}   # q(0) extrapolated: the raw errors' scale
    if len(ext) == 2:
        out["delta"] = {q: float(np.max(np.abs(ext["fvcell"][q] / ext["fem"][q] - 1))) for q in QUANTITIES}
    else:
        out["delta"] = {q: math.nan for q in QUANTITIES}
    return out


def flag_unstable(r):
    """Set r['osc'] (period-2 amplitude of the actin mass over the second half of the window, from the
    full series if the run recorded it, else from the curves sampled every GRID — every 5th step at
    dt = 4e-3, an odd stride, so a period-2 mode shows) and turn status "ok" into "unstable" when it
    exceeds validation.stability.OSC_BOUND: such runs completed but are garbage (2-SBDF beyond its
    limit); they are kept in the table and left out of the fronts."""

    if r["status"] not in ("ok", "unstable") or not r.get("curves"):
        r.setdefault("osc", math.nan)
        return r
    if r.get("osc_full") is not None and math.isfinite(r["osc_full"]):
        r["osc"] = r["osc_full"]
    else:
        t = _grid(r["t_end"])
        r["osc"] = period2(t, r["curves"]["actin_mass"])[0]
    if r["osc"] > OSC_BOUND:
        r["status"] = "unstable"
        r["message"] = f"completed, but a period-2 oscillation of the actin mass of relative amplitude {r['osc']:.1e}"
    return r


def add_errors(rows):
    """Fill area_error / actin_mass_error of each ok row from its scene's reference; returns
    (rows sorted, {scene: reference or None})."""
    import numpy as np

    refs = {}
    for sc in sorted({r["scene"] for r in rows}):
        try:
            refs[sc] = reference(rows, sc)
        except ValueError:
            refs[sc] = None
    for r in rows:
        flag_unstable(r)
    for r in rows:
        ref = refs.get(r["scene"])
        for q in QUANTITIES:
            key = f"{q}_error"
            if r["status"] not in ("ok", "unstable") or ref is None or not r.get("curves"):
                r[key] = r[f"{q}_error_late"] = r[f"{q}_error_raw"] = math.nan
                continue
            y, yr = _normalised(r["curves"][q])[1:], np.asarray(ref["curves"][q])[1:]
            e = np.abs(y / yr - 1)
            r[key] = float(np.max(e))
            r[f"{q}_error_raw"] = float(np.max(np.abs(np.asarray(r["curves"][q]) / (ref["raw0"][q] * ref["curves"][q])
                                                      - 1)))
            late = e[np.asarray(_grid(r["t_end"]))[1:] >= LATE - 1e-12]
            r[f"{q}_error_late"] = float(np.max(late)) if late.size else math.nan  # window shorter than LATE
        r["actin_mass_late_error"] = r["actin_mass_error_late"]  # the name `findings`/`cheapest` use
    rows.sort(key=lambda r: (r["scene"], r["method"], r["target_cells"],
                             -r["dt"] if math.isfinite(r["dt"]) else -r.get("rtol", 0.0)))
    return rows, refs


# --- outputs --------------------------------------------------------------------------------

def write_csv(rows, path):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k, "")) for k in CSV_COLUMNS})


def pareto(rows, q):
    """The ok rows on the lower-left front of (wall time, error of q), cheapest first."""
    ok = sorted([r for r in rows if r["status"] == "ok" and math.isfinite(r[f"{q}_error"])],
                key=lambda r: (r["wall_time"], r[f"{q}_error"]))
    front, best = [], math.inf
    for r in ok:
        if r[f"{q}_error"] < best:
            front.append(r)
            best = r[f"{q}_error"]
    return front


def cheapest(rows, q, level):
    """The cheapest ok row whose error of q is ≤ level, or None."""
    ok = [r for r in rows if r["status"] == "ok" and r[f"{q}_error"] <= level]
    return min(ok, key=lambda r: r["wall_time"]) if ok else None


def figure(rows, refs, path):
    from fvcell.plotting import file_subplots

    scenes = sorted({r["scene"] for r in rows})
    fig, axes = file_subplots(len(scenes), 2, figsize=(9.5, 3.6 * len(scenes)), dpi=80, squeeze=False)
    style = {"fvcell": ("C0", "o"), "fvcell-stiff": ("C2", "^"), "fvcell-adaptive": ("C1", "D"), "fem": ("C3", "s")}
    for i, sc in enumerate(scenes):
        for j, q in enumerate(QUANTITIES):
            ax = axes[i][j]
            for m in METHODS:
                rr = [r for r in rows if r["scene"] == sc and r["method"] == m]
                ok = [r for r in rr if r["status"] == "ok" and r[f"{q}_error"] > 0]
                if not ok:
                    continue
                col, mk = style[m]
                ax.scatter([r["wall_time"] for r in ok], [r[f"{q}_error"] for r in ok], s=14, c=col, marker=mk,
                           alpha=0.55, label=LABEL[m])
                bad = [r for r in rr if r["status"] == "unstable" and r[f"{q}_error"] > 0]
                if bad:
                    ax.scatter([r["wall_time"] for r in bad], [r[f"{q}_error"] for r in bad], s=18, c=col,
                               marker="x", label=f"{m}: completed but unstable (period 2)")
                fr = pareto(rr, q)
                ax.plot([r["wall_time"] for r in fr], [r[f"{q}_error"] for r in fr], color=col, lw=1.2)
            d = (refs.get(sc) or {}).get("delta", {}).get(q, math.nan)
            if math.isfinite(d) and d > 0:
                ax.axhline(d, color="grey", ls=":", lw=1, label="FV-FEM extrapolation gap")
            for lev in levels_of(q):
                ax.axhline(lev, color="k", lw=0.4, alpha=0.4)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("wall time of the time loop [s], one thread, fastest repeat")
            ax.set_ylabel(f"max rel. error of {q}")
            ax.set_title(f"{sc}, window [0, {_window(rows, sc):g}]: {q}", fontsize=9)
            ax.grid(True, which="both", alpha=0.25)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def _window(rows, sc):
    return max(r["t_end"] for r in rows if r["scene"] == sc)


def _f(x, spec=".2e"):
    if x is None or x == "" or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return format(x, spec)


def findings(rows, refs) -> list:
    """Plain statements: which method is cheaper at each error level, per scene and quantity (and the
    actin mass after the initial transient, t >= LATE)."""
    lines = []
    for sc in sorted({r["scene"] for r in rows}):
        for q in QUANTITIES + ("actin_mass_late",):
            rr = [r for r in rows if r["scene"] == sc]
            d = (refs.get(sc) or {}).get("delta", {}).get(q.replace("_late", ""), math.nan)
            parts = []
            for lev in levels_of(q):
                best = {m: cheapest([r for r in rr if r["method"] == m], q, lev) for m in METHODS}
                have = {m: b for m, b in best.items() if b is not None}
                if not have:
                    parts.append(f"at {lev:g}: no run reaches it")
                    continue
                win = min(have, key=lambda m: have[m]["wall_time"])
                desc = ", ".join(f"{m} {_f(b['wall_time'], '.3g')} s ({b['cells']} cells, {_step(b)})"
                                 if b else f"{m} does not reach it" for m, b in best.items())
                caveat = (f" (not resolved: below 2x the reference gap δ = {d:.1e})"
                          if math.isfinite(d) and lev < 2 * d else "")
                parts.append(f"at {lev:g}: **{win}** cheapest — {desc}{caveat}")
            name = q if q != "actin_mass_late" else f"actin_mass for t >= {LATE:g}"
            lines.append(f"- {sc}, {name} (reference gap δ = {_f(d)}): " + "; ".join(parts) + ".")
    return lines


def _step(r) -> str:
    """'dt 0.002' or 'rtol 1e-04, 312 steps'."""
    if r.get("method") == "fvcell-adaptive":
        return f"rtol {r['rtol']:g}, {r.get('steps', '?')} steps"
    return f"dt {r['dt']:g}"


def front_ratios(rows, q, levels=None) -> dict:
    """{level: cheapest fvcell (any method) wall time / cheapest FEM wall time} per scene, at the
    error levels both reach (< 1: fvcell's front lies left of FEM's there)."""
    out = {}
    for sc in sorted({r["scene"] for r in rows}):
        rr = [r for r in rows if r["scene"] == sc]
        for lev in levels or levels_of(q):
            fv = cheapest([r for r in rr if r["method"] != "fem"], q, lev)
            fe = cheapest([r for r in rr if r["method"] == "fem"], q, lev)
            if fv and fe:
                out[(sc, lev)] = (fv["wall_time"] / fe["wall_time"], fv, fe)
    return out


def _ladder(rows, scene, method, dt):
    """(cells, wall time, error row) of `method`'s ok runs at the fixed step dt, coarsest mesh first."""
    return sorted([r for r in rows if r["scene"] == scene and r["method"] == method and r["status"] == "ok"
                   and abs(r["dt"] - dt) < 1e-15], key=lambda r: r["cells"])


def _at_error(ladder, q, level):
    """(cells, wall time) where the mesh ladder's error of q first falls to `level`: log-log
    interpolation between the two meshes that bracket it (None if none do)."""
    for a, b in zip(ladder, ladder[1:]):
        ea, eb = a[f"{q}_error"], b[f"{q}_error"]
        if ea >= level >= eb > 0 and ea > eb:
            f = math.log(ea / level) / math.log(ea / eb)
            return tuple(math.exp((1 - f) * math.log(a[k]) + f * math.log(b[k])) for k in ("cells", "wall_time"))
    return None


def same_step_ratios(rows, q, dt=REF_DT, levels=None) -> dict:
    """fvcell against FEM at the same time stepping (both the paper's 2-SBDF at the fixed step dt),
    per scene and error level that both mesh ladders bracket: {(scene, level): dict(cells=N_fv/N_fem,
    cost=cost_fv/cost_fem, fv=(N, s), fem=(N, s))} at equal error of q (`_at_error`), so `cells`
    is the spatial accuracy per cell and `cost` adds the cost of a step on those meshes. Against
    `front_ratios` (each method's cheapest run at any stepping) this separates the spatial lead from
    what fvcell's stepping (error control, the stiff schemes) buys."""
    out = {}
    for sc in sorted({r["scene"] for r in rows}):
        fv, fe = _ladder(rows, sc, "fvcell", dt), _ladder(rows, sc, "fem", dt)
        for lev in levels or levels_of(q):
            a, b = _at_error(fv, q, lev), _at_error(fe, q, lev)
            if a and b:
                out[(sc, lev)] = dict(cells=a[0] / b[0], cost=a[1] / b[1], fv=a, fem=b)
    return out


def step_cost_ratios(rows, dt=REF_DT) -> dict:
    """{(scene, target cells): fvcell's wall time / FEM's} at the fixed step dt on the same target
    mesh size: the cost of a step alone."""
    out = {}
    for sc in sorted({r["scene"] for r in rows}):
        by = {r["target_cells"]: r for r in _ladder(rows, sc, "fem", dt)}
        for r in _ladder(rows, sc, "fvcell", dt):
            if r["target_cells"] in by:
                out[(sc, r["target_cells"])] = r["wall_time"] / by[r["target_cells"]]["wall_time"]
    return out


def tolerance_slopes(rows, scene, q, rtols=(1e-3, 1e-4, 1e-5, 1e-6)) -> list:
    """Tolerance proportionality, per mesh that has the fixed-step sweep: the time error of each
    fvcell-adaptive run (max over the error grid of |q/q_τ→0 − 1|, q_τ→0 the Richardson limit
    2 q(τ/2) − q(τ) of the two smallest fixed sbdf2 steps on that mesh, first order) and the slope
    of log error against log rtol fitted over `rtols`. Returns [(cells, {rtol: error}, slope)]."""
    import numpy as np

    out = []
    for c in sorted({r["target_cells"] for r in rows if r["scene"] == scene and r["method"] == "fvcell-adaptive"}):
        fixed = sorted([r for r in rows if r["scene"] == scene and r["method"] == "fvcell" and r["status"] == "ok"
                        and r["target_cells"] == c], key=lambda r: r["dt"])
        if len(fixed) < 2:
            continue
        a, b = np.asarray(fixed[0]["curves"][q]), np.asarray(fixed[1]["curves"][q])
        limit = a + (a - b) * fixed[0]["dt"] / (fixed[1]["dt"] - fixed[0]["dt"])
        errs = {}
        for r in rows:
            if (r["scene"] == scene and r["method"] == "fvcell-adaptive" and r["target_cells"] == c
                    and r["status"] == "ok" and r.get("curves")):
                errs[r["rtol"]] = float(np.max(np.abs(np.asarray(r["curves"][q])[1:] / limit[1:] - 1)))
        use = [t for t in rtols if t in errs and errs[t] > 0]
        slope = float(np.polyfit(np.log10(use), np.log10([errs[t] for t in use]), 1)[0]) if len(use) >= 2 else math.nan
        out.append((c, dict(sorted(errs.items(), reverse=True)), slope))
    return out


def self_convergence(rows, scene, q, rtols=(1e-3, 1e-4, 1e-5, 1e-6)) -> list:
    """Tolerance proportionality without a reference: per mesh, the change between consecutive
    rungs of the adaptive ladder, d(r) = max over the error grid of |q(r)/q(r/10) − 1| for r and
    r/10 both in `rtols`, and the slope of log d against log r (1: error proportional to rtol, since
    d(r) = e(r) − e(r/10) ≈ 0.9 e(r) then). It needs no zero-step limit, whose own error (the
    first-order Richardson of `tolerance_slopes`, ~1e-5 in the actin transient) hides the errors of
    the tight rungs. Returns [(cells, {r: d(r)}, slope)]."""
    import numpy as np

    out = []
    for c in sorted({r["target_cells"] for r in rows if r["scene"] == scene and r["method"] == "fvcell-adaptive"}):
        by = {r["rtol"]: np.asarray(r["curves"][q]) for r in rows
              if r["scene"] == scene and r["method"] == "fvcell-adaptive" and r["target_cells"] == c
              and r["status"] == "ok" and r.get("curves")}
        d = {}
        for rt in rtols:
            fine = min(by, key=lambda k: abs(k - rt / 10), default=None)
            if rt in by and fine is not None and abs(fine - rt / 10) <= 1e-3 * rt and fine in rtols:
                d[rt] = float(np.max(np.abs(by[rt][1:] / by[fine][1:] - 1)))
        use = [t for t in d if d[t] > 0]
        slope = float(np.polyfit(np.log10(use), np.log10([d[t] for t in use]), 1)[0]) if len(use) >= 2 else math.nan
        out.append((c, dict(sorted(d.items(), reverse=True)), slope))
    return out


def time_error_estimate(rows, scene, method, q, dt=REF_DT):
    """max over the meshes that have both of max_t |q(dt) / q(smallest dt) − 1| (same mesh), or nan."""
    import numpy as np

    best = math.nan
    for c in sorted({r["target_cells"] for r in rows if r["scene"] == scene and r["method"] == method}):
        rr = [r for r in rows if r["scene"] == scene and r["method"] == method and r["target_cells"] == c
              and r["status"] == "ok"]
        a = [r for r in rr if abs(r["dt"] - dt) < 1e-15]
        fine = min(rr, key=lambda r: r["dt"]) if rr else None
        if a and fine is not None and fine["dt"] < dt:
            e = float(np.max(np.abs(np.asarray(a[0]["curves"][q]) / np.asarray(fine["curves"][q]) - 1)))
            best = e if not math.isfinite(best) else max(best, e)
    return best


def _slope_table(rows, per_mesh, rtols) -> list:
    """Table rows '| scene | quantity | cells | values at `rtols` | slope |' of a per-mesh tolerance
    analysis (`tolerance_slopes` or `self_convergence`: (cells, {rtol: value}, slope) per mesh)."""
    out = []
    for sc in sorted({r["scene"] for r in rows}):
        for q in QUANTITIES:
            for c, vals, slope in per_mesh(rows, sc, q):
                out.append(f"| {sc} | {q} | {c} | " + " / ".join(_f(vals.get(t), ".1e") for t in rtols)
                           + f" | {_f(slope, '.2f')} |")
    return out


def report(rows, out, command, refs=None, load="") -> Path:
    """Write work-precision.csv, work-precision.png, work-precision.md (and the curves as JSON) into `out`."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if refs is None:
        rows, refs = add_errors(rows)
    write_csv(rows, out / "work-precision.csv")
    figure(rows, refs, out / "work-precision.png")
    L = ["# Work precision: error against wall time, fvcell and the FEM reference", "",
         f"Regenerate: `{command}`", "", code_version(), ""]
    if load:
        L += [f"Machine while it ran: {load}", ""]
    nfail = sum(r["status"] == "failed" for r in rows)
    nbad = sum(r["status"] == "unstable" for r in rows)
    L += [f"Runs: {len(rows)}; {nfail} stopped with an error (status failed), {nbad} completed with a period-2 "
          "oscillation of the actin mass (status unstable: 2-SBDF beyond its stability limit; the FEM reference has "
          "no check for it, fvcell's stepper stops a sustained one, listed as failed). Both kinds are listed below and left out of the fronts and of the finding.", ""]
    L += ["Error: max over t = 0.02 k in the window of |q̂ − q̂_ref|/|q̂_ref|, q̂ = q(t)/q(0): the curves "
          "relative to their initial values, so that the initial polygon's area deficit (the same for both "
          "methods on the same mesh generator, 2.4e-3 at 500 cells, and until fabf75a's study the whole of the "
          "area error) does not hide the solvers' errors; the raw errors, q against the extrapolated q_ref, are "
          "the CSV's *_error_raw columns. Cost: wall time of the time loop, "
          "fastest of the repeats, one BLAS thread per worker process. Files: `work-precision.csv` (every run), "
          "`work-precision.png` (error against cost, lines = each method's Pareto front).", "",
          "## Finding", ""]
    L += findings(rows, refs)
    L += ["", "## fvcell's cheapest against FEM's cheapest", "",
          "Wall-time ratio (fvcell's cheapest run of any method / FEM's cheapest) at each error level both "
          "reach; below 1, fvcell's front lies left of FEM's.", "",
          "| scene | quantity | level | ratio | fvcell | FEM |", "|---|---|---|---|---|---|"]
    for q in QUANTITIES + ("actin_mass_late",):
        for (sc, lev), (ratio, fv, fe) in front_ratios(rows, q).items():
            L.append(f"| {sc} | {q} | {lev:g} | {ratio:.2f} | {fv['method']} {_f(fv['wall_time'], '.3g')} s, "
                     f"{fv['cells']} cells, {_step(fv)} | {_f(fe['wall_time'], '.3g')} s, {fe['cells']} cells, "
                     f"dt {fe['dt']:g} |")
    L += ["", f"## At the same time stepping (both 2-SBDF, fixed dt = {REF_DT:g})", "",
          "Where each method's lead comes from. Both methods on their mesh ladders at the same fixed step, the "
          "paper's 2-SBDF (the time-step error at this dt is printed under Reference). At equal error (log-log "
          "interpolation between the two meshes that bracket the level): cells = fvcell's cells ÷ FEM's "
          "(accuracy per cell; below 1 fvcell needs fewer), cost = fvcell's wall time ÷ FEM's (accuracy per "
          "cell and the cost of a step together). The last column is the front ratio above (each method's "
          "cheapest at any stepping): what it adds to the cost column is fvcell's stepping (error control, "
          "the stiff schemes).", "",
          "| scene | quantity | level | cells fvcell ÷ FEM | cost fvcell ÷ FEM | fvcell (cells, s) | FEM (cells, s) | "
          "front ratio |", "|---|---|---|---|---|---|---|---|"]
    for q in QUANTITIES:
        fr = front_ratios(rows, q)
        for (sc, lev), v in same_step_ratios(rows, q).items():
            front = fr.get((sc, lev))
            L.append(f"| {sc} | {q} | {lev:g} | {v['cells']:.2f} | {v['cost']:.2f} | {v['fv'][0]:.0f}, "
                     f"{_f(v['fv'][1], '.3g')} | {v['fem'][0]:.0f}, {_f(v['fem'][1], '.3g')} | "
                     f"{_f(front[0] if front else None, '.2f')} |")
    steps = step_cost_ratios(rows)
    L += ["", f"The cost of a step alone: fvcell's wall time ÷ FEM's on the same target mesh at dt = {REF_DT:g}: "
          + "; ".join(f"{sc} " + ", ".join(f"{c}: {v:.2f}" for (s2, c), v in steps.items() if s2 == sc)
                      for sc in sorted({k[0] for k in steps})) + "."]
    L += ["", "## Tolerance proportionality (fvcell-adaptive)", "",
          "Time error of the adaptive runs against the zero-step limit on the same mesh (Richardson from the two "
          "smallest fixed sbdf2 steps), and the fitted slope of log error against log rtol over rtol 1e-3 … 1e-6 "
          "(1: error proportional to the tolerance).", "",
          "| scene | quantity | cells | error at rtol 1e-2 / 1e-3 / 1e-4 / 1e-5 / 1e-6 | slope |", "|---|---|---|---|---|"]
    L += _slope_table(rows, tolerance_slopes, RTOLS)
    L += ["", "Without a reference: the change between consecutive rungs, max_t |q(r)/q(r/10) − 1| "
          "(`self_convergence`), and its fitted slope against log r over r = 1e-3, 1e-4, 1e-5 "
          "(1: error proportional to rtol).", "",
          "| scene | quantity | cells | change r → r/10 at r = 1e-3 / 1e-4 / 1e-5 | slope |", "|---|---|---|---|---|"]
    L += _slope_table(rows, self_convergence, (1e-3, 1e-4, 1e-5))
    L += ["", "## Reference", ""]
    for sc, ref in refs.items():
        if ref is None:
            L.append(f"- {sc}: no reference (fewer than three meshes at dt = {REF_DT:g})")
            continue
        for m, info in ref["per_method"].items():
            for q, d in info.items():
                L.append(f"- {sc}, {m}, {q}: Richardson from cells {d['cells']} at dt {REF_DT:g}, fitted order "
                         f"s = {d['s']:.2f} in 1/N (h order {2 * d['s']:.2f}); finest run vs its extrapolation "
                         f"{_f(d['finest_vs_extrapolated'])}")
        L.append(f"- {sc}: reference = mean of the {' and '.join(ref['methods'])} extrapolations; their gap δ: "
                 + ", ".join(f"{q} {_f(v)}" for q, v in ref["delta"].items()))
        L.append(f"- {sc}: time-step error at dt = {REF_DT:g} (against the smallest dt on the same mesh, max over "
                 "the meshes with a dt sweep): " + ", ".join(
                     f"{m} {q} {_f(time_error_estimate(rows, sc, m, q))}" for m in ("fvcell", "fem") for q in QUANTITIES))
    L += ["", "## Every run", "", "| scene | method | cells | step | status | wall [s] | repeats | area error | "
          f"actin-mass error | actin-mass error, t >= {LATE:g} | myosin drift |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        st = r["status"] if r["status"] == "ok" else f"{r['status']}: {r['message'][:90]}"
        cells = r["cells"] or f"target {r['target_cells']}"   # a failed run may stop before it has a mesh size
        L.append(f"| {r['scene']} | {r['method']} | {cells} | {_step(r)} | {st} | {_f(r['wall_time'], '.3g')} | "
                 f"{r['repeats']} | {_f(r['area_error'])} | {_f(r['actin_mass_error'])} | "
                 f"{_f(r.get('actin_mass_error_late'))} | {_f(r.get('myosin_drift'), '.1e')} |")
    (out / "work-precision.md").write_text("\n".join(L) + "\n")
    (out / "work-precision-curves.json").write_text(json.dumps(
        dict(rows=[{k: v for k, v in r.items()} for r in rows],
             references={sc: None if ref is None else {"curves": {q: list(map(float, v)) for q, v in ref["curves"].items()},
                                                         "delta": ref["delta"], "per_method": ref["per_method"]}
                         for sc, ref in refs.items()}), default=float))
    return out / "work-precision.md"


def add_arguments(p):
    p.add_argument("scenes", nargs="*", default=list(SCENES), help=f"scenes (default: {' '.join(SCENES)})")
    p.add_argument("--cells", type=int, nargs="+", default=list(CELLS))
    p.add_argument("--dt", type=float, nargs="+", default=list(DTS))
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--rtol", type=float, nargs="+", default=list(RTOLS), help="fvcell-adaptive's tolerances")
    p.add_argument("--full", action="store_true", help=f"every dt on every mesh (default: meshes >= {FINE_FROM} cells "
                                                       f"only at dt >= {REF_DT:g})")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--repeat-budget", type=float, default=60.0, help="repeat a case only while its total time stays "
                                                                     "below this many seconds (default 60)")
    p.add_argument("--t-end", type=float, default=None, help="window end for every scene (default: 1 uniform, 0.5 polarized)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    p.add_argument("--quick", action="store_true", help="a small version: 300/600/1200 cells, dt 4e-3..1e-3, T = 0.1")
    p.add_argument("--load-note", default="", help="free text on the machine load, copied into the report")
    p.add_argument("--out", default="docs/performance")


def main(args, argv=None) -> int:
    cmd = command_line("work-precision", argv)
    kw = dict(cells=args.cells, dts=args.dt, full=args.full, methods=args.methods, repeats=args.repeats,
              repeat_budget=args.repeat_budget, rtols=args.rtol)
    windows = {sc: args.t_end for sc in args.scenes} if args.t_end else None
    if args.quick:
        kw.update(cells=[300, 600, 1200], dts=[4e-3, 2e-3, 1e-3], repeats=2, rtols=[1e-3, 1e-4])
        windows = {sc: 0.1 for sc in args.scenes}
    load = load_string() + (f"; {args.load_note}" if args.load_note else "")
    t0 = time.perf_counter()

    def progress(i, n, r):
        print(f"[{i}/{n}] {r['scene']} {r['method']} {r.get('cells') or r['target_cells']} cells {_step(r)}: "
              f"{r['status']} {_f(r.get('wall_time'), '.3g')} s ({time.perf_counter() - t0:.0f} s elapsed)"
              + (f": {r['message'][:160]}" if r["status"] == "failed" else ""), flush=True)

    rows, refs = study(args.scenes, workers=args.workers, progress=progress, windows=windows, **kw)
    path = report(rows, args.out, cmd, refs, load + f"; study took {time.perf_counter() - t0:.0f} s")
    print(path.read_text())
    return 0
