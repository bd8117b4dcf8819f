"""Cross-method comparison: the FiPy finite-volume solver (fvcell) against the independent P1
evolving-FEM reference (validation.reference) at matched settings.

Both solvers get the same `Parameters` (cells target, dt, t_end, model, initial perturbation) and
record every step, so their series are compared at the same times t_n = n τ without interpolation.

Definitions (window W = [T0, T1], recorded times t_n in W, both ends included):

    relative difference of q (area, actin_mass, myosin_mass):
        max_{t_n in W} |q_FV(t_n) − q_FEM(t_n)| / |q_FEM(t_n)|
    area growth g(t) = |Ω(t)|/|Ω(0)| − 1 (each method's own initial area: the dynamics alone,
    without the O(h²) polygonal-disk area), relative to the largest growth in the window:
        max_{t_n in W} |g_FV(t_n) − g_FEM(t_n)| / max_{t_n in W} |g_FEM(t_n)|
    centroid difference (absolute, in units of the initial radius 1):
        max_{t_n in W} ‖c_FV(t_n) − c_FEM(t_n)‖₂,   c = (centroid_x, centroid_y)
    myosin conservation (each method on its own, over the whole run):
        max_n |M(t_n) − M(0)| / |M(0)|,   M = myosin_mass

Near-uniform states can break symmetry on their own later in a run (model notes D5); after such an
event curves from different methods need not agree, so every comparison names its window.

    windowed_difference(t, a, b, window, relative=True, scale="pointwise") -> Difference
    conservation_drift(values) -> float
    compare(scene, params, window) -> Comparison          (runs both solvers)
    write_report(comparison, out, name, command) -> Path  (Markdown + PNG)
    add_arguments(parser), main(args)                     (the `compare` sub-command)
"""
from __future__ import annotations

import hashlib
import json
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fvcell.parameters import LOADS, PAPER_STEPPING, Parameters, parse_assignments
from fvcell.scenes import SCENES, get_scene
from .docs import code_version

METHODS = ("fv", "fem")
LABELS = {"fv": "FV (fvcell)", "fem": "FEM (reference)"}
RELATIVE = ("area", "actin_mass", "myosin_mass")
QUANTITIES = RELATIVE + ("area_growth", "centroid")
# How each quantity's difference is measured: relative pointwise, relative to the window's max, absolute
SCALES = {"area": "pointwise", "actin_mass": "pointwise", "myosin_mass": "pointwise", "area_growth": "max",
          "centroid": "absolute"}
# Default comparison windows (see model notes D5): the near-uniform scene can collapse to the low
# actin state and break symmetry on its own after t ~ 1.4 (paper weak form, rho_tot = 10); the
# half-disk scene breaks symmetry by construction and stays a single moving cell through t = 2.
WINDOWS = {"paper-uniform": (0.0, 1.0), "paper-polarized": (0.0, 2.0)}
WINDOW_REASONS = {
    "paper-uniform": "the near-uniform state can break symmetry on its own later (model notes D5: with the "
                     "paper's weak form the interior collapses to the low actin state near t ~ 1.4); before "
                     "that both methods must follow the same smooth solution",
    "paper-polarized": "the half-disk cell polarises by construction; t <= 2 covers the symmetry breaking and "
                       "the start of the motion before any secondary pattern forms",
}
TIME_TOL = 1e-9


# ---------------------------------------------------------------------------------------------
# Curve differences


@dataclass(frozen=True)
class Difference:
    """The maximum over a window of a difference between two curves, and where it occurs."""

    value: float      # the maximum (relative or absolute)
    t: float          # time of the maximum
    initial: float    # the same difference at the first time of the window
    relative: bool
    scale: str = "pointwise"   # relative: "pointwise" (|b(t)|) or "max" (max_W |b|)

    @property
    def kind(self) -> str:
        if not self.relative:
            return "absolute"
        return "relative" if self.scale == "pointwise" else "relative to max"


def window_mask(t, window) -> np.ndarray:
    """Boolean mask of the times t in [T0, T1] (both ends included, to TIME_TOL)."""
    t = np.asarray(t, float)
    t0, t1 = window
    if t1 < t0:
        raise ValueError(f"window [{t0}, {t1}] is empty: need T0 <= T1")
    m = (t >= t0 - TIME_TOL) & (t <= t1 + TIME_TOL)
    if not m.any():
        raise ValueError(f"no recorded time lies in the window [{t0}, {t1}] (times {t[0]:g} .. {t[-1]:g})")
    return m


