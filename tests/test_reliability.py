"""Nothing lost, clear errors: bad input refused before work, failures mid-run, checkpoint and resume."""
import csv
import json
import re
import os
import signal
import subprocess
import sys
import time

import meshio
import numpy as np
import pytest

import fvcell
from fvcell import force_balance, transport
from fvcell.parameters import PAPER_STEPPING
from fvcell.checkpoint import load
from fvcell.mesh import disk_mesh

EXE = [sys.executable, "-m", "fvcell"]


@pytest.mark.parametrize("overrides, message", [
    ({"d": 0}, "parameter 'd' = 0.0 is out of range: allowed 0 < d <= 1e+06 (F-actin diffusivity"),
    ({"d": -1}, "parameter 'd' = -1.0 is out of range: allowed 0 < d <= 1e+06"),
    ({"e": -500}, "parameter 'e' = -500.0 is out of range: allowed 0 <= e <= 1e+06"),
    ({"k3": -1}, "parameter 'k3' = -1.0 is out of range: allowed 0 <= k3 <= 1e+06"),
    ({"a": -2}, "parameter 'a' = -2.0 is out of range: allowed 0 <= a <= 1e+06"),
    ({"eta1": -0.02}, "parameter 'eta1' = -0.02 is out of range: allowed 0 <= eta1 <= 1e+06"),
    ({"xi": -1}, "parameter 'xi' = -1.0 is out of range: allowed 0 <= xi <= 1e+06"),
    ({"rho_tot": 0}, "parameter 'rho_tot' = 0.0 is out of range: allowed 0 < rho_tot <= 10000"),
    ({"l": 1.2}, "parameter 'l' = 1.2 is out of range: allowed 0.05 <= l < 1"),
    ({"l": 7e-254}, "parameter 'l' = 7e-254 is out of range: allowed 0.05 <= l < 1"),   # found by test_inputs
    ({"l": 0.95, "cells": 300}, "parameter 'l' = 0.95 is out of range for 300 cells: allowed 0.05 <= l <= 0.9222"),
    ({"dt": 0}, "parameter 'dt' = 0.0 is out of range: allowed 1e-08 <= dt <= 1"),
    ({"dt": -1e-3}, "parameter 'dt' = -0.001 is out of range: allowed 1e-08 <= dt <= 1"),
    ({"t_end": 1e-4}, "parameter 't_end' = 0.0001 is out of range: allowed t_end >= dt = 0.001"),
    ({"t_end": 0.0105, "rtol": 0}, "is not a whole number of steps of dt = 0.001"),
    ({"cells": 10}, "parameter 'cells' = 10 is out of range: allowed 200 <= cells <= 120000"),
    ({"cells": 10**6}, "parameter 'cells' = 1000000 is out of range"),
    ({"cells": 1000.5}, "parameter 'cells': 1000.5 is not an integer"),
    ({"output_every": 0}, "parameter 'output_every' = 0 is out of range: allowed 1 <= output_every <= 1000000000"),
    ({"epsilon": 2}, "parameter 'epsilon' = 2.0 is out of range: allowed 0 <= epsilon < 1"),
    ({"load": "weak"}, "parameter 'load' = 'weak' is not allowed: choose one of total-stress, paper-weak-form"),
    ({"scheme": "rk4"}, "parameter 'scheme' = 'rk4' is not allowed: choose one of sbdf2"),
    ({"rho_tot": "ten"}, "parameter 'rho_tot': 'ten' is not a number"),
    ({"rho_tott": 5}, "unknown parameter 'rho_tott'; did you mean 'rho_tot'?"),
    ({"modes": float("inf")}, "parameter 'modes' = inf is not finite: allowed 1 <= modes <= 1000"),
    ({"seed": "inf"}, "parameter 'seed' = 'inf' is not finite"),
    ({"output_dt": 1e308}, "parameter 'output_dt' = 1e+308 is out of range: allowed 0 <= output_dt <= 10000"),
    ({"output_every": float("inf")}, "parameter 'output_every' = inf is not finite"),
    ({"t_end": 1e4, "rtol": 0, "dt": 1e-8}, "t_end / dt <= 1e+08 fixed steps"),
    ({"cells": True}, "parameter 'cells': True is not a number"),
    ({"front_width": -0.1}, "parameter 'front_width' = -0.1 is out of range: allowed 0 <= front_width <= 0.5"),
    ({"eta_1": 5}, "unknown parameter 'eta_1'; did you mean 'eta1' or 'eta2'?"),
])
def test_bad_parameters_are_refused_before_any_work(tmp_path, overrides, message):
    out = tmp_path / "run"
    with pytest.raises((ValueError, KeyError)) as err:
        fvcell.run("paper-uniform", out=out, **overrides)
    assert message in str(err.value)
    assert not out.exists()


