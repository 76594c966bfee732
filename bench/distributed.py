"""The chunked stages on a ``distributed.LocalCluster``: 1 vs 2 worker processes × 1 thread.

The Helsinki atlas, lte and integrity stages, each run in a fresh cache against a local
cluster (``Runner(..., scheduler=address)``, as ``--scheduler`` does), with Numba and OpenMP
pinned to one thread per worker (``NUMBA_NUM_THREADS`` / ``OMP_NUM_THREADS`` set before the
workers start), and the same stages on the default in-process threaded scheduler for
reference. Results: ``bench/results/distributed.json``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pipeline.config import load_config
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("atlas", "lte", "integrity")


def _stage_seconds(cache: Path, scheduler: str | None) -> dict:
    runner = Runner(load_config(ROOT / "data/scenarios/helsinki.toml"), cache,
                    scheduler=scheduler, echo=lambda s: None)
    for up in ("scene", "nodes", "sky"):
        runner.run(up)
    return {s: round(runner.run(s)[-1].seconds, 2) for s in STAGES}


def run() -> dict:
    from distributed import LocalCluster

    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["threads_in_process"] = _stage_seconds(Path(tmp) / "threads", None)
        saved = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
        os.environ.update(NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
        try:
            for workers in (1, 2):
                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
                    out[f"local_cluster_{workers}x1"] = _stage_seconds(
                        Path(tmp) / f"cluster{workers}", cluster.scheduler_address)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    one, two = out["local_cluster_1x1"], out["local_cluster_2x1"]
    out["speedup_2_vs_1_workers"] = {s: round(one[s] / two[s], 2) for s in STAGES}
    return out
