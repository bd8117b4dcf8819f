"""Mutation check (issue 16): break the numerics in small, plausible ways, one at a time, in a scratch
copy of the repository, run a fast subset of the default tests against each, and report which test
caught it. Every mutation must be caught; a snippet that no longer applies is a failure of the check
("did not apply"), never skipped.

    nice -n 10 python benchmarks/mutations.py                 # copy of the working tree
    python benchmarks/mutations.py --source HEAD              # copy of the last commit (git archive)
    python benchmarks/mutations.py --only issue-k3 geometry-cross-sign --timeout 300
    nice -n 10 python benchmarks/mutations.py --source HEAD --group numerics   # docs/mutations.md
    python benchmarks/mutations.py --source HEAD --group claims --tests tests/test_claims.py --md docs/claims/mutations.md

Writes docs/mutations.md (the committed report) and results/mutations.json (git-ignored). Exit
status 1 if any mutation was not caught, did not apply, or the unmutated baseline fails.

The copy never touches the live tree: the working tree (or HEAD) is copied to a temporary folder, each
mutation rewrites one file there and restores it afterwards, and pytest runs in the copy with
PYTHONPATH pointing at it (which takes precedence over the editable install). Tests run in the
order of TESTS with -x, so the test named is the first of the subset that fails.

Mutations are data (MUTATIONS): id, file, the exact old snippet (it must occur exactly once), the new
snippet, and what it means. They are written against the numerics after the FiPy-engine change
(commit 1befd7a: the loads in stress.py, the terms in terms.py, the solvers in solvers.py); the
first run, before that change (commit 24d03b6), used the same mutations at their old places
(force_balance.py, transport.py) and is kept in docs/mutations.md. When the code is rewritten again,
update the snippets that stop applying.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    id: str
    file: str
    old: str
    new: str
    description: str


MUTATIONS = [
    # --- the audit's table (issue 16) ---------------------------------------------------------
    Mutation("issue-gamma-left", "fvcell/transport.py",
             "return 0.5 * (u[topo.left] + u[r])", "return u[topo.left] + 0.0 * u[r]",
             "myosin Γ face value taken from the left cell instead of the two cells' mean (transport.face_average)"),
    Mutation("issue-diffusivity-half", "fvcell/kinetics.py",
             "return 1.0 / (1.0 + model.a * np.asarray(rho_a, float))",
             "return 1.0 / (1.0 + 0.5 * model.a * np.asarray(rho_a, float))",
             "myosin diffusivity 1/(1 + aρa) changed to 1/(1 + 0.5aρa) (kinetics.myosin_diffusivity)"),
    Mutation("issue-paper-boundary-cell", "fvcell/stress.py",
             "ff[bnd] = 0.5 * (fv[geom.a[bnd]] + fv[geom.b[bnd]])", "ff[bnd] = f[topo.left[bnd]]",
             "paper-weak-form boundary face value of f taken from the cell instead of interpolated (stress.loads)"),
    Mutation("issue-active-one-sided", "fvcell/stress.py",
             "ff[interior] = 0.5 * (f[topo.left[interior]] + f[topo.right[interior]])",
             "ff[interior] = f[topo.left[interior]]",
             "interior face value of the active stress taken one-sided (stress.loads)"),
    Mutation("issue-centre-weights", "fvcell/geometry.py",
             "cen = points[tri].mean(1)",
             "cen = 0.4 * points[tri[:, 0]] + 0.3 * points[tri[:, 1]] + 0.3 * points[tri[:, 2]]",
             "cell centres moved off the centroid, weights (0.4, 0.3, 0.3) (geometry.geometry)"),
    Mutation("issue-stiff-first-order", "fvcell/schemes.py",
             'SBDF2_STIFF = Scheme("sbdf2-stiff", (1.5, -2.0, 0.5), (0.0, 0.0), 2, "decay+nonlocal", (2.0, -1.0), "be-stiff")',
             'SBDF2_STIFF = Scheme("sbdf2-stiff", (1.5, -2.0, 0.5), (0.0, 0.0), 2, "decay+nonlocal", (1.0, 0.0), "be-stiff")',
             "sbdf2-stiff extrapolation of g* made first order, ρaⁿ instead of 2ρaⁿ − ρaⁿ⁻¹ (schemes)"),
    Mutation("issue-k3", "fvcell/kinetics.py",
             "return (model.k3 * rho_a**2 / (1 + rho_a**2) + model.k4) * rho_cyt_value - model.e * rho_a",
             "return (1.01 * model.k3 * rho_a**2 / (1 + rho_a**2) + model.k4) * rho_cyt_value - model.e * rho_a",
             "k3 scaled by 1.01 in the actin reaction (kinetics.reaction)"),
    # --- one or more per numerics module -----------------------------------------------------
    Mutation("geometry-cross-sign", "fvcell/geometry.py",
             "gn = np.bincount(pat.gn[0], (-et / en)[f] * term, len(pat.gn[1]))",
             "gn = np.bincount(pat.gn[0], (et / en)[f] * term, len(pat.gn[1]))",
             "sign of the non-orthogonal (cross-diffusion) correction of the face gradient flipped (geometry)"),
    Mutation("geometry-interp-unweighted", "fvcell/geometry.py",
             "w = 1.0 / np.sum(dx * dx, 1)\n    x, y", "w = 1.0 / np.sqrt(np.sum(dx * dx, 1))\n    x, y",
             "vertex interpolation weights 1/|x_c − x_v| instead of 1/|x_c − x_v|² (geometry.plane_first_row; still linear-exact)"),
    Mutation("transport-no-lengths", "fvcell/terms.py",
             "return laplacian(g, np.asarray(gamma_face, float) * g.lengths)",
             "return laplacian(g, np.asarray(gamma_face, float) * np.mean(g.lengths))",
             "diffusive flux with the mean face length instead of each face's |f| (terms.diffusion_matrix, "
             "the ConsistentDiffusionTerm of both species)"),
    Mutation("transport-decay-half", "fvcell/transport.py",
             "right = right + ImplicitReactionTerm(-model.e, var=self.rho_a)",
             "right = right + ImplicitReactionTerm(-0.5 * model.e, var=self.rho_a)",
             "implicit actin decay with e/2 (transport.Transport, the stiff and Newton schemes)"),
    Mutation("force-balance-eta1-sign", "fvcell/stress.py",
             "- model.eta1 * np.asarray(rho_m, float)", "+ model.eta1 * np.asarray(rho_m, float)",
             "sign of the myosin contractility in f = δη2ρa − η1ρm flipped (stress.active_stress)"),
    Mutation("force-balance-no-split", "fvcell/terms.py",
             "delta = np.zeros(self.topo.n_cells) if self.delta is None else self.delta",
             "delta = np.zeros(self.topo.n_cells)",
             "interface vertices of δ no longer interpolated side by side (terms.ViscousStress)"),
    Mutation("force-balance-no-rotation-multiplier", "fvcell/force_balance.py",
             "lam_r = float(u1 @ u2 / (u2 @ u2))", "lam_r = 0.0",
             "the rotational multiplier λrot of the bordered solve dropped (solvers, the force-balance solver)"),
    Mutation("kinetics-area-pi", "fvcell/kinetics.py",
             "return (rho_tot - actin_mass) / area", "return (rho_tot - actin_mass) / np.pi",
             "ρcyt divided by π instead of the current area |Ω| (kinetics.rho_cyt)"),
    Mutation("schemes-sbdf2-reaction-first-order", "fvcell/schemes.py",
             'SBDF2 = Scheme("sbdf2", (1.5, -2.0, 0.5), (2.0, -1.0), 2)',
             'SBDF2 = Scheme("sbdf2", (1.5, -2.0, 0.5), (1.0, 0.0), 2)',
             "2-SBDF reaction not extrapolated (Rⁿ instead of 2Rⁿ − Rⁿ⁻¹) (schemes)"),
    Mutation("schemes-feedback-no-k4", "fvcell/schemes.py",
             "return model.k3 * rho_a**2 / (1 + rho_a**2) + model.k4",
             "return model.k3 * rho_a**2 / (1 + rho_a**2)",
             "k4 dropped from the feedback g(ρa) of the decay / stiff schemes (schemes.feedback)"),
    Mutation("stepper-myosin-gamma-from-rho-m", "fvcell/stepper.py",
             "gam = myosin_diffusivity(lev.rho_a, m)",
             "gam = myosin_diffusivity(lev.rho_m, m)",
             "myosin diffusivity evaluated from ρm instead of ρa (stepper)"),
    Mutation("stepper-new-volumes", "fvcell/stepper.py",
             "V = lev.geom.volumes\n            Ra = scheme.history", "V = g.volumes\n            Ra = scheme.history",
             "level-n masses Vρ taken with the new mesh's volumes (stepper)"),
    Mutation("motion-advance-scaled", "fvcell/motion.py",
             "return points + dt * vertex_velocity_value", "return points + 1.01 * dt * vertex_velocity_value",
             "mesh update x + 1.01 τ v instead of x + τ v (motion.advance)"),
    Mutation("mesh-ring-off-l", "fvcell/mesh.py",
             "rows = [(nb, 1.0, 0.0), (nl, l, np.pi / nl)]", "rows = [(nb, 1.0, 0.0), (nl, 0.99 * l, np.pi / nl)]",
             "the periphery ring of vertices at r = 0.99 l instead of l (mesh.disk_mesh)"),
    # --- the solvers' tolerance and warm starts (issue 13) --------------------------------------------
    Mutation("solvers-balance-off", "fvcell/solvers.py",
             "return x + residual_sum / column_sum if column_sum != 0.0 else x", "return x",
             "transport solutions not balanced after the 1e-12 BiCGSTAB stop (solvers.balance)"),
    Mutation("viscous-start-one-solution", "fvcell/solvers.py",
             "rhs[:, j], [x[:, j] for x in xs], thr[j])", "rhs[:, j], [x[:, j] for x in xs[:1]], thr[j])",
             "viscous warm start from the last solution only, not the minimal-residual combination of the last KEEP (solvers.KeptFactorKrylov._start)"),
    Mutation("motion-ok-area-loose", "fvcell/motion.py",
             "and np.all(np.abs(area_change) <= max_area_change))",
             "and np.all(np.abs(area_change) <= 10 * max_area_change))",
             "the per-step motion check lets a cell change its area by 10x the bound (motion.motion_ok)"),
    Mutation("rank-one-matvec-dropped", "fvcell/solvers.py",
             "matvec=lambda v: A @ v + a * (w @ v), dtype=float)", "matvec=lambda v: A @ v, dtype=float)",
             "the actin solve's mat-vec without the rank-one G-actin coupling (solvers.jacobi_bicgstab)"),
    Mutation("rank-one-fallback-sign", "fvcell/solvers.py",
             "x = x - z * ((w @ x) / (1.0 + w @ z))", "x = x + z * ((w @ x) / (1.0 + w @ z))",
             "Sherman-Morrison's sign flipped in the rank-one solve's LU fallback (solvers.jacobi_bicgstab)"),
    # --- issue 13, 2026-12-17: the growth bound's estimate and the tied solve tolerances --------
    Mutation("growth-pool-sign", "fvcell/growth.py",
             "- (v @ a) * (V @ v))  # vᵀVJv", "+ (v @ a) * (V @ v))  # vᵀVJv",
             "sign of the G-actin pool's rank one flipped in the growth rate's Rayleigh quotient (growth.GrowthMode)"),
    Mutation("growth-restore-age", "fvcell/control.py",
             "return cls(**kw, growth=GrowthMode(**growth))",
             "return cls(**kw, growth=GrowthMode(**{k: v for k, v in growth.items() if k != 'age'}))",
             "the growth estimate's age (calls since its sweep) not restored from the checkpoint (control.Controller.from_state)"),
    Mutation("solve-tolerance-untied", "fvcell/solvers.py",
             "return max(RTOL, VISCOUS_PER_RTOL * rtol), max(TRANSPORT_RTOL, TRANSPORT_PER_RTOL * rtol)",
             "return max(RTOL, 1e3 * VISCOUS_PER_RTOL * rtol), max(TRANSPORT_RTOL, TRANSPORT_PER_RTOL * rtol)",
             "the viscous solve tolerance of an adaptive run 1000x looser, 0.1 rtol (solvers.solve_tolerances)"),
    Mutation("stepper-ab2-weights-halved", "fvcell/stepper.py",
             "move = (1 + omega / 2) * vel - (omega / 2) * h.vertex",
             "move = (1 + omega / 4) * vel - (omega / 4) * h.vertex",
             "the Adams-Bashforth 2 mesh move's weights (1 + ω/2, −ω/2) halved to (1 + ω/4, −ω/4) (stepper.attempt)"),
    Mutation("stepper-gamma-m-frozen", "fvcell/stepper.py",
             "gam = gam * (gam / myosin_diffusivity(h.va / h.volumes, m)) ** omega", "pass",
             "the myosin diffusivity not extrapolated with extrapolation = linear: Γm frozen at ρaⁿ (stepper.attempt)"),
    # --- the step's validators and the step-size policies (issue 29) ---------------------------
    Mutation("checks-positivity-off", "fvcell/checks.py",
             "    if lo < -tolerance:", "    if lo < -1e300:",
             "the positivity check never fails (checks.positivity)"),
    Mutation("checks-shape-bound-tenth", "fvcell/checks.py",
             "if not np.isfinite(q[worst]) or q[worst] < min_quality:",
             "if not np.isfinite(q[worst]) or q[worst] < 0.1 * min_quality:",
             "the shape check's bound a tenth of MIN_QUALITY (checks.shape)"),
    Mutation("checks-motion-off", "fvcell/checks.py",
             "    if not motion_ok(old_points, new_points, triangles):",
             "    if False and not motion_ok(old_points, new_points, triangles):",
             "the motion check never runs (checks.motion)"),
    Mutation("checks-period2-growing-only", "fvcell/checks.py",
             "min(amp) > self.bound and amp[-1] >= amp[0]:", "min(amp) > self.bound and amp[-1] >= 2 * amp[0]:",
             "the period-2 check fails only an oscillation that doubles over its window (checks.Period2)"),
    Mutation("control-fixed-one-short", "fvcell/control.py",
             "        return level.n >= self.steps", "        return level.n >= self.steps - 1",
             "fixed steps stop one step before T (control.FixedSteps.done)"),
    Mutation("control-estimate-zeroth-order", "fvcell/control.py",
             "pred = (1 + omega) * lev.geom.volumes * now - omega * old", "pred = lev.geom.volumes * now",
             "the error estimate against level n itself, not the extrapolation of n−1 and n (control.local_error)"),
    Mutation("stepper-flow-failure-retried", "fvcell/stepper.py",
             "lev, err.check, retry=False) from err", "lev, err.check, retry=True) from err",
             "a failure of level n's own flow retried at smaller steps (stepper.flow_now; the run loop computes "
             "that flow for the series first, so the test drives ErrorControl.advance directly)"),
    Mutation("prefetch-old-geometry", "fvcell/stepper.py",
             "self.flow.prefetch(g)", "self.flow.prefetch(lev.geom)",
             "the force balance's prefetch computed for the old level's geometry (stepper.attempt)"),
    Mutation("prefetch-not-awaited", "fvcell/simulation.py",
             "        self._wait()\n        if self.balance is None or self.balance.mesh.geom is not level.geom:",
             "        if self.balance is None or self.balance.mesh.geom is not level.geom:",
             "the flow does not wait for the prefetch thread (ForceBalanceFlow.__call__): its errors are lost"),
    Mutation("checkpoint-history-step", "fvcell/checkpoint.py",
             'float(state["prev_dt"]))', '2.0 * float(state["prev_dt"]))',
             "the restored history's step τ_{n−1} doubled (checkpoint.restore)"),
    # --- the boundary vertices' quadratic rows (issue 33) ---------------------------------------------
    Mutation("boundary-rows-xy-dropped", "fvcell/boundary_rows.py",
             "x * x, x * y, y * y], -1)", "x * x, x * x * x, y * y], -1)",
             "the quadratic's x·y column replaced by x³ (boundary_rows.weights; no longer exact for quadratics)"),
    Mutation("boundary-rows-origin-shifted", "fvcell/boundary_rows.py",
             "dx = centres[self.cells] - points[self.vertices][:, None, :]",
             "dx = centres[self.cells] - 0.999 * points[self.vertices][:, None, :]",
             "the fit's origin at 0.999 x_v instead of the vertex (boundary_rows.weights)"),
    Mutation("boundary-rows-not-applied", "fvcell/force_balance.py",
             "vertex[q.vertices] = q.apply(q.weights(self.mesh.points, geom.centres), beta)",
             "vertex[q.vertices] = vertex[q.vertices]",
             "the run keeps P's planes at the boundary vertices though the quadratic is chosen (ForceBalance.solve)"),
    # --- the transport's warm start over its kept solutions (issue 31) ------------------------------
    Mutation("transport-warm-start-unused", "fvcell/solvers.py",
             "x0=np.asarray(x, float), kept=self.kept)", "x0=np.asarray(x, float), kept=())",
             "the myosin solver starts from the guess alone, its kept solutions unused (JacobiBiCGSTAB._solve_)"),
    Mutation("transport-warm-start-gram-schmidt-sign", "fvcell/solvers.py",
             "                w = w - a * q\n", "                w = w + a * q\n",
             "the warm start's Gram–Schmidt adds the projections instead of removing them (solvers.projected_start)"),
    Mutation("transport-reset-dropped", "fvcell/stepper.py",
             "        if self.transport is not None:\n            self.transport.reset()",
             "        if False:\n            self.transport.reset()",
             "the transport solvers' kept solutions survive a checkpoint (Stepper.reset_solvers)"),
    # --- the claims study (issue 14): its root finder, run metrics and parameters -------------------
    Mutation("claims-jump-factor", "validation/claims.py",
             'kind = "jump" if abs(df) > jump_min and slope > 20 * scale else "smooth"',
             'kind = "jump" if abs(df) > jump_min and slope > 0.2 * scale else "smooth"',
             "smooth/jump verdict: bracket slope against 0.2 × the sweep's slope instead of 20 × (claims.classify)"),
    Mutation("claims-bracket-widest", "validation/claims.py",
             "            best = (x0, x1)\n", "            best = best or (xs[0], xs[-1])\n",
             "final bracket: the first evaluated pair around the root instead of the narrowest (claims.bracket_root)"),
    Mutation("claims-velocity-stencil", "validation/claims.py",
             "vx = (3 * cx[-1] - 4 * cx[-2] + cx[-3]) / (2 * h)", "vx = (3 * cx[-1] - 4 * cx[-2] + cx[-3]) / h",
             "centroid velocity: backward difference divided by h instead of 2h (claims.metrics)"),
    Mutation("claims-peak-vertex", "validation/claims.py",
             "s = 0.5 * (y0 - y2) / den if den < 0 else 0.0", "s = -0.5 * (y0 - y2) / den if den < 0 else 0.0",
             "area peak: the parabola's vertex offset with the wrong sign (claims.metrics)"),
    Mutation("claims-change-index", "validation/claims.py",
             'out[f"change_{T:g}"] = float(r[i] - 1)', 'out[f"change_{T:g}"] = float(r[i - 1] - 1)',
             "change(T) read one output time early (claims.metrics)"),
    Mutation("claims-eta1-factor", "validation/claims.py",
             'eta1=s["eta1"] * ETA1, load=s["load"])', 'eta1=s["eta1"] * ETA1 * 4, load=s["load"])',
             "η1 factor applied to 4 × Table 2's value (claims.evaluate)"),
    Mutation("claims-load-dropped", "validation/claims.py",
             'eta1=s["eta1"] * ETA1, load=s["load"])', 'eta1=s["eta1"] * ETA1)',
             "the sweep's load (D1) not passed to the run (claims.evaluate)"),
    Mutation("claims-error-bar", "validation/claims_analysis.py",
             'd["error_bar"] = float(sum(diffs) + plan.xtol) if full else math.nan',
             'd["error_bar"] = float(0.1 * sum(diffs) + plan.xtol) if full else math.nan',
             "threshold error bar: a tenth of the refinement differences (claims_analysis.threshold_table)"),
]

# The fast subset, in the order it runs (-x: the first failure names the catching test). About
# 4 minutes unmutated on 2 shared cores; a caught mutation usually stops within seconds.
TESTS = [
    "tests/test_manufactured.py",
    "tests/test_force_balance.py",
    "tests/test_transport.py",
    "tests/test_stability.py::test_rank_one_solve_equals_the_dense_solve",
    "tests/test_terms.py::test_nonlocal_coupling_needs_its_solver_and_matches_the_dense_solve",
    "tests/test_reliability.py::test_motion_check_refuses_what_the_shape_check_lets_through",
    "tests/test_reliability.py::test_the_shape_check_names_the_cell_and_the_bound",
    "tests/test_reliability.py::test_mid_run_failure_stops_with_step_time_and_keeps_outputs",
    "tests/test_reliability.py::test_tangled_mesh_stops_cleanly",
    "tests/test_reliability.py::test_a_non_finite_velocity_is_named_and_not_retried",
    "tests/test_reliability.py::test_the_controller_stops_at_once_when_the_levels_own_flow_fails",
    "tests/test_stability.py::test_period_two_check_on_given_mass_sequences",
    "tests/test_model.py::test_run_writes_every_output",
    "tests/test_adaptive.py::test_adaptive_error_follows_the_tolerance",
    "tests/test_stability.py::test_second_order_in_time_on_uniform_kinetics",
    "tests/test_stability.py::test_paper_scheme_inside_its_limit_is_stable_and_accurate",
    "tests/test_adaptive.py::test_linear_extrapolation_makes_the_moving_cell_second_order",
    "tests/test_adaptive.py::test_extrapolated_myosin_coefficient_keeps_myosin_second_order",
    "tests/test_growth.py",
    "tests/test_adaptive.py::test_resumed_adaptive_run_equals_an_uninterrupted_one",
    "tests/test_adaptive.py::test_solve_tolerances_tied_to_rtol_stay_below_the_time_error",
    "tests/test_compare.py::test_fv_matches_fem_small",
    "tests/test_model.py::test_area_grows_for_10_more_for_16_and_shrinks_for_5",
    "tests/test_model.py::test_polarized_cell_moves_toward_actin_rich_side_while_growing",
    "tests/test_prefetch.py",
    "tests/test_error_budget.py",
    "tests/test_claims.py",   # last: its small study takes a minute, and only the claims mutations get here
    "fvcell",   # doctests
]

GROUPS = {"numerics": lambda m: not m.id.startswith("claims-"), "claims": lambda m: m.id.startswith("claims-")}


def group(name: str) -> list:
    """The mutations of a group: "numerics" (fvcell's, docs/mutations.md) or "claims" (the claims
    study's, docs/claims/mutations.md)."""
    return [m for m in MUTATIONS if GROUPS[name](m)]


IGNORE = shutil.ignore_patterns(".git", "results", "runs", "__pycache__", "*.egg-info", ".pytest_cache",
                                ".ipynb_checkpoints", "*.vtu", "*.pvd")


def make_copy(source: str, dest: Path) -> str:
    """Copy the working tree (source="worktree") or a commit (git archive) to dest; returns a label."""
    if source == "worktree":
        shutil.copytree(ROOT, dest, ignore=IGNORE, dirs_exist_ok=True)
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        return f"working tree at {head}" + (" with uncommitted changes" if dirty else "")
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "archive", source], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    rev = subprocess.run(["git", "rev-parse", "--short", source], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    return f"commit {rev} ({source})"


FAILED = re.compile(r"^(FAILED|ERROR) (\S+)", re.M)


def run_tests(copy: Path, tests, timeout: float, serial: bool = True) -> dict:
    """The subset in the copy with -x. serial (-n 0, overriding the suite's xdist addopts) keeps the
    subset's order, so the test named is the first that fails, and stops at once: under xdist -x
    waits for the tests already handed to the workers (a mutation caught by the first test took 382 s).
    The baseline only has to pass, so it may run on every core."""
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *(["-n", "0"] if serial else []), *tests]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"returncode": None, "failed": None, "seconds": time.perf_counter() - t0, "tail": "timeout"}
    m = FAILED.search(p.stdout)
    tail = "\n".join(p.stdout.strip().splitlines()[-3:])
    return {"returncode": p.returncode, "failed": m.group(2) if m else None, "seconds": time.perf_counter() - t0,
            "tail": tail}


