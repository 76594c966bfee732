"""Departure sweep on the demo: 2 hours at 1-minute steps over one integrity window."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from pipeline.config import load_config
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ['route.departure_window="2h"', 'route.departure_step="1min"']


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config(ROOT / "data/scenarios/helsinki.toml", SWEEP)
        runner = Runner(cfg, Path(tmp) / "cache", echo=lambda s: None)
        t0 = time.perf_counter()
        reports = {r.stage: r for r in runner.run("route")}
        total = time.perf_counter() - t0
        sweep = json.loads((reports["route"].path / "sweep.json").read_text())
        single = Runner(load_config(ROOT / "data/scenarios/helsinki.toml"), Path(tmp) / "one",
                        echo=lambda s: None)
        one = {r.stage: r for r in single.run("route")}
    rows = sweep["rows"]
    return {"departures": len(rows), "feasible_departures": sum(r["feasible"] for r in rows),
            "best": sweep["best"], "pipeline_seconds_cold": round(total, 1),
            "integrity_seconds_window": reports["integrity"].summary["seconds"],
            "integrity_epochs_window": reports["integrity"].summary["epochs"],
            "integrity_seconds_single_departure": one["integrity"].summary["seconds"],
            "sweep_seconds": sweep["seconds"],
            "seconds_per_extra_departure": sweep["seconds_per_departure"],
            "route_stage_seconds_single_departure": round(one["route"].seconds, 2)}