def test_unknown_scene_suggests_the_closest():
    with pytest.raises(KeyError, match="unknown scene 'paper-polar'; did you mean 'paper-polarized'"):
        fvcell.run("paper-polar")


def test_cli_reports_bad_input_with_exit_code_2(tmp_path):
    r = subprocess.run(EXE + ["run", "--dt", "-1", "--out", str(tmp_path / "x")], capture_output=True, text=True)
    assert r.returncode == 2 and "parameter 'dt' = -1.0 is out of range: allowed 1e-08 <= dt <= 1" in r.stderr
    r = subprocess.run(EXE + ["run", "--set", "rho_tot"], capture_output=True, text=True)
    assert r.returncode != 0 and "--set expects NAME=VALUE" in r.stderr
    r = subprocess.run(EXE + ["run", "--resume", str(tmp_path / "nothing")], capture_output=True, text=True)
    assert r.returncode == 2 and "no checkpoint.npz there" in r.stderr


def _write(path, points, cells):
    pts = np.column_stack([points, np.zeros(len(points))])
    meshio.Mesh(pts, cells).write(path)
    return path


@pytest.fixture(scope="module")
def disk():
    return disk_mesh(300)


def bad_meshes(disk, tmp):
    p, t = disk.points, disk.triangles
    flipped = t.copy()
    flipped[:5] = flipped[:5, [0, 2, 1]]
    hole = t[np.hypot(*p[t].mean(1).T) > 0.3]  # an annulus: two boundary loops
    two = np.concatenate([p, p + [3.0, 0.0]])
    nonmanifold = np.concatenate([t, t[:1] + 0, [[t[0, 0], t[0, 1], len(p)]]])
    pn = np.concatenate([p, [[0.01, 0.02]]])
    return {
        "flipped": (_write(tmp / "flipped.vtu", p, [("triangle", flipped)]), "not consistently oriented"),
        "annulus": (_write(tmp / "annulus.vtu", p, [("triangle", hole)]), "vertices belong to no triangle"),
        "two disks": (_write(tmp / "two.vtu", two, [("triangle", np.concatenate([t, t + len(p)]))]), "not disk-like: 2 connected pieces"),
        "non-manifold": (_write(tmp / "nm.vtu", pn, [("triangle", nonmanifold)]), "not a manifold"),
        "quads only": (_write(tmp / "quad.vtu", p[:4], [("quad", np.array([[0, 1, 2, 3]]))]), "has no triangle cells"),
    }


def test_bad_mesh_files_are_refused_with_the_reason(tmp_path, disk):
    for name, (path, message) in bad_meshes(disk, tmp_path).items():
        with pytest.raises(ValueError) as err:
            fvcell.run("paper-uniform", mesh=path, t_end=0.002, out=tmp_path / f"out-{name}")
        assert message in str(err.value), (name, str(err.value))
        assert not (tmp_path / f"out-{name}").exists()
    # an annulus whose vertices are all used is still refused (two boundary loops)
    p, t = disk.points, disk.triangles
    hole = t[np.hypot(*p[t].mean(1).T) > 0.3]
    used = np.unique(hole)
    remap = -np.ones(len(p), int)
    remap[used] = np.arange(len(used))
    path = _write(tmp_path / "annulus2.vtu", p[used], [("triangle", remap[hole])])
    with pytest.raises(ValueError, match="2 boundary loops"):
        fvcell.run("paper-uniform", mesh=path, t_end=0.002)


