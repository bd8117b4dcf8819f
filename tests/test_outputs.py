"""Issue 15: output folders that never mix runs, resumes that continue the same run, and file errors
that name the option (exit status 2, no traceback) before any work. Mesh-motion check: tests/test_reliability.py.

The CLI is called in-process (`fvcell.cli.main`) except where a second process is the point.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest

import fvcell
from fvcell import output
from fvcell.cli import main
from fvcell.mesh import disk_mesh

EXE = [sys.executable, "-m", "fvcell"]
SMALL = ["--cells", "300", "--quiet"]
FIXED = SMALL + ["--paper-stepping"]   # step numbers and counts known in advance (tau = 1e-3)


def cli(capsys, *args):
    """(exit status, stderr, stdout) of `fvcell ARGS` run in this process."""
    code = main(list(args))
    cap = capsys.readouterr()
    return code, cap.err, cap.out


def frames(folder):
    return sorted(p.name for p in (folder / "fields").glob("frame_*.vtu"))


def pvd_frames(folder):
    import re

    return sorted(Path(f).name for f in re.findall(r'file="([^"]+)"', (folder / "fields.pvd").read_text()))


# --- output folders ---------------------------------------------------------------------------

def test_folder_with_another_run_is_refused_and_overwrite_removes_its_files(tmp_path, capsys, monkeypatch):
    """The issue's case: a run into a folder that held a longer run left stale frames beside the new
    ones. Now it is refused; --overwrite removes the old run's files (and only those) first."""
    monkeypatch.chdir(tmp_path)
    code, err, _ = cli(capsys, "run", *FIXED, "--t-end", "0.04", "--every", "5", "--out", "r")
    assert code == 0, err
    assert len(frames(tmp_path / "r")) == 9
    (tmp_path / "r" / "notes.txt").write_text("mine")
    before = (tmp_path / "r" / "series.csv").read_text()
    code, err, _ = cli(capsys, "run", *SMALL, "--t-end", "0.01", "--every", "5", "--out", "r")
    assert code == 2 and "fvcell: error: --out r: the folder holds another run's files" in err, err
    assert "--overwrite" in err and "--resume r" in err
    assert (tmp_path / "r" / "series.csv").read_text() == before      # untouched
    code, err, _ = cli(capsys, "run", *FIXED, "--t-end", "0.01", "--every", "5", "--out", "r", "--overwrite")
    assert code == 0, err
    assert frames(tmp_path / "r") == pvd_frames(tmp_path / "r") == ["frame_000000.vtu", "frame_000005.vtu",
                                                                      "frame_000010.vtu"]
    assert len((tmp_path / "r" / "series.csv").read_text().splitlines()) == 12
    assert (tmp_path / "r" / "notes.txt").read_text() == "mine"      # not a run's file: kept
    assert not (tmp_path / "r" / output.LOCK).exists()               # released at the end


def test_each_run_gets_a_new_folder_and_runs_latest_points_to_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "latest").mkdir(parents=True)               # an older fvcell's real folder
    (tmp_path / "runs" / "latest" / "series.csv").write_text("old run\n")
    outs = []
    for _ in range(2):
        code, err, out = cli(capsys, "run", *SMALL, "--t-end", "0.002")
        assert code == 0, err
        outs.append(out.split("outputs in ")[1].split()[0])
    a, b = (Path(o) for o in outs)
    assert a != b and a.parent == b.parent == Path("runs")
    assert a.name.startswith("paper-uniform-") and (a / "series.csv").exists() and (b / "series.csv").exists()
    latest = tmp_path / "runs" / "latest"
    assert latest.is_symlink() and latest.resolve() == (tmp_path / b).resolve()
    kept = [p for p in (tmp_path / "runs").iterdir() if p.name.startswith("latest-")]
    assert len(kept) == 1 and (kept[0] / "series.csv").read_text() == "old run\n"   # renamed, not lost