def check(mutations, copy: Path, tests, timeout: float, log=print) -> list:
    rows = []
    for mu in mutations:
        path = copy / mu.file
        text = path.read_text()
        n = text.count(mu.old)
        if n != 1:
            rows.append(dict(asdict(mu), status="did not apply", caught_by=None, seconds=0.0,
                             detail=f"old snippet found {n} times"))
            log(f"{mu.id}: DID NOT APPLY (old snippet found {n} times)")
            continue
        try:
            path.write_text(text.replace(mu.old, mu.new))
            r = run_tests(copy, tests, timeout)
        finally:
            path.write_text(text)
        if r["returncode"] is None:
            status = "timeout"
        elif r["returncode"] == 0:
            status = "NOT CAUGHT"
        else:
            status = "caught"
        rows.append(dict(asdict(mu), status=status, caught_by=r["failed"], seconds=round(r["seconds"], 1),
                         detail=r["tail"]))
        log(f"{mu.id}: {status} by {r['failed']} ({r['seconds']:.0f} s)")
    return rows


def table(rows) -> list:
    lines = ["| id | file | mutation | status | caught by | s |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['id']} | `{r['file']}` | {r['description']} | {r['status']} | "
                     f"{'`' + r['caught_by'] + '`' if r['caught_by'] else '-'} | {r['seconds']:.0f} |")
    return lines


