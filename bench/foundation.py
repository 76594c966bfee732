"""Time of the city, scene and nodes stages on the embedded Helsinki scenario."""

from __future__ import annotations

import tempfile
import time

from pipeline.config import load_config
from pipeline.runner import Runner


def run() -> dict:
    cfg = load_config("data/scenarios/helsinki.toml")
    out: dict = {"scenario": "data/scenarios/helsinki.toml", "stages": {}}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        reports = Runner(cfg, tmp, echo=lambda s: None).run("nodes")
        Runner(cfg, tmp, echo=lambda s: None).run("scene")
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        Runner(cfg, tmp, echo=lambda s: None).run("scene")
        Runner(cfg, tmp, echo=lambda s: None).run("nodes")
        warm = time.perf_counter() - t0
        runner = Runner(cfg, tmp + "/x", echo=lambda s: None)
        for stage in ("city", "scene", "nodes"):
            r = runner.run(stage)[-1]
            out["stages"][stage] = {"seconds": round(r.seconds, 3), **r.summary}
    out["cold_city_scene_nodes_s"] = round(cold, 3)
    out["warm_reuse_s"] = round(warm, 3)
    out["nodes_stage_runs"] = [r.status for r in reports]
    return out
