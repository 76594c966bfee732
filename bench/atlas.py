"""Atlas build on the Helsinki scene: pipeline rays/s vs raw Open3D on the same call mix."""

from __future__ import annotations

import tempfile
import time

import numpy as np

from bench.common import timed_stage
from stages import atlas as atlas_mod


def _raw_open3d_seconds(scene, nodes: np.ndarray, grid, chunk: int) -> tuple[float, int]:
    """Time of the Open3D calls alone (prebuilt tensors) for the atlas' exact rays."""
    rc = scene.raycasting
    seconds, rays = 0.0, 0
    for i in range(0, len(nodes), chunk):
        part = scene.local(nodes[i:i + chunk])
        primary = atlas_mod.primary_rays(part, grid)
        t0 = time.perf_counter()
        hit = rc.cast_rays(primary)
        seconds += time.perf_counter() - t0
        to_wall, to_sky = atlas_mod.validation_rays(
            atlas_mod.specular_candidates(scene, part, grid, hit))
        t0 = time.perf_counter()
        rc.cast_rays(to_wall)
        rc.test_occlusions(to_sky)
        seconds += time.perf_counter() - t0
        rays += primary.shape[0] + to_wall.shape[0] + to_sky.shape[0]
    return seconds, rays


def run(repeats: int = 3) -> dict:
    """Pipeline and raw runs alternate ``repeats`` times; the median ratio is the figure."""
    trials = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            cfg, runner, report = timed_stage("atlas", tmp)
            scene, nodes = runner.artifact("scene"), runner.artifact("nodes").enu_m
            grid = atlas_mod.SkyGrid(cfg.atlas.az_step_deg, cfg.atlas.el_step_deg,
                                     cfg.gnss.el_mask_deg)
            raw_s, raw_rays = _raw_open3d_seconds(scene, nodes, grid, cfg.atlas.chunk_nodes)
        s = report.summary
        trials.append({"atlas_seconds": s["seconds"], "pipeline_rays_per_s": s["rays_per_s"],
                       "raw_open3d_rays_per_s": round(raw_rays / raw_s),
                       "ratio": round(s["rays_per_s"] / (raw_rays / raw_s), 3),
                       "stage_seconds_incl_io": round(report.seconds, 2)})
    best = sorted(trials, key=lambda t: t["ratio"])[len(trials) // 2]
    return {
        "scene_triangles": scene.n_triangles, "nodes": s["nodes"], "grid_deg": [1.0, 1.0],
        "cells_per_node": s["cells"], "rays": s["rays"], "raw_open3d_rays": raw_rays,
        "pipeline_over_raw_median": best["ratio"], "trials": trials,
        "atlas_seconds": best["atlas_seconds"],
        "nodes_per_s": round(s["nodes"] / best["atlas_seconds"], 1), "size_mb": s["size_mb"],
        "bytes_per_node": s["bytes_per_node"],
        "encoding": "zarr v3, chunks of atlas.chunk_nodes nodes × full sky, zstd level 1: los "
                    "bool, excess uint16 centimetres, loss uint8 0.05 dB (sentinels for none)",
        "excess_beyond_range": s["excess_beyond_range"],
    }