def windowed_difference(t, a, b, window, *, relative: bool = True, scale: str = "pointwise") -> Difference:
    """max over t in `window` of |a − b| / |b| (relative) or ‖a − b‖ (absolute).

    `a`, `b`: (n,) curves or (n, k) vector curves (the Euclidean norm of each row is taken) sampled
    at the same times `t`. The relative form divides by |b(t)| pointwise (b is the reference), or
    with scale="max" by max over the window of |b| (for curves that start at zero).
    """
    if scale not in ("pointwise", "max"):
        raise ValueError(f"scale {scale!r}: use 'pointwise' or 'max'")
    t = np.asarray(t, float)
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.shape[0] != t.shape[0]:
        raise ValueError(f"curves must share the times: t {t.shape}, a {a.shape}, b {b.shape}")
    d = np.abs(a - b) if a.ndim == 1 else np.linalg.norm(a - b, axis=1)
    m = window_mask(t, window)
    if relative:
        ref = np.abs(b) if b.ndim == 1 else np.linalg.norm(b, axis=1)
        if scale == "max":
            ref = np.full_like(ref, np.max(ref[m]))
        if np.any(ref[m] == 0):
            raise ValueError("relative difference against a reference curve that is zero in the window")
        with np.errstate(divide="ignore", invalid="ignore"):
            d = d / ref
    idx = np.flatnonzero(m)
    k = idx[np.argmax(d[idx])]
    return Difference(float(d[k]), float(t[k]), float(d[idx[0]]), relative, scale if relative else "pointwise")


def conservation_drift(values) -> float:
    """max_n |M_n − M_0| / |M_0| of a conserved quantity's series."""
    v = np.asarray(values, float)
    return float(np.max(np.abs(v - v[0])) / abs(v[0]))


def centroid(series) -> np.ndarray:
    return np.column_stack([series["centroid_x"], series["centroid_y"]])


def check_same_times(a, b, what="series"):
    ta, tb = np.asarray(a["t"]), np.asarray(b["t"])
    if ta.shape != tb.shape or not np.allclose(ta, tb, rtol=0, atol=TIME_TOL):
        raise ValueError(f"{what}: the two runs were not recorded at the same times "
                         f"({len(ta)} vs {len(tb)} rows, t_end {ta[-1]:g} vs {tb[-1]:g})")


def curve(series, q: str) -> np.ndarray:
    """The curve of quantity `q` (a series column, or the derived area_growth / centroid)."""
    if q == "centroid":
        return centroid(series)
    if q == "area_growth":
        a = np.asarray(series["area"], float)
        return a / a[0] - 1.0
    return np.asarray(series[q], float)


def measure(a: dict, b: dict, q: str, window) -> Difference:
    """The windowed difference of quantity `q` of series `a` against reference `b` (same times)."""
    sc = SCALES[q]
    return windowed_difference(a["t"], curve(a, q), curve(b, q), window, relative=sc != "absolute",
                               scale="max" if sc == "max" else "pointwise")


def differences(a: dict, b: dict, window) -> dict:
    """{quantity: Difference} of series `a` against reference series `b` (same times)."""
    check_same_times(a, b)
    return {q: measure(a, b, q, window) for q in QUANTITIES}


# ---------------------------------------------------------------------------------------------
# Running the solvers (one process each call; results optionally cached on disk)


@dataclass
class Run:
    """One solver run: its series, loop wall time (s), number of triangles, settings."""

    method: str
    scene: str
    params: Parameters
    series: dict
    wall_time: float
    n_cells: int
    cached: bool = False


def scene_params(scene: str, params: Parameters | None = None, overrides: dict | None = None) -> Parameters:
    """The parameters both solvers get: `params` (default: the defaults), the paper's fixed stepping
    (`PAPER_STEPPING`: a comparison is of the two methods at the same fixed step, the FEM
    reference's), then the scene's own overrides, then `overrides`."""
    sc = get_scene(scene)
    p = (params or Parameters()).with_overrides({**PAPER_STEPPING, **sc.overrides})
    return p.with_overrides(dict(overrides or {}))


# Numerics fields only fvcell reads: the FEM reference's cached runs must not depend on them (a
# changed fvcell default would otherwise re-run every FEM level).
FEM_IGNORES = ("boundary_velocity",)


