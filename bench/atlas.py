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
        part = nodes[i:i + chunk]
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


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg, runner, report = timed_stage("atlas", tmp)
        scene, nodes = runner.artifact("scene"), runner.artifact("nodes").enu_m
        s = report.summary
        grid = atlas_mod.SkyGrid(cfg.atlas.az_step_deg, cfg.atlas.el_step_deg,
                                 cfg.gps.el_mask_deg)
        raw_s, raw_rays = _raw_open3d_seconds(scene, nodes, grid, cfg.atlas.chunk_nodes)
    raw_rate = raw_rays / raw_s
    return {
        "scene_triangles": scene.n_triangles, "nodes": s["nodes"], "grid_deg": [1.0, 1.0],
        "cells_per_node": s["cells"], "atlas_seconds": s["seconds"],
        "stage_seconds_incl_io": round(report.seconds, 2), "rays": s["rays"],
        "pipeline_rays_per_s": s["rays_per_s"], "raw_open3d_rays": raw_rays,
        "raw_open3d_rays_per_s": round(raw_rate),
        "pipeline_over_raw": round(s["rays_per_s"] / raw_rate, 3),
        "nodes_per_s": round(s["nodes"] / s["seconds"], 1), "size_mb": s["size_mb"],
        "bytes_per_node": s["bytes_per_node"],
        "encoding": "zarr v3, chunks of atlas.chunk_nodes nodes × full sky, zstd: los bool, "
                    "excess uint16 centimetres, loss uint8 0.05 dB (sentinels for none)",
        "excess_beyond_range": s["excess_beyond_range"],
    }