def test_a_good_mesh_file_runs(tmp_path, disk):
    path = _write(tmp_path / "good.vtu", disk.points, [("triangle", disk.triangles[:, [0, 2, 1]])])  # all clockwise
    r = fvcell.run("paper-uniform", mesh=path, t_end=0.003, **PAPER_STEPPING)
    assert len(r.series["t"]) == 4 and r.series["area"][-1] > r.series["area"][0]
    assert r.series["min_quality"][0] == pytest.approx(float(fvcell.mesh.shape_quality(disk.points, disk.triangles).min()))


def _random_disk_mesh(path, seed=7):
    """What a user might bring: random points in the unit disk, 90 on its circle, Delaunay
    triangulated, written by meshio as Gmsh 2.2 (~2900 triangles with slivers: smallest angle ~1 deg)."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    r, th = np.sqrt(rng.uniform(0, 0.97**2, 1420)), rng.uniform(0, 2 * np.pi, 1420)
    p = np.r_[np.c_[np.cos(t), np.sin(t)], np.c_[r * np.cos(th), r * np.sin(th)]]
    meshio.write(path, meshio.Mesh(np.c_[p, np.zeros(len(p))], [("triangle", Delaunay(p).simplices)]),
                 file_format="gmsh22")
    return str(path)


def test_a_poor_user_mesh_is_refused_before_work_or_smoothed(tmp_path, capsys):
    from fvcell.cli import main
    from fvcell.mesh import read_mesh, shape_quality

    path = _random_disk_mesh(tmp_path / "user.msh")
    capsys.readouterr()   # meshio's own warnings while writing the Gmsh file
    q0 = shape_quality(*read_mesh(path))
    assert q0.min() < 0.05
    code = main(["run", "--mesh", path, "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"at t = 0 it fails the check 'shape' failed: cell {int(np.argmin(q0))} is badly shaped: quality " \
           f"{q0.min():.3g}, below the bound 0.05" in err and "pass --smooth-mesh" in err, err
    assert not (tmp_path / "r").exists()
    r = fvcell.run("paper-uniform", mesh=path, smooth_mesh=True, t_end=0.003, figures=False)
    assert r.series["min_quality"][0] >= 0.05 and r.series["t"][-1] == pytest.approx(0.003)
    # the boundary is kept: the same area at t = 0 (the polygon), to round-off
    from fvcell.mesh import signed_areas
    assert r.series["area"][0] == pytest.approx(signed_areas(*read_mesh(path)).__abs__().sum(), rel=1e-12)


# ------------------------------------------------------------------------------------------------
# failures mid-run


def _inject(monkeypatch, module, name, when, bad):
    real = getattr(module, name)
    calls = {"n": 0}

    def wrapper(*a, **k):
        calls["n"] += 1
        v = real(*a, **k)
        return bad(v) if calls["n"] >= when else v

    monkeypatch.setattr(module, name, wrapper)


def _nan(x):
    y = x.copy()
    y[3] = np.nan
    return y


def _negative(x):
    y = x.copy()
    y[5] = -1e-3
    return y


def _not_converged(v):
    from dataclasses import replace

    return replace(v, residual=1e-3)


@pytest.mark.parametrize("case, module, name, when, bad, message", [
    ("nan", transport.Transport, "myosin_step", 6, _nan,
     "check 'finite' failed at step 6, t = 0.006: rho_m is not finite in 1 of "),
    ("negative", transport.Transport, "actin_step", 4, _negative,
     "check 'positivity' failed at step 4, t = 0.004: rho_a = -0.001 in cell 5, below the bound -1e-08 by 0.001"),
    ("solver", force_balance.ForceBalance, "solve", 8, _not_converged,
     "check 'force balance' failed at step 7, t = 0.007: the viscous solve's relative residual is 1.00e-03, above "
     "the bound 1e-08"),
])
def test_mid_run_failure_stops_with_step_time_and_keeps_outputs(tmp_path, monkeypatch, case, module, name, when, bad,
                                                                  message):
    _inject(monkeypatch, module, name, when, bad)
    out = tmp_path / case
    with pytest.raises(fvcell.RunError) as err:
        fvcell.run("paper-uniform", cells=300, t_end=0.02, out=out, checkpoint_every=100, **PAPER_STEPPING)
    assert message in str(err.value), str(err.value)
    assert str(out) in str(err.value)
    rows = list(csv.DictReader(open(out / "series.csv")))
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed" and message in info["error"]
    data, meta = load(out)
    # the checkpoint is the last good level; its row is written unless its own flow failed
    assert int(data["n"]) == info["steps_done"] and len(rows) - 1 in (int(data["n"]), int(data["n"]) - 1)
    assert np.all(np.isfinite(data["rho_a"])) and data["rho_a"].min() > 0
    assert (out / "curves.png").exists() and (out / "fields.png").exists()


def test_tangled_mesh_stops_cleanly(tmp_path, monkeypatch):
    real = force_balance.ForceBalance.solve

    def swirling(self, *a, **k):
        from dataclasses import replace

        v = real(self, *a, **k)
        pts = self.mesh.geom.points
        r2 = np.sum(pts**2, 1)
        return replace(v, vertex=400 * r2[:, None] * np.column_stack([-pts[:, 1], pts[:, 0]]))

    monkeypatch.setattr(force_balance.ForceBalance, "solve", swirling)
    out = tmp_path / "tangle"
    with pytest.raises(fvcell.RunError) as err:
        fvcell.run("paper-uniform", cells=300, t_end=0.1, out=out, **PAPER_STEPPING)
    msg = str(err.value)
    # a swirl of 400 r^2 rad per unit time turns the outer cells by up to 0.4 rad in one step of 1e-3:
    # the mesh-motion check stops it at step 1, before any cell tangles
    assert "check 'motion' failed at step 1, t = 0.001: cell" in msg and "rotates by" in msg, msg
    n = int(load(out)[0]["n"])
    assert f"at step {n + 1}, t = {(n + 1) * 1e-3:.6g}" in msg, msg
    assert json.loads((out / "run.json").read_text())["status"] == "failed"


# ------------------------------------------------------------------------------------------------
# checkpoint, SIGKILL and resume


def test_sigkill_then_resume_equals_uninterrupted_run(tmp_path):
    args = ["run", "paper-polarized", "--cells", "300", "--t-end", "0.4", "--set", "checkpoint_every=25", "--quiet",
            "--paper-stepping"]
    ref = tmp_path / "ref"
    subprocess.run(EXE + args + ["--out", str(ref)], check=True, capture_output=True)
    cut = tmp_path / "cut"
    proc = subprocess.Popen(EXE + args + ["--out", str(cut)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        if (cut / "series.csv").exists() and len((cut / "series.csv").read_text().splitlines()) > 160:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    rows_at_kill = len((cut / "series.csv").read_text().splitlines()) - 1
    assert 150 < rows_at_kill < 401, rows_at_kill  # it really was killed mid-way
    assert json.loads((cut / "run.json").read_text())["status"] == "running"
    r = subprocess.run(EXE + ["run", "--resume", str(cut), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a = np.loadtxt(ref / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape == (401, 13)
    # physical columns relative to their size (centroid: to the radius, 1); the load's net force and
    # torque are round-off (~1e-17) for total-stress, so they are compared absolutely
    phys, load_cols = slice(0, 10), slice(10, 13)
    scale = np.maximum(np.abs(a[:, phys]).max(0), 1.0)
    diff = np.max(np.abs(a[:, phys] - b[:, phys]) / scale)
    dload = np.max(np.abs(a[:, load_cols] - b[:, load_cols]))
    print(f"\nkilled after {rows_at_kill} rows; resumed series vs uninterrupted: max rel diff {diff:.2e} "
          f"(load columns abs {dload:.1e}), bitwise equal: {np.array_equal(a, b)}")
    assert diff <= 1e-12 and dload <= 1e-14
    info = json.loads((cut / "run.json").read_text())
    assert info["status"] == "completed" and [sg["status"] for sg in info["segments"]] == ["interrupted", "completed"]
    assert info["segments"][1]["from_step"] % 25 == 0 and info["segments"][1]["to_step"] == 400


# ------------------------------------------------------------------------------------------------
# the mesh-motion check (issue 15): a step that folds, reflects, spins or crushes cells stops


def _unit_cells():
    d = disk_mesh(300)
    return d.points, d.triangles


@pytest.mark.parametrize("A, message", [
    (-np.eye(2), "an eigenvalue of the deformation F = I + tau grad(beta) of cell"),         # x -> -x
    (-0.5 * np.eye(2), "real part -0.5 <= 0"),                                               # through the centre
    ([[np.cos(0.2), -np.sin(0.2)], [np.sin(0.2), np.cos(0.2)]], "rotates by 0.2 rad in one step (allowed 0.1)"),
    (1.1 * np.eye(2), "changes its area by a factor 1.21 in one step (allowed 1 +- 0.1)"),
    ([[1.0, 0.0], [0.0, 0.85]], "changes its area by a factor 0.85"),
])
def test_motion_check_refuses_what_the_shape_check_lets_through(A, message):
    """Each map keeps every triangle's shape and orientation (the shape check passes) or nearly so."""
    from fvcell import checks
    from fvcell.mesh import shape_quality
    from fvcell.motion import MeshError, check_motion

    p, t = _unit_cells()
    new = p @ np.asarray(A).T
    q_old, q_new = shape_quality(p, t), shape_quality(new, t)
    assert q_new.min() > 0.5 * q_old.min()
    checks.shape(new, t)                                    # the shape check alone passes
    with pytest.raises(MeshError) as err:
        check_motion(p, new, t, 1e-3, where=" at step 3, t = 0.003")
    msg = str(err.value)
    assert msg.startswith("mesh motion too large at step 3, t = 0.003; ") and message in msg, msg
    G = (np.asarray(A) - np.eye(2)) / 1e-3
    assert f"tau*max|grad beta| = {np.linalg.norm(G, 2) * 1e-3:.3g} at tau = 0.001" in msg, msg
    with pytest.raises(checks.CheckFailed, match="check 'motion' failed: "):
        checks.motion(p, new, t, 1e-3)