def cache_params(method: str, params: Parameters) -> dict:
    """`params` as the cache of `method`'s runs keys and checks them: all of them for fvcell; for the
    FEM reference without the fvcell-only Numerics fields `FEM_IGNORES`."""
    d = params.to_dict()
    if method == "fem":
        d["numerics"] = {k: v for k, v in d["numerics"].items() if k not in FEM_IGNORES}
    return d


def run_key(method: str, scene: str, params: Parameters) -> str:
    blob = json.dumps({"method": method, "scene": scene, "params": cache_params(method, params)}, sort_keys=True)
    n = params.numerics
    return (f"{method}-{scene}-{params.model.load}-c{n.cells}-dt{n.dt:g}-T{n.t_end:g}-"
            f"{hashlib.sha1(blob.encode()).hexdigest()[:10]}")


def run_method(method: str, scene: str, params: Parameters) -> Run:
    """Run one solver with exactly `params` (no scene overrides applied here)."""
    if method == "fv":
        import fvcell

        r = fvcell.run(scene, params, figures=False)
        return Run(method, scene, params, {k: np.asarray(v, float) for k, v in r.series.items()},
                   float(r.wall_time), int(len(r.triangles)))
    if method == "fem":
        from validation import reference

        r = reference.run(scene, params)
        return Run(method, scene, params, dict(r.series), float(r.wall_time), int(r.n_cells))
    raise ValueError(f"unknown method {method!r}: use one of {METHODS}")


def save_run(run: Run, folder: Path) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / (run_key(run.method, run.scene, run.params) + ".npz")
    meta = dict(method=run.method, scene=run.scene, params=run.params.to_dict(), wall_time=run.wall_time,
                n_cells=run.n_cells)
    np.savez(path, meta=json.dumps(meta), **{f"s_{k}": v for k, v in run.series.items()})
    return path


def load_run(method: str, scene: str, params: Parameters, folder: Path) -> Run | None:
    path = Path(folder) / (run_key(method, scene, params) + ".npz")
    if not path.exists():
        return None
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        if (meta["method"] != method or meta["scene"] != scene
                or cache_params(method, Parameters.from_dict(meta["params"])) != cache_params(method, params)):
            return None
        series = {k[2:]: np.asarray(z[k]) for k in z.files if k.startswith("s_")}
    return Run(method, scene, params, series, meta["wall_time"], meta["n_cells"], cached=True)


def get_run(method: str, scene: str, params: Parameters, runs_dir=None, reuse: bool = False) -> Run:
    """Run (or, with `reuse`, load from `runs_dir`) one solver; saves the series to `runs_dir`."""
    if reuse and runs_dir is not None:
        r = load_run(method, scene, params, runs_dir)
        if r is not None:
            return r
    r = run_method(method, scene, params)
    if runs_dir is not None:
        save_run(r, runs_dir)
    return r


def _job(args):
    method, scene, pdict, runs_dir, reuse = args
    return get_run(method, scene, Parameters.from_dict(pdict), runs_dir, reuse)


def get_runs(jobs: list, runs_dir=None, reuse: bool = False, workers: int = 1, log=None) -> list:
    """Run a list of (method, scene, params); `workers` > 1 runs them in parallel processes
    (largest first). Returns the Runs in the order of `jobs`."""
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i][2].numerics.cells * jobs[i][2].numerics.steps)
    args = [(m, s, p.to_dict(), str(runs_dir) if runs_dir else None, reuse) for m, s, p in jobs]
    out = [None] * len(jobs)
    if workers <= 1:
        for i in order:
            out[i] = _job(args[i])
            if log:
                log(_describe(out[i]))
        return out
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futs = {ex.submit(_job, args[i]): i for i in order}
        for f in as_completed(futs):
            out[futs[f]] = f.result()
            if log:
                log(_describe(out[futs[f]]))
    return out


def _describe(r: Run) -> str:
    n = r.params.numerics
    return (f"  {r.method:3s} {r.scene} {r.params.model.load}: {r.n_cells} cells, dt {n.dt:g}, t_end {n.t_end:g}: "
            f"{r.wall_time:.1f} s" + (" (cached)" if r.cached else ""))


# ---------------------------------------------------------------------------------------------
# The comparison


