"""The one-edge gain bound's screen checked against an unscreened run: the LTE channel of the
demo's nodes and of a sample of the 10k-node procedural city (bench/city_gen.py), traced with
the D, GD, DG, WD and DW candidates certainly under the floor left out
(:func:`stages.lte.utd.gain_bound`) and with every candidate weighed; every table entry
compared, the paths above −130 and −125 dB that the screen loses counted, the received pairs
whose verdict changes, and the seconds of each. ``LTE_SCREEN_CITY_NODES`` (512) nodes of the
city, evenly spaced. Results: ``bench/results/lte_screen.json``.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

import stages.lte.diffraction as diffraction
import stages.lte.wall_edge as wall_edge
from bench.city_gen import write_city
from pipeline.config import load_config
from pipeline.runner import Runner
from stages import lte

ROOT = Path(__file__).resolve().parents[1]
CITY_NODES = int(os.environ.get("LTE_SCREEN_CITY_NODES", "512"))


def _strong_paths(table: dict, floor_db: float) -> int:
    """Paths in the table at or above ``floor_db`` (power gain)."""
    gain = np.abs(table["path_gain"].astype(np.complex128))
    return int((20 * np.log10(np.maximum(gain, 1e-300)) >= floor_db).sum())


def _compare(scenario: Path, cache: Path, n_nodes: int | None) -> dict:
    cfg = load_config(scenario)
    runner = Runner(cfg, cache, echo=lambda s: None)
    scene = runner.artifact("scene").build_bvh()
    from pipeline.steps.nodes import node_positions

    runner.artifact("nodes")
    rx = node_positions(runner.reports["nodes"].path)
    if n_nodes is not None:
        rx = rx[np.linspace(0, len(rx) - 1, min(n_nodes, len(rx))).astype(int)]
    bs, tx = lte.stations_in_scene(cfg.input_file("lte.base_stations"), cfg.lte.channel,
                                   runner.artifact("city").frame, scene)
    geometry = lte.PathSolver(scene, cfg.lte.channel).geometry
    screens = diffraction.bound_floor, wall_edge.bound_floor
    out, seconds = {}, {}
    try:
        for screened in (True, False):
            floor = screens[0] if screened else (lambda *_: (0.0, 0.0))
            diffraction.bound_floor = wall_edge.bound_floor = floor
            solver = lte.PathSolver(scene, cfg.lte.channel, geometry)
            lte.trace_rows(solver, rx[:4], tx, bs.tx_power_dbm, bs.frequency_hz)  # compile
            t0 = time.perf_counter()
            out[screened] = lte.trace_rows(solver, rx, tx, bs.tx_power_dbm, bs.frequency_hz)
            seconds[screened] = round(time.perf_counter() - t0, 2)
    finally:
        diffraction.bound_floor, wall_edge.bound_floor = screens
    a, b = out[True], out[False]
    lost = {f"paths_lost_above_{-f:.0f}_db": _strong_paths(b, f) - _strong_paths(a, f)
            for f in (cfg.lte.channel.path_loss_threshold_db, -125.0)}
    return {"nodes": len(rx), "pairs_traced": a["pairs_traced"],
            "received_fraction": round(float(a["received"].mean()), 4),
            "identical": all(np.array_equal(a[k], b[k], equal_nan=True)
                             for k in a if k != "pairs_traced"),
            **lost, "received_pairs_changed": int((a["received"] != b["received"]).sum()),
            "seconds_screened": seconds[True], "seconds_unscreened": seconds[False]}


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        demo = _compare(ROOT / "data/scenarios/helsinki.toml", Path(tmp) / "demo", None)
        made = write_city(Path(tmp) / "city", 10000)
        city = _compare(Path(made["scenario"]), Path(tmp) / "city-cache", CITY_NODES)
    return {"demo": demo, "city_10k_sample": city}
