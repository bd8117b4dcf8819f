"""`fvcell sweep`: a 4-point sweep (fvcell and the FEM reference at two ρtot, 300 cells, T = 0.02)
on the local pool, on a real Dask LocalCluster (the same sweep.csv to the bit), killed after two
runs and resumed (two new runs, the same table); a failing point is a row with its message; a
worker that dies is retried once, alone, then failed; bad input is refused before any run.
The CLI tests call `fvcell.cli.main`, the command's own entry point."""
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import fvcell
from fvcell import cli
from fvcell.batch import Runner
from fvcell.output import Lock
from fvcell.pool import Workers
from fvcell.sweep_metrics import metrics
from fvcell.sweep_outputs import read_series

FOUR = ["sweep", "paper-uniform", "--grid", "rho_tot=6,12", "--method", "fvcell,fem", "--cells", "300",
        "--t-end", "0.02", "--quiet"]


def table(folder):
    """sweep.csv as a list of dicts of strings, without the wall time (the only column that may differ)."""
    with open(folder / "sweep.csv") as f:
        return [{k: v for k, v in r.items() if k != "wall"} for r in csv.DictReader(f)]


def sweep_json(folder):
    return json.loads((folder / "sweep.json").read_text())


def test_four_point_sweep_on_the_pool_on_dask_and_killed_and_resumed(tmp_path):
    # on the local pool
    local = tmp_path / "local"
    assert cli.main(FOUR + ["--workers", "2", "--out", str(local)]) == 0
    rows = table(local)
    assert [(r["method"], r["rho_tot"], r["status"]) for r in rows] == [
        ("fvcell", "6.0", "ok"), ("fem", "6.0", "ok"), ("fvcell", "12.0", "ok"), ("fem", "12.0", "ok")]
    for r in rows:
        s = read_series(local / r["series"])
        assert len(s["t"]) == int(r["steps"]) + 1 and s["t"][-1] == pytest.approx(0.02, abs=1e-12)
        assert float(r["area_change"]) == s["area"][-1] / s["area"][0] - 1        # the metric of its own series
        assert float(r["myosin_drift"]) < 1e-12
    change = {(r["method"], r["rho_tot"]): float(r["area_change"]) for r in rows}
    for m in ("fvcell", "fem"):   # the total-stress load: ρtot = 6 shrinks, 12 grows (D1), by either method
        assert change[(m, "6.0")] < 0 < change[(m, "12.0")]
    # the point is the run fvcell.run makes with its parameters
    direct = fvcell.run("paper-uniform", cells=300, t_end=0.02, rho_tot=6, figures=False)
    np.testing.assert_allclose(read_series(local / rows[0]["series"])["area"], direct.series["area"], rtol=1e-12)
    info = sweep_json(local)
    assert info["status"] == "completed" and "fvcell sweep paper-uniform --grid rho_tot=6,12" in info["command"]
    assert info["sessions"][0]["versions"]["fvcell"] == fvcell.__version__ and len(info["points"]) == 4
    assert (local / "sweep.png").stat().st_size > 0

    # on a real Dask LocalCluster with 2 worker processes: the same numbers to the bit
    dask = tmp_path / "dask"
    assert cli.main(FOUR + ["--dask", "local", "--workers", "2", "--out", str(dask)]) == 0
    assert "LocalCluster of 2" in sweep_json(dask)["sessions"][0]["executor"]
    assert table(dask) == rows

    # killed after 2 runs, then the same command again: 2 new runs, the same table
    killed = tmp_path / "killed"
    args = FOUR + ["--workers", "1", "--out", str(killed)]
    proc = subprocess.Popen([sys.executable, "-m", "fvcell"] + args, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = killed / "results.jsonl"
    deadline = time.time() + 180
    while not (log.exists() and len(log.read_text().splitlines()) >= 2):
        assert proc.poll() is None and time.time() < deadline, "the sweep ended before its second run"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)   # the sweep and its pool's worker (its process group)
    proc.wait()
    done = len(log.read_text().splitlines())
    assert done == 2 and not (killed / "runs" / "002-fvcell").exists()
    assert cli.main(args) == 0
    info = sweep_json(killed)
    assert [s["status"] for s in info["sessions"]] == ["interrupted", "completed"]
    assert info["sessions"][-1]["new"] == 2 and info["status"] == "completed"
    assert table(killed) == rows


def test_a_failing_point_is_a_row_and_user_metrics(tmp_path):
    """A 2-SBDF step far beyond its stability limit (τ = 0.02, D7) fails mid-run: a row with the
    run's message; the other point runs. A metric of the user's is a function of the series."""
    res = fvcell.sweep("paper-uniform", points=[{"rho_tot": 10}, {"dt": 0.02, "rtol": 0, "scheme": "sbdf2"}],
                       cells=300, t_end=0.04, workers=1, out=tmp_path / "s",
                       metrics={"area_end": lambda s: s["area"][-1]})
    ok, bad = res.rows
    assert ok["status"] == "ok" and bad["status"] == "failed" and res.failed == 1 and res.new == 2
    assert "RunError" in bad["message"] and "step" in bad["message"] and "t = " in bad["message"]
    assert math.isnan(bad["area_change"]) and bad["series"] == ""
    s = read_series(tmp_path / "s" / ok["series"])
    assert ok["area_end"] == s["area"][-1] and ok["area_change"] == metrics(s)["area_change"]
    with open(tmp_path / "s" / "sweep.csv") as f:
        got = list(csv.DictReader(f))
    assert [r["status"] for r in got] == ["ok", "failed"] and float(got[0]["area_end"]) == ok["area_end"]