def write_report(rows, baseline, label, tests, out_md: Path, out_json: Path, command: str, previous=None):
    ok = baseline["returncode"] == 0 and all(r["status"] == "caught" for r in rows)
    out_json.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps({"source": label, "tests": tests, "baseline": baseline, "mutations": rows,
                                    "all_caught": ok}, indent=1))
    lines = ["# Mutation check", "",
             f"Regenerate with `{command}` (benchmarks/mutations.py; issue 16). Source: {label}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", "",
             "Each mutation is applied alone to a scratch copy; the fast subset below runs with `pytest -x`, so "
             "the test named is the first in the subset's order that fails. Every mutation must be caught; "
             "\"did not apply\" (the snippet is no longer in the code) is a failure of the check.", "",
             f"Unmutated baseline: {'passes' if baseline['returncode'] == 0 else 'FAILS: ' + str(baseline['failed'])} "
             f"({baseline['seconds']:.0f} s).", "",
             f"Result: **{'every mutation caught' if ok else 'NOT every mutation caught'}** "
             f"({sum(r['status'] == 'caught' for r in rows)} of {len(rows)}).", ""] + table(rows)
    lines += ["", "Test subset, in order:", ""] + [f"- `{t}`" for t in tests] + [""]
    if previous:
        prev = json.loads(Path(previous).read_text())
        n_ok = sum(r["status"] == "caught" for r in prev["mutations"])
        lines += [f"## Previous run: {prev['source']}", "",
                  f"The same mutations at their places in that code; baseline "
                  f"{'passes' if prev['baseline']['returncode'] == 0 else 'FAILS'} "
                  f"({prev['baseline']['seconds']:.0f} s); {n_ok} of {len(prev['mutations'])} caught.", ""]
        lines += table(prev["mutations"]) + [""]
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("\n".join(lines))
    return ok


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--source", default="worktree", help="'worktree' (default) or a git revision, e.g. HEAD")
    ap.add_argument("--only", nargs="*", help="mutation ids to run (default: all)")
    ap.add_argument("--group", choices=sorted(GROUPS), help="only the mutations of this group (numerics, claims)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutation (default 900)")
    ap.add_argument("--tests", nargs="*", help="test subset (default: TESTS)")
    ap.add_argument("--md", default=str(ROOT / "docs" / "mutations.md"))
    ap.add_argument("--json", default=str(ROOT / "results" / "mutations.json"))
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--previous", help="JSON of an earlier run to append to the report (e.g. before a rewrite)")
    a = ap.parse_args(argv)
    muts = [m for m in (group(a.group) if a.group else MUTATIONS) if not a.only or m.id in a.only]
    if a.only and len(muts) != len(a.only) and not a.group:
        ap.error(f"unknown ids: {sorted(set(a.only) - {m.id for m in MUTATIONS})}")
    tests = a.tests or TESTS
    with tempfile.TemporaryDirectory(prefix="fvcell-mutations-") as tmp:
        copy = Path(tmp) / "repo"
        label = make_copy(a.source, copy)
        print(f"scratch copy of the {label} in {copy}", flush=True)
        if a.no_baseline:
            baseline = {"returncode": 0, "failed": None, "seconds": 0.0, "tail": "skipped"}
        else:
            baseline = run_tests(copy, tests, a.timeout, serial=False)
            print(f"baseline: returncode {baseline['returncode']} ({baseline['seconds']:.0f} s) {baseline['tail']}", flush=True)
        rows = check(muts, copy, tests, a.timeout, log=lambda s: print(s, flush=True))
    command = "nice -n 10 python benchmarks/mutations.py" + (f" --source {a.source}" if a.source != "worktree" else "") \
        + (f" --group {a.group}" if a.group else "") + (" --only " + " ".join(a.only) if a.only else "") + (" --tests " + " ".join(a.tests) if a.tests else "") \
        + (f" --md {os.path.relpath(a.md, ROOT)}" if Path(a.md).resolve() != (ROOT / "docs" / "mutations.md") else "")
    ok = write_report(rows, baseline, label, tests, Path(a.md), Path(a.json), command, a.previous)
    print(f"wrote {a.md} and {a.json}: {'all caught' if ok else 'NOT all caught'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