def test_motion_measures_and_the_largest_allowed_step():
    """F = I + tau G exactly for a linear velocity; the largest allowed step is where a bound just holds."""
    from fvcell.motion import MAX_AREA_CHANGE, MAX_ROTATION, check_motion, deformation, motion_measures

    p, t = _unit_cells()
    G = np.array([[-30.0, 80.0], [-20.0, 10.0]])
    dt = 1e-3
    F = deformation(p, p + dt * p @ G.T, t)
    assert np.max(np.abs(F - (np.eye(2) + dt * G))) < 1e-12
    m = motion_measures(p, p + dt * p @ G.T, t, dt)
    assert np.allclose(m.strain, np.linalg.norm(dt * G, 2)) and np.allclose(m.area_change, np.linalg.det(F[0]) - 1)
    tau = float(m.max_dt.min())

    def ok(s):
        f = np.eye(2) + s * G
        rot = np.arctan2(f[1, 0] - f[0, 1], np.trace(f))
        return (np.linalg.eigvals(f).real.min() > 0 and abs(rot) <= MAX_ROTATION
                and abs(np.linalg.det(f) - 1) <= MAX_AREA_CHANGE)

    assert ok(tau * (1 - 1e-9)) and not ok(tau * (1 + 1e-6))
    check_motion(p, p + 0.99 * tau * p @ G.T, t, 0.99 * tau)
    with pytest.raises(fvcell.motion.MeshError, match=f"allows a step of at most {tau:.3g}"):
        check_motion(p, p + 1.01 * tau * p @ G.T, t, 1.01 * tau)