def _task(spec):
    """A task for the runner, spec (kind, folder). Attempt n of `slow` leaves a marker slow-n, then
    takes 60 s the first time (the pool's death ends it) and 1.5 s after; attempt n of `die` waits
    for slow-n (so `slow` is running beside it), then kills its worker. Anything else: its double."""
    from pathlib import Path

    kind, folder = spec
    mine = sorted(Path(folder).glob(f"{kind}-*"))
    n = len(mine) + 1
    (Path(folder) / f"{kind}-{n}").touch()
    if kind == "slow":
        time.sleep(60.0 if n == 1 else 1.5)
    if kind == "die":
        deadline = time.time() + 60
        while not (Path(folder) / f"slow-{n}").exists() and time.time() < deadline:
            time.sleep(0.02)
        os._exit(3)
    return kind * 2


def test_a_dask_worker_holds_its_next_task_and_progress_counts_only_the_running():
    """On Dask the runner keeps one more task per worker in the executor (pool.window: 2 for one
    single-thread worker, the local pool's 1 for one process), so a worker never waits for the
    round trip to the client; the progress line's `running` still counts only what runs."""
    from fvcell.pool import capacity, window

    with Workers(1) as local:
        assert window(local.executor) == capacity(local.executor) == 1
    with Workers(1, dask="local") as w:
        assert capacity(w.executor) == 1 and window(w.executor) == 2
        r = Runner(w.executor)
        for k in range(4):
            r.submit(k, time.sleep, 0.3)
        seen, done = [], 0
        for out in r.results(tick=0.05):
            seen.append((r.running, r.waiting, len(r._running)))
            done += out is not None
    assert done == 4
    assert max(s[2] for s in seen) == 2, seen        # one running, one queued at the worker
    assert max(s[0] for s in seen) == 1 and seen[0][:2] == (1, 3), seen   # the first tick: 1 runs, 3 to go


def test_a_worker_that_dies_is_retried_once_alone_then_failed(tmp_path):
    with Workers(2) as w:
        runner = Runner(w.executor, restart=w.restart)
        for k in ("slow", "die", "b"):
            runner.submit(k, _task, (k, str(tmp_path)))
        got = {o.key: o for o in runner.results()}
    assert got["slow"].ok and got["slow"].value == "slowslow" and got["b"].value == "bb"
    # "slow" was running beside the dying task when the pool broke: a suspect, run again alone, fine
    # (run together with it again, it would die with it a second time)
    assert got["slow"].attempts == 2 and got["b"].attempts == 1
    d = got["die"]
    assert not d.ok and d.died and d.attempts == 2 and "died" in d.error


def test_bad_input_is_one_line_and_exit_2_before_any_run(tmp_path, capsys):
    out = tmp_path / "never"
    for extra, says in [(["--grid", "rho_tott=5,6"], "did you mean 'rho_tot'"),
                        (["--grid", "rho_tot=5,-1"], "point 1 (fvcell, rho_tot=-1): parameter 'rho_tot'"),
                        (["--grid", "rho_tot=5:4:1"], "STEP > 0"),
                        (["--method", "fvcell,fe"], "allowed methods fvcell, fem"),
                        (["--method", "fem", "--t-end", "0.0105"], "method fem runs fixed steps")]:
        assert cli.main(["sweep", "--out", str(out), "--quiet"] + extra) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1, err
    assert not out.exists()
    live = tmp_path / "live"
    lock = Lock(live).acquire()   # a live sweep (or run) is writing this folder
    try:
        assert cli.main(["sweep", "--grid", "rho_tot=5,6", "--out", str(live), "--quiet"]) == 2
        assert "a live run is writing this folder" in capsys.readouterr().err
    finally:
        lock.release()


def test_without_out_the_same_command_continues_an_unfinished_latest(tmp_path, monkeypatch, capsys):
    import argparse
    from pathlib import Path

    from fvcell import sweep_cli
    from fvcell.output import point_latest
    from fvcell.points import make_points

    monkeypatch.chdir(tmp_path)
    keys = [p.key for p in make_points("paper-uniform", {"rho_tot": [5.0, 6.0]}, None, ("fvcell",), {})]
    args = argparse.Namespace(out=None, scene="paper-uniform")
    out, link = sweep_cli._folder(args, keys)      # nothing there: a new folder, sweeps/latest to point to it
    assert out.parent == Path("sweeps") and out.name.startswith("paper-uniform-") and link == Path("sweeps/latest")
    out.mkdir(parents=True)
    point_latest(link, out)
    for status, same, continued in [("running", True, True), ("completed", True, False), ("running", False, False)]:
        pts = [{"key": k} for k in (keys if same else keys[:1])]
        (out / "sweep.json").write_text(json.dumps({"status": status, "points": pts}))
        got, new_link = sweep_cli._folder(args, keys)
        assert (got == out.resolve() and new_link is None) == continued, (status, same)
    assert "continuing the unfinished sweep" in capsys.readouterr().err
