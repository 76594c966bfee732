"""Terrain on the Andorra (Encamp) scenario: cost and effect of the DEM, side by side in one run.

Three variants of data/scenarios/andorra.toml: the terrain out to the default 20 km horizon,
out to 2 km only (``area.terrain_horizon_m = 2000``, just enough to hold the ridge base
stations 1.3 km out), and flat ground (no ``area.terrain``). Per variant: scene triangles,
atlas seconds and rays, and at the road nodes the share of sky cells (above the 5° mask) whose
first hit is the terrain or a building; then LTE coverage, integrity (faulty share, HPL
median / p95) and the route verdict.
"""

from __future__ import annotations

import resource
import tempfile
from pathlib import Path

from pipeline.config import load_config
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "data" / "scenarios" / "andorra.toml"
VARIANTS = {"terrain_20km": [], "terrain_2km": ["area.terrain_horizon_m=2000"],
            "flat": ["area.terrain="]}  # 2 km: the nearest horizon that still holds the ridge sites


def _variant(overrides: list[str], cache: Path) -> dict:
    cfg = load_config(SCENARIO, overrides)
    runner = Runner(cfg, cache, echo=lambda s: None)
    reports = {r.stage: r for r in runner.run("route")}
    atlas, lte, integ, route = (reports[s].summary for s in ("atlas", "lte", "integrity",
                                                            "route"))
    return {
        "scene_triangles": reports["scene"].summary["triangles"],
        "terrain": reports["terrain"].summary,
        "atlas_s": atlas["seconds"], "atlas_rays": atlas["rays"],
        "los_fraction": round(atlas["los_fraction"], 4),
        "blocked_first_hit": {
            "terrain": round(atlas["blocked_by_terrain_fraction"], 4),
            "buildings": round(1 - atlas["los_fraction"] - atlas["blocked_by_terrain_fraction"]
                               - atlas["blocked_by_structure_fraction"], 4)},
        "lte_received": round(lte["received_fraction"], 4),
        "lte_median_abs_bias_m": round(lte["median_abs_bias_m"], 3),
        "faulty_fraction": round(integ["fault_fraction"], 4),
        "hpl_median_m": round(integ["hpl_median_m"], 2),
        "hpl_p95_m": round(integ["hpl_p95_m"], 2),
        "route_feasible": route["feasible"],
        "route_candidates_feasible": f"{route['candidates_feasible']}/{route['candidates']}",
        "route_min_fault_max": route["min_fault_max"], "route_min_hal_m": route["min_hal_m"],
    }


def run() -> dict:
    shared = ROOT.parent / "shared" / "data"
    needed = [shared / "osm/andorra.osm.pbf", shared / "dem/N42E001.hgt.zip"]
    if not all(p.is_file() for p in needed):
        return {"skipped": f"needs the shared test data beside the checkout: {needed}"}
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, overrides in VARIANTS.items():
            out[name] = _variant(overrides, Path(tmp) / name)
    out["peak_rss_gb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6, 2)
    out["atlas_time_ratio_20km_vs_flat"] = round(out["terrain_20km"]["atlas_s"]
                                                 / out["flat"]["atlas_s"], 2)
    return out
