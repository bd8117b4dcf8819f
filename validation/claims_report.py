"""The claims study's outputs under `docs/claims/`: claims.md (the report, each section beside the
paper's sentence), claims.csv (every run), claims.json (the tables, read by notebook 02) and the
figures, each naming the command that regenerates it."""
from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

from .claims import ETA1, GRID, METHODS, UNIFORM, Plan
from .claims_analysis import LIN_TOL, ok_runs, fitted_order
from .docs import code_version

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


def _save(fig, path, foot, bottom):
    """Write `fig` to `path` with the regenerating command `foot` along its lower edge; returns path."""
    fig.text(0.01, 0.005, foot, fontsize=7)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    fig.savefig(path, dpi=110)
    return path


def figures(res, out: Path, cmd):
    from fvcell.plotting import file_subplots
    import numpy as np

    plan, ex, th, bd = res["plan"], res["expansion"], res["thresholds"], res["boundary"]
    paths = {}
    foot = f"regenerate: {cmd}"
    # expansion: curve, residuals of the growing-branch fit, local slope
    fig, axs = file_subplots(1, 3, figsize=(15, 4.4))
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
    paths["expansion"] = _save(fig, out / "expansion.png", foot, bottom=0.03)

    # threshold: every evaluation of the searches near the zero, per method and resolution
    fig, axs = file_subplots(1, len(plan.t_checks), figsize=(5 * len(plan.t_checks), 4), squeeze=False)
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
    paths["threshold"] = _save(fig, out / "threshold.png", foot, bottom=0.04)

    # η1: the sweep at ρtot = 10 and the grow/shrink boundary
    fig, axs = file_subplots(1, 2, figsize=(11, 4.4))
    for m in METHODS:
        rows = sorted(ok_runs(res["evaluations"], "eta1", method=m), key=lambda e: e["eta1"])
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
    paths["eta1"] = _save(fig, out / "eta1.png", foot, bottom=0.04)

    # events: area curves at ρtot = 10 per mesh; peak time against the cell count
    ev = res["events"]
    if ev:
        fig, axs = file_subplots(1, 3, figsize=(15, 4.2))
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
        paths["events"] = _save(fig, out / "events.png", foot, bottom=0.04)

    # events over the sweep, and the polarized cell's speed
    fig, axs = file_subplots(1, 3, figsize=(15, 4.2))
    for m in METHODS:
        rows = sorted(ok_runs(res["evaluations"], "sweep", method=m, load="total-stress"), key=lambda e: e["rho_tot"])
        axs[0].plot([e["rho_tot"] for e in rows], [e["t_peak"] for e in rows], label=f"{m}: area peak", mfc="none",
                    **STYLE[m])
        axs[0].plot([e["rho_tot"] for e in rows], [e["t_switch"] for e in rows], ls=":", label=f"{m}: actin switch",
                    color=STYLE[m]["color"], marker="x")
        pr = sorted([e for e in ok_runs(res["evaluations"], "polarized", method=m) if abs(e["eta1"] - 1) < 1e-12],
                    key=lambda e: e["rho_tot"])
        pe = sorted([e for e in ok_runs(res["evaluations"], "polarized", method=m) if abs(e["rho_tot"] - 10) < 1e-12],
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
    paths["speed"] = _save(fig, out / "events-and-speed.png", foot, bottom=0.04)
    return paths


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
    L = ["# The paper's claims as numbers: fvcell and the FEM reference", "",
         f"Regenerate: `{cmd}` (cached runs in the JSON-lines cache are reused; delete it for a fresh study).", "",
         code_version(), "",
         f"- {n_runs} runs, {cpu:.0f} s of run time in all (one BLAS thread each). " + (
             "Made by " + "; ".join(f"ended {s['date']}: {s['new_runs']} new runs in {s['wall']:.0f} s of wall time with "
                                    f"{s['workers']} worker processes ({s['load']}" + (f"; {s['note']}" if s.get("note")
                                                                                       else "") + ")"
                                    for s in res.get("sessions", []))
             + f"; {sum(s['wall'] for s in res['sessions']):.0f} s in all." if res.get("sessions")
             else f"This invocation: {res['wall']:.0f} s. {load}"),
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
            e = ok_runs(res["evaluations"], "eta1", method=m, eta1=float(fct))
            bad = [x for x in res["evaluations"] if "eta1" in x["purposes"] and x["method"] == m
                   and abs(x["eta1"] - fct) < 1e-12 and x["status"] != "ok"]
            vals.append(f"{100 * e[0][f'change_{T:g}']:+.2f} %" if e else
                        (f"failed: {bad[0]['message'][:110]}" if bad else "–"))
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
          "state. Peak: the first maximum of A(t) after t = 0.1 from which the area falls by at least 1e-4 A(0) before "
          "rising past it (`claims.first_peak`; time and height from the parabola through the three grid points, grid "
          f"{GRID:g}); A(4)/A_peak − 1 > 0 means the area grew again after it. Switch: the time of the fastest fall of "
          f"∫ρa, on the grid. fvcell rtol {plan.event_rtol:g}, FEM dt {plan.base.dt:g}.",
          ""]
    if ev:
        L += [f"![events]({paths['events'].name})", "",
              "| method | cells | peak time | A_peak/A(0) | A(4)/A_peak − 1 | switch time (grid 0.01) | ∫ρa drop after switch "
              "| change(4) | \\|c(4)\\| | steps | wall [s] |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for (m, c), e in sorted(ev.items()):
            L.append(f"| {m} | {e['cells_actual']} | {_f(e['t_peak'])} | {_f(e['area_peak'], '{:.5f}')} | "
                     f"{_f(e.get('after_peak', math.nan), '{:+.5f}')} | {_f(e['t_switch'], '{:.2f}')} | "
                     f"{_f(e['switch_drop'], '{:.3f}')} | {_f(100 * e['change_4'], '{:+.2f} %')} | "
                     f"{math.hypot(e['centroid_x'], e['centroid_y']):.1e} | {e['steps']} | {e['wall']:.0f} |")
        L += [""] + _event_convergence(ev)
    rows = {(m, ld): sorted(ok_runs(res["evaluations"], "sweep", method=m, load=ld), key=lambda e: e["rho_tot"])
            for m in METHODS for ld in plan.loads}
    L += ["", f"Events over the sweep (base resolution): ![events over the sweep]({paths['speed'].name})", "",
          "Peak and switch as in the table above; |c(T)|: the centroid's distance from the origin at T (a loss of "
          "the disk's symmetry moves it; the initial perturbation alone gives ~1e-5). paper-weak-form: its switch "
          "time (the interior's collapse to the low state, D5).", "",
          "| ρtot | " + " | ".join(f"{m} peak t | {m} switch t | {m} \\|c(T)\\|" for m in METHODS)
          + "".join(f" | {m} weak-form switch t" for m in METHODS if (m, "paper-weak-form") in rows) + " |",
          "|---" * (4 * len(METHODS) + 1) + "|"]
    for rho in plan.rho_sweep:
        cells = []
        for m in METHODS:
            e = [r for r in rows[(m, "total-stress")] if r["rho_tot"] == rho]
            cells += [_f(e[0]["t_peak"], "{:.3f}") if e else "–", _f(e[0]["t_switch"], "{:.2f}") if e else "–",
                      _f(math.hypot(e[0]["centroid_x"], e[0]["centroid_y"]), "{:.1e}") if e else "–"]
        for m in METHODS:
            if (m, "paper-weak-form") in rows:
                e = [r for r in rows[(m, "paper-weak-form")] if r["rho_tot"] == rho]
                cells.append(_f(e[0]["t_switch"], "{:.2f}") if e else "–")
        L.append(f"| {rho:g} | " + " | ".join(cells) + " |")
    L += [""]
    pev = sorted(ok_runs(res["evaluations"], "polar-events"), key=lambda e: (e["method"], e["cells"]))
    pfail = [e for e in res["evaluations"] if e["scene"] == "paper-polarized" and e["status"] != "ok"]
    pev = list({e["key"]: e for e in pev + ok_runs(res["evaluations"], "polarized", rho_tot=10.0, eta1=1.0)}.values())
    if pev:
        L += ["paper-polarized, ρtot = 10: the actin switch and the speed against the mesh (fvcell with rtol "
              f"{plan.event_rtol:g}, sbdf2-newton, and with rtol {plan.base.rtol:g} at {plan.base.cells} cells).", "",
              "| method | cells | steps | switch time (grid 0.01) | ∫ρa drop after switch | β_x(4) | change(4) | wall [s] |",
              "|---|---|---|---|---|---|---|---|"]
        for e in sorted(pev, key=lambda e: (e["method"], e["cells"], bool(e.get("fixed")))):
            how = f"τ {e['step']:g}" if e["method"] == "fem" or e.get("fixed") else f"rtol {e['step']:g}"
            L.append(f"| {e['method']} | {e['cells_actual']} | {how}: {e['steps']} | {_f(e['t_switch'], '{:.2f}')} | "
                     f"{_f(e['switch_drop'], '{:.3f}')} | {e['velocity_x']:.5f} | {100 * e['change_4']:+.2f} % | "
                     f"{e['wall']:.0f} |")
        L += [""] + [f"- failed: `{e['key']}`: {e['message']}" for e in pfail] + [""]

    L += ["## 5. The polarized cell's speed", "",
          f"Centroid velocity β_x at T = {T:g} of paper-polarized (base resolution; second-order backward difference "
          "of the centroid on the output grid).", "", "| ρtot | η1 | " + " | ".join(METHODS) + " | gap |",
          "|---|---|---|---|---|"]
    pol = {}
    for e in ok_runs(res["evaluations"], "polarized"):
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
            orders = [fitted_order([n for n, _ in ok[i:i + 3]], [t for _, t in ok[i:i + 3]]) for i in range(len(ok) - 2)]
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

    keep = {k: res[k] for k in ("expansion", "thresholds", "boundary")}
    keep["sessions"] = res.get("sessions", [])       # the invocations that ran the study (wall, workers, load)
    keep["study_wall"] = sum(s["wall"] for s in keep["sessions"]) if keep["sessions"] else res["wall"]
    keep["plan"] = res["plan"]
    keep["events"] = {k: {x: e[x] for x in ("cells_actual", "t_peak", "area_peak", "t_switch", "change_4", "wall")
                          if x in e} for k, e in res["events"].items()}
    return conv(keep)