@dataclass
class Comparison:
    scene: str
    params: Parameters
    window: tuple
    fv: Run
    fem: Run
    diffs: dict = field(default_factory=dict)      # quantity -> Difference (FV against FEM)
    drift: dict = field(default_factory=dict)      # method -> myosin drift

    @property
    def t(self):
        return self.fv.series["t"]


def evaluate(scene: str, params: Parameters, window, fv: Run, fem: Run) -> Comparison:
    c = Comparison(scene, params, tuple(float(w) for w in window), fv, fem)
    c.diffs = differences(fv.series, fem.series, c.window)
    c.drift = {m: conservation_drift(r.series["myosin_mass"]) for m, r in (("fv", fv), ("fem", fem))}
    return c


def compare(scene: str, params: Parameters | None = None, window=None, *, runs_dir=None, reuse=False,
            workers: int = 1, log=None) -> Comparison:
    """Run both solvers with the same `params` (scene overrides applied) and compare over `window`
    (default WINDOWS[scene], clipped to t_end)."""
    params = scene_params(scene, params)
    window = default_window(scene, params.numerics.t_end) if window is None else tuple(window)
    if window[1] > params.numerics.t_end + TIME_TOL:
        raise ValueError(f"window end {window[1]} is after t_end = {params.numerics.t_end}")
    fv, fem = get_runs([("fv", scene, params), ("fem", scene, params)], runs_dir, reuse, workers, log)
    return evaluate(scene, params, window, fv, fem)


def default_window(scene: str, t_end: float | None = None):
    t0, t1 = WINDOWS.get(scene, (0.0, t_end if t_end is not None else 1.0))
    return (t0, min(t1, t_end) if t_end is not None else t1)


# ---------------------------------------------------------------------------------------------
# Report


def fmt(x: float) -> str:
    if x == 0:
        return "0"
    if not np.isfinite(x):
        return str(x)
    return f"{x:.2e}"


def settings_lines(params: Parameters) -> list:
    m, n, i = params.model, params.numerics, params.initial
    return [f"- model: load `{m.load}`, rho_tot = {m.rho_tot:g}, periphery `{m.periphery}`, xi = {m.xi:g}, "
            f"a = {m.a:g}, k3 = {m.k3:g}, k4 = {m.k4:g}, d = {m.d:g}, e = {m.e:g}, eta1 = {m.eta1:g}, "
            f"eta2 = {m.eta2:g}, l = {m.l:g}",
            f"- initial perturbation: epsilon = {i.epsilon:g}, seed = {i.seed}, modes = {i.modes} (smooth, D5)",
            f"- numerics: target cells = {n.cells}, dt = {n.dt:g}, t_end = {n.t_end:g} ({n.steps} steps), "
            f"scheme `{n.scheme}` (BE first step, then the paper's 2-SBDF, eqs 3.38-3.40)"]


DEFINITIONS = """\
Definitions (recorded times t_n = n dt in the window W = [T0, T1], both ends included; both solvers
record every step, so no interpolation):

- area, actin_mass, myosin_mass: max over t_n in W of |q_FV(t_n) - q_FEM(t_n)| / |q_FEM(t_n)|
- area_growth, g(t) = area(t)/area(0) - 1 with each method's own initial area (the dynamics alone,
  without the O(h^2) deficit of the polygonal disk, which both meshes have): max over t_n in W of
  |g_FV(t_n) - g_FEM(t_n)| / max over W of |g_FEM|
- centroid: max over t_n in W of |c_FV(t_n) - c_FEM(t_n)| (Euclidean, absolute, in units of the
  initial radius 1), c = (centroid_x, centroid_y)
- "at T0": the same difference at the first time of the window (for T0 = 0 this is the difference of
  the sampled initial data: FV samples the scene's functions at cell centres, FEM at nodes)
- myosin drift (each method alone, whole run): max over n of |M(t_n) - M(0)| / |M(0)|, M = myosin_mass
"""