def test_runs_latest_is_a_text_pointer_where_symlinks_fail(tmp_path, monkeypatch):
    def no_symlinks(*a, **k):
        raise OSError("symlinks not supported here")

    monkeypatch.setattr(os, "symlink", no_symlinks)
    run_dir = tmp_path / "runs" / "x-1"
    fvcell.run("paper-uniform", cells=300, t_end=0.002, out=run_dir, figures=False,
               link_latest=tmp_path / "runs" / "latest")
    latest = tmp_path / "runs" / "latest"
    assert latest.is_file() and not latest.is_symlink()
    assert Path(latest.read_text().strip()) == run_dir.absolute()


def test_a_live_run_locks_its_folder_and_a_killed_run_does_not(tmp_path):
    """A second run into the folder a live run writes is refused (even with --overwrite); once the
    first is killed (SIGKILL: no clean-up), its lock is stale and --resume continues the run."""
    out = tmp_path / "live"
    args = ["run", *FIXED, "--t-end", "2", "--set", "checkpoint_every=10", "--out", str(out)]
    proc = subprocess.Popen(EXE + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (
                (out / "checkpoint.npz").exists() and len((out / "series.csv").read_text().splitlines()) > 15):
            time.sleep(0.05)
        assert proc.poll() is None, "the first run ended too early"
        lock = json.loads((out / output.LOCK).read_text())
        assert lock["pid"] == proc.pid
        r = subprocess.run(EXE + ["run", *SMALL, "--t-end", "0.01", "--out", str(out), "--overwrite"],
                           capture_output=True, text=True)
        assert r.returncode == 2 and f"a live run is writing this folder (pid {proc.pid}" in r.stderr, r.stderr
        r = subprocess.run(EXE + ["run", "--resume", str(out), "--quiet"], capture_output=True, text=True)
        assert r.returncode == 2 and "a live run is writing this folder" in r.stderr, r.stderr
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert (out / output.LOCK).exists()                              # left behind by the kill
    assert output.lock_owner(out) is None                            # and recognised as stale
    t_last = float((out / "series.csv").read_text().splitlines()[-1].split(",")[0])
    t_end = f"{np.ceil(t_last * 100) / 100 + 0.02:.2f}"
    r = subprocess.run(EXE + ["run", "--resume", str(out), "--t-end", t_end, "--quiet"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert not (out / output.LOCK).exists()
    info = json.loads((out / "run.json").read_text())
    assert [s["status"] for s in info["segments"]] == ["interrupted", "completed"]


def test_stale_locks(tmp_path):
    """A lock whose pid is gone, or whose pid now belongs to another process (start time differs),
    is stale; the lock of a live process is not."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / output.LOCK).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    assert output.lock_owner(tmp_path) is None
    me = os.getppid()   # a live process that is not this one
    start = output._proc_start(me)
    (tmp_path / output.LOCK).write_text(json.dumps({"pid": me, "host": os.uname().nodename, "proc_start": start}))
    assert output.lock_owner(tmp_path)["pid"] == me
    if start is not None:
        (tmp_path / output.LOCK).write_text(json.dumps({"pid": me, "host": os.uname().nodename,
                                                        "proc_start": start + 1}))
        assert output.lock_owner(tmp_path) is None
    (tmp_path / output.LOCK).write_text("{half a lo")                 # killed while writing it
    assert output.lock_owner(tmp_path) is None
    with pytest.raises(output.OutputError, match="is a file, not a folder"):
        output.check_out(tmp_path / output.LOCK)


# --- resume -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """paper-uniform, 300 cells, tau = 1e-3, ended at t = 0.2 (the issue's starting point)."""
    out = tmp_path_factory.mktemp("resume") / "run"
    assert main(["run", *FIXED, "--t-end", "0.2", "--out", str(out)]) == 0
    return out


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize("extra, names", [
    (["--t-end", "0.3", "--dt", "2e-3"], ["dt 0.001 -> 0.002", "the step cannot change on resume",
                                            "scheme 'sbdf2'"]),
    (["--set", "rho_tot=16"], ["rho_tot 10.0 -> 16.0 (model)"]),
    (["--scheme", "sbdf2-stiff"], ["scheme 'sbdf2' -> 'sbdf2-stiff' (scheme)"]),
    (["--cells", "500"], ["cells 300 -> 500 (mesh)"]),
    (["--set", "seed=7", "--set", "epsilon=0.05"], ["epsilon 0.01 -> 0.05 (initial state)",
                                                    "seed 1 -> 7 (initial state)"]),
    (["--load", "paper-weak-form"], ["load 'total-stress' -> 'paper-weak-form' (model)"]),
    (["paper-polarized"], ["scene 'paper-uniform' -> 'paper-polarized'"]),
    (["--mesh", "disk.vtu"], ["--mesh disk.vtu (the run's mesh is in its checkpoint)"]),
    (["--t-end", "0.1"], ["--t-end 0.1 is before the end of the run so far (t = 0.2, step 200)",
                          "never shortens"]),
    (["--out", "elsewhere"], ["a resume continues in its own folder"]),
    (["--overwrite"], ["--overwrite with --resume"]),
])
def test_resume_refuses_to_change_the_run(base_run, capsys, extra, names):
    before = _files(base_run)
    code, err, _ = cli(capsys, "run", "--resume", str(base_run), "--quiet", *extra)
    assert code == 2 and err.startswith("fvcell: error: ") and "Traceback" not in err, err
    for n in names:
        assert n in err, (n, err)
    assert _files(base_run) == before     # nothing written: the series is not shortened, run.json not rewritten


def test_resume_continues_the_same_run_and_keeps_its_history(base_run, tmp_path, capsys):
    """--t-end and the output cadence may change; the series continues (never shorter), equals an
    uninterrupted run, and run.json has one segment per start with its command, steps and wall time."""
    rows0 = (base_run / "series.csv").read_text().splitlines()
    assert len(rows0) == 202
    code, err, out = cli(capsys, "run", "--resume", str(base_run), "--t-end", "0.3", "--every", "50", "--quiet")
    assert code == 0, err
    assert "300 steps to t = 0.3" in out
    rows = (base_run / "series.csv").read_text().splitlines()
    # rows before the checkpoint's step are kept as written; the checkpoint's own row is recomputed
    # (its flow is solved again on the restored level: equal to round-off)
    assert len(rows) == 302 and rows[:201] == rows0[:201]
    assert np.allclose(np.array(rows[201].split(","), float), np.array(rows0[201].split(","), float), rtol=1e-12,
                       atol=1e-15)
    ref = tmp_path / "ref"
    assert main(["run", *FIXED, "--t-end", "0.3", "--out", str(ref)]) == 0
    a = np.loadtxt(ref / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(base_run / "series.csv", delimiter=",", skiprows=1)
    assert np.max(np.abs(a[:, :10] - b[:, :10]) / np.maximum(np.abs(a[:, :10]).max(0), 1)) < 1e-12
    info = json.loads((base_run / "run.json").read_text())
    segs = info["segments"]
    assert [(s["from_step"], s["to_step"], s["status"]) for s in segs] == [(0, 200, "completed"), (200, 300, "completed")]
    assert "--t-end 0.2" in segs[0]["command"] and "--resume" in segs[1]["command"]
    assert segs[1]["changed"] == {"t_end": [0.2, 0.3], "output_every": [100, 50]}
    assert all(s["wall_seconds"] > 0 for s in segs)
    assert info["parameters"]["model"]["rho_tot"] == 10.0 and info["parameters"]["numerics"]["t_end"] == 0.3
    assert frames(base_run) == pvd_frames(base_run) == ["frame_000000.vtu", "frame_000100.vtu", "frame_000200.vtu",
                                                        "frame_000250.vtu", "frame_000300.vtu"]


# --- file errors --------------------------------------------------------------------------------

def _write(path, points, cells):
    meshio.Mesh(np.column_stack([points, np.zeros(len(points))]), cells).write(path)
    return str(path)


def _renamed(path, new):
    Path(path).rename(new)
    return str(new)


def bad_mesh_files(tmp):
    d = disk_mesh(300)
    p, t = d.points, d.triangles
    hole = t[np.hypot(*p[t].mean(1).T) > 0.3]
    used = np.unique(hole)
    remap = -np.ones(len(p), int)
    remap[used] = np.arange(len(used))
    # a zero-area triangle: a new vertex at the midpoint of a boundary edge, joined to the edge's ends
    e = d.boundary[:2]
    pz = np.concatenate([p, [p[e].mean(0)]])
    (tmp / "junk.vtu").write_text("this is not a mesh\n")
    (tmp / "folder.vtu").mkdir()
    return {
        "missing": (str(tmp / "nonexistent.vtu"), "no such file"),
        "junk": (str(tmp / "junk.vtu"), "not a mesh file meshio can read"),
        "no extension": (_renamed(_write(tmp / "mesh.vtu", p, [("triangle", t)]), tmp / "meshfile"),
                         "not a mesh file meshio can read (Could not deduce file format"),
        "folder": (str(tmp / "folder.vtu"), "is a folder, not a mesh file"),
        "quads": (_write(tmp / "quad.vtu", p[:4], [("quad", np.array([[0, 1, 2, 3]]))]),
                  "has no triangle cells (it has quad)"),
        "quads and triangles": (_write(tmp / "mixed.vtu", p, [("triangle", t), ("quad", np.array([[0, 1, 2, 3]]))]),
                                "mixes triangles with quad cells"),
        "hole": (_write(tmp / "annulus.vtu", p[used], [("triangle", remap[hole])]), "2 boundary loops"),
        "two pieces": (_write(tmp / "two.vtu", np.concatenate([p, p + [3.0, 0.0]]),
                              [("triangle", np.concatenate([t, t + len(p)]))]), "2 connected pieces"),
        "zero-area cell": (_write(tmp / "zero.vtu", pz, [("triangle", np.concatenate([t, [[e[0], len(p), e[1]]]]))]),
                           "1 degenerate (zero-area) triangles"),
    }


def test_bad_mesh_files_name_the_option_and_the_fault(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, (path, reason) in bad_mesh_files(tmp_path).items():
        code, err, _ = cli(capsys, "run", "--mesh", path, "--t-end", "0.002", "--quiet")
        assert code == 2, (name, code, err)
        assert err.startswith(f"fvcell: error: --mesh {path}: ") and reason in err, (name, err)
        assert len(err.strip().splitlines()) == 1, (name, err)    # one line, no meshio noise, no traceback
    assert not (tmp_path / "runs").exists()                        # refused before any work


def test_bad_output_paths_name_the_option(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("x")
    cases = [
        (["run", "--out", "FILE", "--quiet"], "--out FILE: is a file, not a folder"),
        (["run", "--out", "FILE/sub", "--quiet"], f"--out FILE/sub: {tmp_path / 'FILE'} is a file"),
        (["mesh", "--cells", "0"], "--cells 0: out of range: allowed 200 <= cells <= 120000"),
        (["mesh", "--cells", "1e3.5"], "--cells '1e3.5': not a number"),
        (["mesh", "--l", "1.5"], "--l 1.5: out of range for 5000 cells: allowed 0.05 <= l <= 0.9810"),
        (["mesh", "--cells", "300", "--l", "0.95"], "--l 0.95: out of range for 300 cells: allowed 0.05 <= l <= 0.9222"),
        (["mesh", "--out", "/nonexistent/dir/x.vtu"], "--out /nonexistent/dir/x.vtu: folder /nonexistent/dir does "
                                                      "not exist"),
        (["mesh", "--out", "disk.foo"], "--out disk.foo: unknown mesh format '.foo'"),
        (["mesh", "--out", str(tmp_path)], f"--out {tmp_path}: is a folder"),
    ]
    for args, message in cases:
        code, err, _ = cli(capsys, *args)
        assert code == 2 and err.startswith("fvcell: error: ") and message in err, (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]


def test_a_format_whose_package_is_missing_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    """meshio's XDMF writer and reader need h5py; without it `fvcell mesh --out disk.xdmf` and
    `fvcell run --mesh disk.xdmf` say so in one line, before any work (h5py hidden here)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "h5py", None)   # import h5py -> ModuleNotFoundError
    code, err, out = cli(capsys, "mesh", "--cells", "300", "--out", "disk.xdmf")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("fvcell: error: --out disk.xdmf: writing .xdmf needs the Python package 'h5py'"), err
    (tmp_path / "disk.xdmf").write_text(   # one triangle, its data inline (XML), as meshio writes XDMF 3
        '<Xdmf Version="3.0"><Domain><Grid Name="Grid"><Geometry GeometryType="XY"><DataItem DataType="Float" '
        'Dimensions="3 2" Format="XML" Precision="8">0 0 1 0 0 1</DataItem></Geometry><Topology '
        'TopologyType="Triangle" NumberOfElements="1"><DataItem DataType="Int" Dimensions="1 3" Format="XML" '
        'Precision="4">0 1 2</DataItem></Topology></Grid></Domain></Xdmf>')
    code, err, out = cli(capsys, "run", "--mesh", "disk.xdmf", "--quiet")
    assert code == 2 and "reading .xdmf needs the Python package 'h5py'" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["disk.xdmf"]


def test_a_mesh_written_by_fvcell_mesh_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err, out = cli(capsys, "mesh", "--cells", "300", "--out", "disk.vtu")
    assert code == 0 and "wrote disk.vtu" in out, err
    code, err, out = cli(capsys, "run", "--mesh", "disk.vtu", "--t-end", "0.002", "--out", "r", "--quiet",
                         "--paper-stepping")
    assert code == 0 and "2 steps to t = 0.002" in out, err


def test_resume_and_mesh_input_errors(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "checkpoint.npz").write_bytes(b"PK\x03\x04 truncated")
    (tmp_path / "FILE").write_text("x")
    mesh = _write(tmp_path / "disk.vtu", disk_mesh(300).points, [("triangle", disk_mesh(300).triangles)])
    for args, message in [
        (["run", "--resume", "bad"], "--resume bad: checkpoint.npz there is not a readable fvcell checkpoint"),
        (["run", "--resume", "nothing"], "--resume nothing: no checkpoint.npz there"),
        (["run", "--resume", "FILE"], "--resume FILE: is a file, not a folder"),
        (["run", "--mesh", mesh, "--cells", "500"], f"--cells with --mesh {mesh}: the mesh file fixes the cells"),
    ]:
        code, err, _ = cli(capsys, *args, "--quiet")
        assert code == 2 and err.startswith("fvcell: error: ") and message in err, (args, err)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("steps", [None, 100], ids=["adaptive", "fixed"])
def test_progress_gives_no_eta_before_the_first_step_and_extrapolates_after(monkeypatch, steps):
    """Progress's ETA: the elapsed time scaled by what is left (of t_end, or of the steps); '-' at the
    first level, where a run has taken no step (an adaptive run's ETA was 1e298 s there)."""
    import io
    from types import SimpleNamespace

    clock = iter([0.0, 5.0, 30.0])            # Progress created; the first level; a quarter of the run done
    monkeypatch.setattr(output.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    p = output.Progress(steps, seconds=0.0, stream=out, t_end=4.0)
    p.on_level(SimpleNamespace(n=0, t=0.0), None, {"area": np.pi})
    p.on_level(SimpleNamespace(n=25, t=1.0), None, {"area": np.pi})
    first, quarter = out.getvalue().splitlines()
    assert first.endswith("elapsed 5 s  ETA -")
    assert quarter.endswith("elapsed 30 s  ETA 90 s")    # 30 s for a quarter: 90 s for the rest
