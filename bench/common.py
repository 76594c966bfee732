"""Helpers shared by the benchmarks: timing, machine facts, result files."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def best_of(fn, repeat: int = 3) -> float:
    """Fastest wall time of ``repeat`` calls (s): the least-disturbed run on a shared machine."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def timed_stage(stage: str, cache_dir: str, upstream: tuple[str, ...] = ("nodes", "scene")):
    """(config, runner, report) of one Helsinki stage run after its upstream, so that the
    report's seconds are the stage's own."""
    from pipeline.config import load_config
    from pipeline.runner import Runner

    cfg = load_config("data/scenarios/helsinki.toml")
    runner = Runner(cfg, cache_dir, echo=lambda s: None)
    for up in upstream:
        runner.run(up)
    return cfg, runner, runner.run(stage)[-1]


def machine() -> dict:
    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                       time.gmtime())}


def write(name: str, result: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({"benchmark": name, "machine": machine(), **result}, indent=1))
    return path
