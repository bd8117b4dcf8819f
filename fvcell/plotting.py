"""Matplotlib figures of a run (imported only when a figure is asked for).

- fields.png: ρa, ρm and |β| on the deformed mesh at t = 0, T/4, T/2, 3T/4, T (paper Figs 1–3);
- mesh.png: the initial and final mesh (Fig 3E–F);
- curves.png: area, ∫ρa, ∫ρm (and total actin) against t (Fig 4).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
import numpy as np  # noqa: E402


def _field(ax, points, tri, values, title, cmap="viridis"):
    # antialiased=False: no seams between the triangles, and Agg draws them faster
    pc = PolyCollection(points[tri], array=values, cmap=cmap, edgecolors="none", antialiased=False)
    ax.add_collection(pc)
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=7)
    plt.colorbar(pc, ax=ax, shrink=0.8).ax.tick_params(labelsize=7)


def field_figure(result, path=None):
    """ρa, ρm, |β| (rows) at the snapshot times (columns), in one frame, so that the motion shows."""
    times = sorted(result.snapshots)
    fig, axes = plt.subplots(3, len(times), figsize=(3.1 * len(times), 8.4), squeeze=False, sharex=True, sharey=True)
    for j, t in enumerate(times):
        pts, ra, rm, speed = result.snapshots[t]
        _field(axes[0, j], pts, result.triangles, ra, f"F-actin ρa, t = {t:.3g}")
        _field(axes[1, j], pts, result.triangles, rm, f"myosin ρm, t = {t:.3g}", cmap="magma")
        if speed is not None:
            _field(axes[2, j], pts, result.triangles, speed, f"speed |β|, t = {t:.3g}", cmap="plasma")
    allp = np.concatenate([result.snapshots[t][0] for t in times])
    axes[0, 0].set_xlim(allp[:, 0].min() - 0.05, allp[:, 0].max() + 0.05)
    axes[0, 0].set_ylim(allp[:, 1].min() - 0.05, allp[:, 1].max() + 0.05)
    for ax in axes.flat:
        ax.set_aspect("equal")
        ax.label_outer()
    fig.suptitle(f"{result.scene}: fields on the deformed mesh", fontsize=11)
    # fixed margins: tight_layout over 30 axes (panels and colour bars) took a third of the figure's time
    fig.subplots_adjust(left=0.04, right=0.98, bottom=0.04, top=0.92, wspace=0.25, hspace=0.25)
    return _finish(fig, path, tight=False)


def mesh_figure(result, path=None):
    times = sorted(result.snapshots)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5))
    for ax, t in zip(axes, (times[0], times[-1])):
        pts = result.snapshots[t][0]
        ax.triplot(pts[:, 0], pts[:, 1], result.triangles, lw=0.3, color="k")
        ax.set_aspect("equal")
        ax.set_title(f"mesh at t = {t:.3g}", fontsize=10)
    return _finish(fig, path)


def curves_figure(result, path=None):
    """Area, F-actin mass, myosin drift, centroid x against t; an adaptive run adds its step sizes."""
    s = result.series
    adaptive = result.params.numerics.adaptive and len(s["t"]) > 1
    fig, axes = plt.subplots(1, 5 if adaptive else 4, figsize=(18.5 if adaptive else 15, 3.4))
    m = s["myosin_mass"]
    panels = [("area", s["area"], "area |Ω|"), ("actin_mass", s["actin_mass"], "F-actin ∫ρa"),
              ("myosin_mass", m / m[0] - 1, "myosin ∫ρm / ∫ρm(0) − 1"), ("centroid_x", s["centroid_x"], "centroid x")]
    for ax, (key, values, label) in zip(axes, panels):
        ax.plot(s["t"], values, lw=1.5)
        ax.set_xlabel("t")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    axes[1].plot(s["t"], s["total_actin"], "--", lw=1, label="total actin (≡ ρtot, D6)")
    axes[1].legend(fontsize=7)
    axes[2].set_title(f"myosin drift ∫ρm/∫ρm(0) − 1 (max {np.max(np.abs(m / m[0] - 1)):.1e})", fontsize=10)
    if adaptive:
        st = result.stepping
        axes[4].semilogy(s["t"][1:], np.diff(s["t"]), ".", ms=2)
        axes[4].set_title(f"step τ (rtol {result.params.numerics.rtol:g}; {st.get('steps', '?')} steps, "
                          f"{st.get('rejected', 0)} rejected)", fontsize=10)
        axes[4].set_xlabel("t")
        axes[4].grid(alpha=0.3, which="both")
    fig.suptitle(f"{result.scene}: ρtot = {result.params.model.rho_tot:g}, load {result.params.model.load}",
                 fontsize=11)
    return _finish(fig, path)


def _finish(fig, path, tight=True):
    """Save and close when a path is given (files); otherwise return the figure (notebooks)."""
    if tight:
        fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def all_figures(result, out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if result.snapshots:
        field_figure(result, out / "fields.png")
        mesh_figure(result, out / "mesh.png")
    if len(result.series["t"]) > 1:
        curves_figure(result, out / "curves.png")
