"""Route search time on the Helsinki graph and a 10,000-node grid; cold and warm demo runs."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np

from pipeline.config import load_config
from pipeline.runner import Runner
from stages.route import best_path, k_shortest_paths
from stages.trip import (
    arrival_samples,
    detour_limit_m,
    edge_cost_lower_bounds,
    snap_to_intersection,
)

ROOT = Path(__file__).resolve().parents[1]


def _grid(n_side: int, rng):
    g = nx.MultiDiGraph()
    samples = {}
    for i in range(n_side):
        for j in range(n_side):
            for di, dj in ((1, 0), (0, 1), (-1, 0), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < n_side and 0 <= b < n_side:
                    m = 9  # 100 m blocks at 11.1 m spacing
                    g.add_edge((i, j), (a, b), 0, length=100.0)
                    samples[((i, j), (a, b), 0)] = (
                        np.full(m, 100.0 / m), rng.gamma(6.0, 3.5, m),
                        (rng.random(m) < 0.1).astype(float))
    return g, samples


def _demo_seconds(cache: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pipeline", "demo", "--scenario",
                    str(ROOT / "data/scenarios/helsinki.toml"), "--cache", str(cache)],
                   cwd=cache.parent, check=True, capture_output=True)
    return time.perf_counter() - t0


def run() -> dict:
    out: dict = {}
    cfg = load_config(ROOT / "data/scenarios/helsinki.toml")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        out["demo_cold_s"] = round(_demo_seconds(cache), 1)
        out["demo_warm_s"] = round(_demo_seconds(cache), 1)
        runner = Runner(cfg, cache, echo=lambda s: None)
        city, rn, integ = (runner.artifact(s) for s in ("city", "nodes", "integrity"))
        src, _ = snap_to_intersection(rn.nodes, city.frame, *cfg.trip.start, 150.0)
        dst, _ = snap_to_intersection(rn.nodes, city.frame, *cfg.trip.target, 150.0)
        samples = arrival_samples(rn.edge_samples, integ.hpl_m, integ.fault,
                                  cfg.gnss.epoch_step_s, 40 / 3.6)
        limit = detour_limit_m(city.graph, k_shortest_paths(city.graph, src, dst, 1)[0], 2.0)
        t0 = time.perf_counter()
        lb = edge_cost_lower_bounds(rn.edge_samples, integ.hpl_m)
        r = best_path(city.graph, src, dst, samples, max_distance_m=limit, edge_cost_lb=lb)
        out["helsinki"] = {"graph_nodes": city.graph.number_of_nodes(),
                           "graph_edges": city.graph.number_of_edges(),
                           "seconds": round(time.perf_counter() - t0, 3), "labels": r.labels,
                           "feasible": r.feasible, "proven": r.proven_optimal,
                           "binding": r.diagnosis.get("binding")}
        relaxed = best_path(city.graph, src, dst, samples, fault_max=1.0, hal_m=1e9,
                            max_distance_m=limit, edge_cost_lb=lb)
        out["helsinki_unconstrained"] = {"labels": relaxed.labels,
                                              "distance_m": round(relaxed.distance_m, 1)}
    rng = np.random.default_rng(5)
    g, samples = _grid(100, rng)
    # 10,000 nodes; a 1.2 km trip (12 blocks) and a 3 km one (30 blocks), detour bound 1.2
    for name, dst in (("grid_10000_trip_1.2km", (16, 16)), ("grid_10000_trip_3km", (25, 25))):
        src = (10, 10)
        max_d = 1.2 * 100.0 * (dst[0] - src[0] + dst[1] - src[1])
        t0 = time.perf_counter()
        r = best_path(g, src, dst, samples, max_distance_m=max_d, max_labels=50_000)
        seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        blind = best_path(g, src, dst, samples, max_distance_m=max_d, max_labels=50_000,
                          edge_cost_lb={k: 0.0 for k in samples})  # no A* guidance
        out[name] = {"graph_nodes": g.number_of_nodes(), "graph_edges": g.number_of_edges(),
                     "seconds": round(seconds, 2), "labels": r.labels,
                     "feasible": r.feasible, "proven": r.proven_optimal,
                     "distance_m": r.distance_m, "fault_ratio": r.fault_ratio,
                     "without_cost_to_go": {"labels": blind.labels,
                                            "proven": blind.proven_optimal,
                                            "seconds": round(time.perf_counter() - t0, 2)}}
    return out
