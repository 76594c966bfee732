"""LTE channel on the Helsinki scene: node × base-station pairs per second, full stage time."""

from __future__ import annotations

import tempfile

from bench.common import timed_stage


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg, _, report = timed_stage("lte", tmp)
    s = report.summary
    return {"base_stations": s["base_stations"], "nodes": s["nodes"],
            "max_reflections": cfg.lte.max_reflections, "diffraction": cfg.lte.diffraction,
            "rays_per_bs": cfg.lte.rays,
            "pairs_per_s": s["pairs_per_s"], "lte_chunks_seconds": s["seconds"],
            "stage_seconds_incl_io": round(report.seconds, 2),
            "received_fraction": s["received_fraction"], "median_paths": s["median_paths"],
            "median_abs_bias_m": s["median_abs_bias_m"],
            "note": "numba kernels compiled on first use are cached on disk; this run includes "
                    "their loading, not their compilation, when the cache is warm"}