def test_stepper_stops_a_contraction_through_the_centre_at_the_first_step():
    """A uniform contraction at rate 1.5/tau maps x to -0.5 x: every triangle keeps its shape and
    orientation (the old checks pass), the cell is turned inside out. Stopped at step 1; at rate
    0.9 of the allowed step it runs."""
    from fvcell.geometry import Topology
    from fvcell.parameters import Model
    from fvcell.stepper import Flow, StepFailure, Stepper

    p, t = _unit_cells()
    topo = Topology.from_triangles(t)
    n = topo.n_cells
    for rate, fails in ((1.5e3, True), (0.9 * (1 - 0.9**0.5) * 1e3, False)):
        flow = lambda lev, r=rate: Flow(vertex=-r * lev.points)
        st = Stepper.start(topo, p, np.ones(n), np.ones(n), Model(), 1e-3, flow)
        if fails:
            with pytest.raises(StepFailure) as err:
                st.step()
            msg = str(err.value)
            assert "check 'motion' failed at step 1, t = 0.001: an eigenvalue" in msg and "real part -0.5" in msg, msg
            assert "tau*max|grad beta| = 1.5 at tau = 0.001" in msg and "allows a step of at most 3.42e-05" in msg, msg
        else:
            st.step()
            assert st.level.n == 1