def report_text(c: Comparison, command: str, figure: str | None) -> str:
    n = c.params.numerics
    t0, t1 = c.window
    lines = [f"# FV against FEM: `{c.scene}`, load `{c.params.model.load}`", "",
             "Regenerate with:", "", "```", command, "```", "", code_version(), "",
             f"FiPy finite volumes (fvcell, cell-centred on triangles, {c.fv.n_cells} cells) against the independent "
             f"P1 evolving-FEM reference (validation/reference, nodal, {c.fem.n_cells} triangles) at the same "
             f"parameters, dt = {n.dt:g}, t in [0, {n.t_end:g}].", "",
             "## Settings", ""] + settings_lines(c.params) + [
             f"- window W = [{t0:g}, {t1:g}]: {WINDOW_REASONS.get(c.scene, 'set on the command line')}", "",
             "## Differences over the window", "", DEFINITIONS,
             "| quantity | max difference in W | at t | at T0 | FV at T1 | FEM at T1 |",
             "|---|---|---|---|---|---|"]
    k1 = int(np.flatnonzero(window_mask(c.t, c.window))[-1])
    for q in QUANTITIES:
        d = c.diffs[q]
        kind = d.kind
        if q == "centroid":
            fv_v = "(%.3e, %.3e)" % (c.fv.series["centroid_x"][k1], c.fv.series["centroid_y"][k1])
            fe_v = "(%.3e, %.3e)" % (c.fem.series["centroid_x"][k1], c.fem.series["centroid_y"][k1])
        else:
            fv_v, fe_v = f"{curve(c.fv.series, q)[k1]:.6f}", f"{curve(c.fem.series, q)[k1]:.6f}"
        lines.append(f"| {q} ({kind}) | {fmt(d.value)} | {d.t:.3f} | {fmt(d.initial)} | {fv_v} | {fe_v} |")
    lines += ["", "## Myosin conservation and cost", "",
              "| method | cells | myosin drift | loop wall time (s) | ms/step |", "|---|---|---|---|---|"]
    for m, r in (("fv", c.fv), ("fem", c.fem)):
        lines.append(f"| {LABELS[m]} | {r.n_cells} | {fmt(c.drift[m])} | {r.wall_time:.1f} | "
                     f"{1e3 * r.wall_time / max(n.steps, 1):.1f} |")
    lines += ["", "Wall times are the time loops' seconds (mesh generation excluded), measured in one process "
              "on a shared machine; treat them as indicative.", ""]
    if figure:
        lines += ["## Curves", "", f"![FV and FEM curves and their differences]({figure})", "",
                  "Left: both methods' curves (the window shaded). Right: FV - FEM, relative to FEM for area, "
                  "actin and myosin mass, absolute for the centroid components.", ""]
    return "\n".join(lines)


def figure(c: Comparison, path: Path, dpi: int = 80) -> Path:
    from fvcell.plotting import file_subplots

    a, b, t = c.fv.series, c.fem.series, c.t
    rows = [("area", "area |Ω|"), ("actin_mass", "∫ρa"), ("myosin_mass", "∫ρm"), ("centroid_x", "centroid x")]
    fig, axes = file_subplots(len(rows), 2, figsize=(9, 8.5), sharex=True)
    for i, (q, lab) in enumerate(rows):
        ax, axd = axes[i]
        ax.plot(t, a[q], "-", lw=1.6, label=LABELS["fv"])
        ax.plot(t, b[q], "--", lw=1.2, label=LABELS["fem"])
        ax.set_ylabel(lab)
        if q == "centroid_x":
            axd.plot(t, a[q] - b[q], lw=1, label="x")
            axd.plot(t, a["centroid_y"] - b["centroid_y"], lw=1, label="y")
            axd.set_ylabel("FV − FEM")
            axd.legend(fontsize=7, loc="best")
        else:
            r = (a[q] - b[q]) / np.abs(b[q])
            axd.plot(t, r, lw=1, color="C2")
            axd.set_ylabel("(FV − FEM)/|FEM|")
            if q == "myosin_mass":      # constant up to round-off: show it against zero, not an offset
                lim = 1.2 * max(np.max(np.abs(r)), 1e-300)
                axd.set_ylim(-lim, lim)
        for x in (ax, axd):
            x.axvspan(*c.window, color="0.9", zorder=0)
            x.grid(alpha=0.3)
        axd.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("t")
    axes[-1, 1].set_xlabel("t")
    fig.suptitle(f"{c.scene}, load {c.params.model.load}: FV {c.fv.n_cells} cells vs FEM {c.fem.n_cells} "
                 f"triangles, dt {c.params.numerics.dt:g}", fontsize=10)
    return save_figure(fig, path, dpi)


