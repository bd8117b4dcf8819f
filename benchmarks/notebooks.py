"""Wall time of every notebook executed top to bottom at one size (FVCELL_NB_SIZE small or paper).
Writes results/benchmarks/notebooks-SIZE.json (and prints a table). The executed copies go to a
scratch folder, so the committed notebooks stay without outputs:

    OMP_NUM_THREADS=1 python benchmarks/notebooks.py --size paper [--only 01 03]
"""
import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import nbclient
import nbformat

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=("small", "paper"), default="small")
    ap.add_argument("--only", nargs="*", default=None, help="notebook name prefixes (default: all)")
    ap.add_argument("--timeout", type=float, default=7200, help="per-cell timeout in seconds")
    ap.add_argument("--out", default=str(ROOT / "results" / "benchmarks"))
    a = ap.parse_args(argv)
    os.environ["FVCELL_NB_SIZE"] = a.size
    paths = sorted((ROOT / "notebooks").glob("*.ipynb"))
    if a.only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in a.only)]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"notebooks-{a.size}.json"
    rows = json.loads(target.read_text())["rows"] if target.exists() else {}
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        load = os.getloadavg()
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:   # the notebooks write their runs beside themselves
            nbclient.NotebookClient(nb, timeout=a.timeout, kernel_name="python3",
                                    resources={"metadata": {"path": tmp}}).execute()
        dt = time.perf_counter() - t0
        rows[path.stem] = {"seconds": round(dt, 1), "load_before": [round(x, 2) for x in load],
                           "load_after": [round(x, 2) for x in os.getloadavg()],
                           "date": time.strftime("%Y-%m-%d %H:%M")}
        print(f"{path.stem}: {dt:.1f} s at size {a.size} (load average before {load[0]:.2f})", flush=True)
        # written after every notebook, so a long session keeps what it measured
        target.write_text(json.dumps({"size": a.size, "machine": platform.node(), "cpus": os.cpu_count(),
                                      "omp_threads": os.environ.get("OMP_NUM_THREADS"), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