@pytest.mark.parametrize("args, message", [
    (["--set", "eta1=1e6", "--t-end", "0.01", "--cells", "300"], r"real part -50\d <= 0"),   # -504 measured
    (["--set", "eta1=5000", "--t-end", "0.05"], r"real part -1\.5\d <= 0"),                # -1.54
])
def test_cli_stops_an_unphysically_fast_contraction_at_the_first_step(tmp_path, capsys, args, message):
    """The issue's two runs: eta1 = 1e6 completed with area 752082 (from 3.129); eta1 = 5000 ran 47
    reflecting steps before a cell inverted. Both stop at step 1 with the motion named."""
    from fvcell.cli import main

    code = main(["run", *args, "--out", str(tmp_path / "r"), "--quiet", "--paper-stepping"])
    err = capsys.readouterr().err
    assert code == 1 and "check 'motion' failed at step 1, t = 0.001: an eigenvalue" in err and re.search(message, err), err
    assert "tau*max|grad beta| = " in err and "allows a step of at most" in err
    info = json.loads((tmp_path / "r" / "run.json").read_text())
    assert info["status"] == "failed" and info["steps_done"] == 0


# ------------------------------------------------------------------------------------------------
# every check names itself (fvcell.checks), with the step and the time


def test_the_shape_check_names_the_cell_and_the_bound():
    """One cell of the 300-cell disk starts flat (quality 0.06, vertex i near the edge jk) and a
    prescribed flow moves i towards jk by 5 % of its height a step: each step's motion is small
    (the motion check passes), and the shape check stops the run when the cell falls below 0.05."""
    from fvcell.geometry import Topology
    from fvcell.mesh import shape_quality
    from fvcell.parameters import Model
    from fvcell.stepper import Flow, StepFailure, Stepper

    d = disk_mesh(300)
    topo = Topology.from_triangles(d.triangles)
    cell = 40
    i, j, k = d.triangles[cell]
    pts = d.points.copy()
    foot = pts[j] + np.dot(pts[i] - pts[j], pts[k] - pts[j]) / np.sum((pts[k] - pts[j]) ** 2) * (pts[k] - pts[j])
    height = pts[i] - foot
    s = np.linspace(0.01, 1, 2000)
    q = [shape_quality(np.where(np.arange(len(pts))[:, None] == i, foot + si * height, pts), d.triangles)[cell]
         for si in s]
    pts[i] = foot + s[int(np.argmin(np.abs(np.array(q) - 0.06)))] * height
    vel = np.zeros_like(pts)
    vel[i] = -0.05 * (pts[i] - foot) / 1e-3
    n = topo.n_cells
    st = Stepper.start(topo, pts, np.ones(n), np.ones(n), Model(), 1e-3, lambda lev: Flow(vertex=vel))
    with pytest.raises(StepFailure) as err:
        for _ in range(10):
            st.step()
    msg = str(err.value)
    assert err.value.check == "shape" and 2 <= err.value.level.n <= 6, msg
    assert msg.startswith(f"check 'shape' failed at step {err.value.level.n + 1}, t = ") and \
        f": cell {cell} is badly shaped: quality 0.04" in msg and "below the bound 0.05" in msg, msg


@pytest.mark.parametrize("scheme, species, name", [("sbdf2-newton", "myosin", "myosin"),
                                                   ("sbdf2-newton", "actin", "actin (implicit reaction)"),
                                                   ("sbdf2", "actin", "actin")])
def test_the_transport_solve_check_names_itself_and_the_species(monkeypatch, scheme, species, name):
    from fvcell import solvers

    real = solvers.jacobi_bicgstab

    def broken(A, b, rtol, what="transport", x0=None, rank_one=None, kept=()):
        if not what.startswith(species):
            return real(A, b, rtol, what, x0=x0, rank_one=rank_one, kept=kept)
        raise solvers.SolveError(f"{what} solve failed (BiCGSTAB info -10, then LU: singular matrix)")

    monkeypatch.setattr(solvers, "jacobi_bicgstab", broken)
    with pytest.raises(fvcell.RunError) as err:
        fvcell.run("paper-uniform", cells=300, t_end=0.003, dt=1e-3, rtol=0, scheme=scheme, figures=False)
    msg = str(err.value)
    assert f"check 'transport solve' failed at step 1, t = 0.001: {name} solve failed (BiCGSTAB info -10" in msg, msg