def save_figure(fig, path, dpi) -> Path:
    """Lay out and save (creating the folder) a matplotlib figure; return its path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def write_files(obj, out, name: str, command: str, figure_of, text_of) -> Path:
    """`out/name.png` from figure_of(obj, path) and `out/name.md` from text_of(obj, command, png name)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png = figure_of(obj, out / f"{name}.png")
    md = out / f"{name}.md"
    md.write_text(text_of(obj, command, png.name))
    return md


def write_report(c: Comparison, out, name: str, command: str) -> Path:
    return write_files(c, out, name, command, figure, report_text)


def summary(c: Comparison) -> dict:
    """Plain numbers of a comparison (for JSON and tests)."""
    return dict(scene=c.scene, load=c.params.model.load, window=list(c.window),
                cells={"fv": c.fv.n_cells, "fem": c.fem.n_cells}, dt=c.params.numerics.dt,
                diffs={q: dict(value=d.value, t=d.t, initial=d.initial, kind=d.kind)
                       for q, d in c.diffs.items()},
                myosin_drift=c.drift, wall_time={"fv": c.fv.wall_time, "fem": c.fem.wall_time})


def write_json(c: Comparison, path) -> Path:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(summary(c), indent=1))
    return Path(path)


# ---------------------------------------------------------------------------------------------
# Command line (`python -m validation compare ...`)


def command_line(argv=None) -> str:
    """The command that regenerates a report (`--reuse` dropped: it only skips identical runs)."""
    argv = sys.argv[1:] if argv is None else argv
    return "python -m validation " + shlex.join(a for a in argv if a != "--reuse")


def add_common(p):
    p.add_argument("scene", choices=sorted(SCENES), help="scene name")
    p.add_argument("--t-end", type=float, default=None, help="end time (default: the window's end)")
    p.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                   help="comparison window (default: paper-uniform [0, 1], paper-polarized [0, 2])")
    p.add_argument("--load", choices=LOADS, default=None, help="active-stress load, decision D1 of docs/model.md (default total-stress)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="any parameter by name, e.g. rho_tot=16")
    p.add_argument("--runs", default="results/validation/runs",
                   help="folder for the raw series of each run (.npz; default results/validation/runs)")
    p.add_argument("--reuse", action="store_true",
                   help="reuse runs saved in --runs with identical settings instead of re-running")
    p.add_argument("--jobs", type=int, default=1, help="solver runs in parallel processes (default 1)")


def add_arguments(p):
    add_common(p)
    p.add_argument("--cells", type=int, default=None, help="target number of triangles (default 5000)")
    p.add_argument("--dt", type=float, default=None, help="time step (default 1e-3)")
    p.add_argument("--out", default="results/validation", help="folder for the report and figure")
    p.add_argument("--name", default=None, help="report file stem (default compare-SCENE-LOAD)")


def resolve(args, extra: dict) -> tuple:
    """(params, window) from the common arguments: the window defaults per scene, t_end to its end."""
    over = parse_assignments(args.set)
    over.update({k: v for k, v in extra.items() if v is not None})
    if args.load is not None:
        over["load"] = args.load
    p = scene_params(args.scene, None, over)
    if args.window is not None:
        window = tuple(args.window)
    else:
        window = WINDOWS.get(args.scene, (0.0, p.numerics.t_end))
        if args.t_end is not None:
            window = (window[0], min(window[1], args.t_end))
    t_end = args.t_end if args.t_end is not None else window[1]
    p = p.with_overrides({"t_end": t_end})
    return p, window


def main(args, argv=None) -> int:
    p, window = resolve(args, {"cells": args.cells, "dt": args.dt})
    name = args.name or f"compare-{args.scene}-{p.model.load}"
    print(f"compare {args.scene} (load {p.model.load}): cells {p.numerics.cells}, dt {p.numerics.dt:g}, "
          f"t_end {p.numerics.t_end:g}, window {window}")
    start = time.perf_counter()
    c = compare(args.scene, p, window, runs_dir=args.runs, reuse=args.reuse, workers=args.jobs, log=print)
    md = write_report(c, args.out, name, command_line(argv))
    write_json(c, Path(args.runs) / f"{name}.json")
    for q, d in c.diffs.items():
        print(f"  {q:12s} max {d.kind} diff {d.value:.3e} at t = {d.t:.3f} "
              f"(at T0 {d.initial:.3e})")
    print(f"  myosin drift: FV {c.drift['fv']:.2e}, FEM {c.drift['fem']:.2e}")
    print(f"wrote {md} ({time.perf_counter() - start:.0f} s)")
    return 0
