"""The whole pipeline on procedural cities of growing size (bench/city_gen.py).

Sizes from ``INTEGROUTE_SCALE_NODES`` (comma-separated road-node targets; default
10000,30000,100000). Each size runs city → report in a fresh cache and a fresh process (so no
size inherits another's memory), the default threaded scheduler; per stage its wall seconds
and its own peak RSS (the runner's ``peak_rss_gb``: ``VmHWM`` reset before the stage).
``exponent``: the least-squares slope of log(total seconds) on log(nodes). A
:data:`bench.common.WARM_UP_NODES`-node city runs first, untimed, in its own process and
folder: Numba compiles its kernels into this tree's cache there, not in the first size's
stages (a fresh checkout's 10k multi-GNSS run, 2026-12-24: integrity 239 s, where 4,096 of
its nodes take 38 s warm).
``INTEGROUTE_SCALE_CONSTELLATIONS`` (comma-separated, e.g. ``G,E,C,R,J``; default: the
scenario's, GPS): the receiver's constellations, from the demo's mixed TLE set. The record
names the commit it ran on. Results: ``bench/results/scale.json``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.city_gen import write_city
from bench.common import WARM_UP_NODES, revision
from pipeline.config import load_config
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[1]

SIZES = tuple(int(n) for n in os.environ.get("INTEGROUTE_SCALE_NODES",
                                             "10000,30000,100000").split(","))
CONSTELLATIONS = [c for c in os.environ.get("INTEGROUTE_SCALE_CONSTELLATIONS", "").split(",")
                  if c]


def one_run(nodes: int, tmp: Path) -> dict:
    """City → report on a procedural city of about ``nodes`` road nodes."""
    made = write_city(tmp / f"city{nodes}", nodes)
    sets = [f"gnss.constellations={json.dumps(CONSTELLATIONS)}"] if CONSTELLATIONS else []
    runner = Runner(load_config(made["scenario"], sets), tmp / f"cache{nodes}", echo=print)
    t0 = time.perf_counter()
    reports = runner.run("report")
    total = time.perf_counter() - t0
    stages = {r.stage: {"seconds": round(r.seconds, 2),
                        "peak_rss_gb": r.summary.get("peak_rss_gb")} for r in reports}
    return {"nodes": runner.reports["nodes"].summary["nodes"], "buildings": made["buildings"],
            "grid_side": made["side"], "stages": stages, "total_s": round(total, 1),
            "peak_rss_gb": max(s["peak_rss_gb"] or 0.0 for s in stages.values())}


def _run_size(nodes: int, tmp: Path) -> dict:
    """:func:`one_run` in a fresh process."""
    out = tmp / f"run{nodes}.json"
    subprocess.run([sys.executable, "-c", "import json, sys; from pathlib import Path; "
                    "from bench.scale import one_run; Path(sys.argv[3]).write_text("
                    "json.dumps(one_run(int(sys.argv[1]), Path(sys.argv[2]))))",
                    str(nodes), str(tmp), str(out)], check=True, cwd=ROOT)
    return json.loads(out.read_text())


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "warm").mkdir()
        _run_size(WARM_UP_NODES, Path(tmp) / "warm")
        runs = [_run_size(n, Path(tmp)) for n in SIZES]
    x = np.log([r["nodes"] for r in runs])
    y = np.log([r["total_s"] for r in runs])
    exponent = float(np.polyfit(x, y, 1)[0]) if len(runs) > 1 else None
    return {"commit": revision(), "constellations": CONSTELLATIONS or ["G"], "runs": runs,
            "exponent": None if exponent is None else round(exponent, 3),
            "scheduler": "threads (default)"}