def test_a_non_finite_velocity_is_named_and_not_retried(monkeypatch):
    """The flow of level n fails whatever the step: the controller does not shrink the step to
    DT_MIN but stops at once, naming the check and level n."""
    real = force_balance.ForceBalance.solve

    def nan_after_3(self, *a, **k):
        from dataclasses import replace

        v = real(self, *a, **k)
        nan_after_3.calls += 1
        return replace(v, vertex=v.vertex * np.nan) if nan_after_3.calls > 3 else v

    nan_after_3.calls = 0
    monkeypatch.setattr(force_balance.ForceBalance, "solve", nan_after_3)
    with pytest.raises(fvcell.RunError) as err:
        fvcell.run("paper-uniform", cells=300, t_end=0.01, figures=False)
    msg = str(err.value)
    assert "check 'finite' failed at step 3, t = " in msg and "the vertex velocity is not finite" in msg, msg
    assert "DT_MIN" not in msg


def test_the_controller_stops_at_once_when_the_levels_own_flow_fails(monkeypatch):
    """The step-size policy that the run uses, driven on a level whose flow is not computed yet
    (the loop computes it for the series first; a user driving the stepper need not): a non-finite
    velocity of level n does not depend on the step, so `ErrorControl.advance` stops at the first
    try (one force-balance solve), naming the check, instead of shrinking the step to DT_MIN."""
    from dataclasses import replace

    from fvcell import control
    from fvcell.simulation import initial_stepper, make_setup
    from fvcell.stepper import StepFailure

    setup = make_setup("paper-uniform", cells=300)
    stepper = initial_stepper(setup)
    policy = control.policy(setup.params.numerics, setup.params.model)
    assert isinstance(policy, control.ErrorControl)   # the default
    real, calls = force_balance.ForceBalance.solve, []

    def nan_flow(self, *a, **k):
        calls.append(1)
        v = real(self, *a, **k)
        return replace(v, vertex=v.vertex * np.nan)

    stepper.flow_cache = None
    monkeypatch.setattr(force_balance.ForceBalance, "solve", nan_flow)
    with pytest.raises(StepFailure) as err:
        policy.advance(stepper)
    assert err.value.check == "finite" and len(calls) == 1, (err.value, len(calls))
    assert "DT_MIN" not in str(err.value) and stepper.level.n == 0


def test_the_polarized_jump_names_positivity_not_a_guess():
    """The paper's literal half-disk jump (front_width = 0) on the 5000-cell mesh: the consistent
    gradient's vertex values undershoot next to the jump and the first step leaves rho_a < 0 at
    every step size the controller tries. The message says so: the step-size check, and the
    positivity failure behind it, with the cell."""
    with pytest.raises(fvcell.RunError) as err:
        fvcell.run("paper-polarized", front_width=0, t_end=0.01, figures=False)
    msg = str(err.value)
    assert "check 'step size' failed at step 1" in msg and "below DT_MIN" in msg, msg
    assert "every try failed a check, the last: check 'positivity' failed at step 1" in msg and "rho_a = -" in msg, msg
    assert "collapsing" not in msg


def test_the_polarized_scene_starts_with_the_defaults_on_the_default_mesh():
    """The default run's settings (error-controlled steps, sbdf2-newton) on paper-polarized at the
    default 5000 cells: the first steps pass every check, rho_a stays >= 0 in the rear, myosin is
    conserved to round-off."""
    r = fvcell.run("paper-polarized", t_end=0.01, figures=False)
    s = r.series
    assert r.params.numerics.cells == 5000 and r.params.numerics.adaptive and r.stepping["failed"] == 0
    assert len(s["t"]) > 10 and s["t"][-1] == pytest.approx(0.01, abs=1e-12)
    assert r.final.rho_a.min() > 0 and np.all(np.isfinite(r.final.rho_a))
    assert abs(s["myosin_mass"][-1] / s["myosin_mass"][0] - 1) < 1e-12
