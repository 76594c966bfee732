"""route step: the integrity-constrained optimum, the seed's candidates, per-node profiles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.config import Config, ConfigError
from pipeline.steps.base import Context, Step, step_sources
from stages import route as route_mod
from stages import trip as trip_mod
from stages.report import json_safe


def trip_ends(cfg: Config, city, rn) -> tuple[tuple[int, float], tuple[int, float]]:
    """((start node, snap m), (target node, snap m)) of ``trip.start`` / ``trip.target``.

    Raises ConfigError when one is unset, TripError when one is off the map or both snap to
    the same intersection."""
    ends = []
    for name in ("start", "target"):
        latlon = getattr(cfg.trip, name)
        if latlon is None:
            raise ConfigError(f"{cfg.path}: trip.{name} is not set (lat, lon)")
        ends.append(trip_mod.snap_to_intersection(rn.nodes, city.frame, latlon[0], latlon[1],
                                                  cfg.trip.snap_max_m, f"trip.{name}"))
    if ends[0][0] == ends[1][0]:
        raise trip_mod.TripError(f"trip.start and trip.target snap to the same intersection "
                                 f"(OSM node {ends[0][0]}): there is no route to plan")
    return ends[0], ends[1]


def preflight(runner) -> None:
    """Check the trip's ends on the early city and nodes artifacts, before the heavy stages."""
    trip_ends(runner.cfg, runner.artifact("city"), runner.artifact("nodes"))


def shown_paths(optimal: dict, candidates: list[dict]) -> list[dict]:
    """The paths the report shows: candidates, then the optimum or, when none is feasible,
    the best path under each constraint alone and an 'optimal (none feasible)' row."""
    paths = [dict(c) for c in candidates]
    if optimal["feasible"]:
        return [*paths, {"name": "optimal", **optimal}]
    diag = optimal["diagnosis"]
    for key, name in (("hal_only", "best under HAL only"),
                      ("fault_only", "best under fault ratio only")):
        if "edges" in diag.get(key, {}):
            paths.append({"name": name, **diag[key]})
    return [*paths, {"name": "optimal (none feasible)", **{k: optimal[k] for k in (
        "distance_m", "mean_hpl_m", "max_hpl_m", "fault_ratio", "cost", "feasible")}}]


def build(ctx: Context) -> dict:
    """Search the optimum, evaluate the candidates, write route.json with node profiles."""
    cfg, r = ctx.cfg, ctx.cfg.route
    city, rn, integ = ctx.upstream("city"), ctx.upstream("nodes"), ctx.upstream("integrity")
    (src, src_d), (dst, dst_d) = trip_ends(cfg, city, rn)
    speed, step_s = cfg.trip.speed_kmh / 3.6, cfg.gps.epoch_step_s
    samples = trip_mod.arrival_samples(rn.edge_samples, integ.hpl_m, integ.fault, step_s, speed)
    shortest = route_mod.k_shortest_paths(city.graph, src, dst, r.candidates)
    limit = trip_mod.detour_limit_m(city.graph, shortest[0], r.max_detour)
    optimum = route_mod.best_path(city.graph, src, dst, samples, r.fault_max, r.hal_m, speed,
                                  r.max_labels, limit,
                                  trip_mod.edge_cost_lower_bounds(rn.edge_samples, integ.hpl_m))
    candidates = [{"name": f"path {i + 1}" + (" (shortest)" if i == 0 else ""),
                   "shortest": i == 0, **route_mod.evaluate_path(
                       city.graph, edges, samples, r.fault_max, r.hal_m, speed).summary()}
                  for i, edges in enumerate(shortest)]
    start_id = int(np.flatnonzero(rn.nodes["osm_node"].to_numpy(dtype=float) == src)[0])
    paths = shown_paths(optimum.summary(), candidates)
    for p in paths:
        if p.get("edges"):
            p["profile"] = trip_mod.node_profile(rn.edge_samples, start_id, p["edges"],
                                                 integ.hpl_m, integ.fault, step_s,
                                                 speed).as_dict()
    out = {"scenario": cfg.scenario.name, "departure_utc": cfg.trip.departure_utc,
           "start": {"latlon": list(cfg.trip.start), "node": src, "node_id": start_id,
                     "snap_m": round(src_d, 1)},
           "target": {"latlon": list(cfg.trip.target), "node": dst, "snap_m": round(dst_d, 1)},
           "constraints": {"fault_max": r.fault_max, "hal_m": r.hal_m,
                           "max_distance_m": limit},
           "speed_kmh": cfg.trip.speed_kmh, "optimal": optimum.summary(),
           "candidates": candidates, "paths": paths}
    (ctx.out_dir / "route.json").write_text(json.dumps(json_safe(out), indent=1))
    return {"feasible": optimum.feasible, "cost": optimum.cost, "distance_m": optimum.distance_m,
            "labels": optimum.labels, "candidates": len(candidates),
            "candidates_feasible": sum(c["feasible"] for c in candidates),
            "shortest_distance_m": candidates[0]["distance_m"] if candidates else float("nan")}


def load_route(d: Path) -> dict:
    """route.json of folder ``d``."""
    return json.loads((d / "route.json").read_text())


def describe(s: dict) -> str:
    """The summary line."""
    head = (f"optimum {s['distance_m']:.0f} m, cost {s['cost']:.3g} m², " if s["feasible"]
            else "no feasible path (see diagnosis), ")
    return (head + f"{s['labels']:,} labels; {s['candidates_feasible']}/{s['candidates']} "
                   f"candidates feasible, shortest {s['shortest_distance_m']:.0f} m")


STEP = Step("route", ("city", "nodes", "integrity"), ("route", "trip", "gps.epoch_step_s"),
            step_sources(__name__, "route", "trip"), build, load_route, files=("route.json",),
            preflight=preflight,
            describe=describe)
