"""route step: the integrity-constrained optimum, the seed's candidates, per-node profiles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.config import Config, ConfigError, duration_s
from pipeline.steps.base import Context, Step, step_sources
from stages import route as route_mod
from stages import trip as trip_mod
from stages.report import json_safe
from stages.sky import utc_instant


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
    """Search the optimum, evaluate the candidates, find the constraint frontier, sweep the
    departures; write route.json (with node profiles) and sweep.json / sweep.csv."""
    cfg, r = ctx.cfg, ctx.cfg.route
    city, rn, integ = ctx.upstream("city"), ctx.upstream("nodes"), ctx.upstream("integrity")
    (src, src_d), (dst, dst_d) = trip_ends(cfg, city, rn)
    speed, step_s = cfg.trip.speed_kmh / 3.6, cfg.gnss.epoch_step_s
    samples = trip_mod.arrival_samples(rn.edge_samples, integ.hpl_m, integ.fault, step_s, speed)
    shortest = route_mod.k_shortest_paths(city.graph, src, dst, r.candidates)
    limit = trip_mod.detour_limit_m(city.graph, shortest[0], r.max_detour)
    bounds = trip_mod.edge_cost_lower_bounds(rn.edge_samples, integ.hpl_m)
    search = (city.graph, src, dst, samples)
    candidates = [{"name": f"path {i + 1}" + (" (shortest)" if i == 0 else ""),
                   "shortest": i == 0, **route_mod.evaluate_path(
                       city.graph, edges, samples, r.fault_max, r.hal_m, speed).summary()}
                  for i, edges in enumerate(shortest)]
    # the best feasible candidate is an incumbent: the optimum is never worse than it
    incumbent = min((c for c in candidates if c["feasible"]), key=lambda c: c["cost"],
                    default=None)
    optimum = route_mod.best_path(*search, r.fault_max, r.hal_m, speed, r.max_labels, limit,
                                  bounds, incumbent=[tuple(e) for e in incumbent["edges"]]
                                  if incumbent else None)
    frontier = _frontier(search, r, speed, limit, bounds)
    start_id = int(np.flatnonzero(rn.nodes["osm_node"].to_numpy(dtype=float) == src)[0])
    optimal = optimum.summary()
    paths = shown_paths(optimal, candidates)
    for p in paths:
        if p.get("edges"):
            p["profile"] = trip_mod.node_profile(rn.edge_samples, start_id, p["edges"],
                                                 integ.hpl_m, integ.fault, step_s,
                                                 speed).as_dict()
    sweep = _sweep(ctx, (src, dst), limit)
    out = {"scenario": cfg.scenario.name, "departure_utc": cfg.trip.departure_utc,
           "start": {"latlon": list(cfg.trip.start), "node": src, "node_id": start_id,
                     "snap_m": round(src_d, 1)},
           "target": {"latlon": list(cfg.trip.target), "node": dst, "snap_m": round(dst_d, 1)},
           "constraints": {"fault_max": r.fault_max, "hal_m": r.hal_m,
                           "max_distance_m": limit},
           "search": {"incumbent": incumbent["name"] if incumbent else None,
                      "detour_bound_applied": incumbent is None, "max_distance_m": limit},
           "speed_kmh": cfg.trip.speed_kmh, "optimal": optimal,
           "frontier": frontier, "candidates": candidates, "paths": paths,
           "sweep_best": sweep["best"]}
    (ctx.out_dir / "route.json").write_text(json.dumps(json_safe(out), indent=1))
    return {"feasible": optimum.feasible, "cost": optimum.cost, "distance_m": optimum.distance_m,
            "labels": optimum.labels, "candidates": len(candidates),
            "candidates_feasible": sum(c["feasible"] for c in candidates),
            "shortest_distance_m": candidates[0]["distance_m"] if candidates else float("nan"),
            "min_fault_max": frontier["min_fault_max"], "min_hal_m": frontier["min_hal_m"],
            "departures": len(sweep["rows"]), "departures_feasible": sum(
                row["feasible"] for row in sweep["rows"]), "sweep_seconds": sweep["seconds"]}


def _frontier(search: tuple, r, speed: float, limit: float, bounds: dict) -> dict:
    """The constraint frontier with its Pareto set (route.json's ``frontier``)."""
    frontier = route_mod.constraint_frontier(*search, r.fault_max, r.hal_m, speed,
                                             r.frontier_max_labels, limit, bounds)
    pareto, pareto_proven = route_mod.pareto_paths(*search, speed, r.frontier_max_labels,
                                                   limit, bounds, r.frontier_rounds)
    return {**frontier, "pareto": [p.summary() for p in pareto],
            "proven": frontier["proven"] and pareto_proven,
            "proven_each": {**frontier["proven_each"], "pareto": pareto_proven}}


SWEEP_COLUMNS = ("departure_utc", "feasible", "cost", "distance_m", "mean_hpl_m", "max_hpl_m",
                 "fault_ratio")


def _sweep(ctx: Context, ends: tuple, limit: float) -> dict:
    """Every departure of ``route.departure_window`` (the trip's own one when 0): sweep.json
    and sweep.csv, and the best (feasible, least cost) departure."""
    import csv
    import time

    cfg, r = ctx.cfg, ctx.cfg.route
    rn, integ = ctx.upstream("nodes"), ctx.upstream("integrity")
    departures = np.arange(0.0, duration_s(r.departure_window) + 1e-9,
                           duration_s(r.departure_step))
    t0 = time.perf_counter()
    routes = trip_mod.departure_sweep(ctx.upstream("city").graph, *ends, rn.edge_samples,
                                      integ.hpl_m, integ.fault, cfg.gnss.epoch_step_s,
                                      cfg.trip.speed_kmh / 3.6, departures, r.fault_max,
                                      r.hal_m, r.max_labels, limit)
    seconds = time.perf_counter() - t0
    start = utc_instant(cfg.trip.departure_utc)
    rows = [{"departure_utc": str(start + np.timedelta64(int(d * 1e9), "ns"))[:19] + "Z",
             "offset_s": float(d), **{k: v for k, v in route.summary().items()
                                      if k in SWEEP_COLUMNS},
             "binding": route.diagnosis.get("binding"), "proven": route.proven_optimal}
            for d, route in zip(departures, routes, strict=True)]
    feasible = [row for row in rows if row["feasible"]]
    best = min(feasible, key=lambda row: row["cost"]) if feasible else None
    sweep = {"rows": rows, "best": best, "seconds": round(seconds, 3),
             "seconds_per_departure": round(seconds / len(rows), 4)}
    (ctx.out_dir / "sweep.json").write_text(json.dumps(json_safe(sweep), indent=1))
    with open(ctx.out_dir / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=SWEEP_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(json_safe(rows))
    return sweep


def load_route(d: Path) -> dict:
    """route.json of folder ``d``."""
    return json.loads((d / "route.json").read_text())


def describe(s: dict) -> str:
    """The summary line."""
    head = (f"optimum {s['distance_m']:.0f} m, cost {s['cost']:.3g} m², " if s["feasible"]
            else "no feasible path (see diagnosis), ")
    line = (head + f"{s['labels']:,} labels; {s['candidates_feasible']}/{s['candidates']} "
                   f"candidates feasible, shortest {s['shortest_distance_m']:.0f} m")
    if not s["feasible"]:
        line += (f"; smallest fault ratio meeting the HAL {_num(s.get('min_fault_max'), '.3f')}"
                 f", smallest max HPL meeting fault_max {_num(s.get('min_hal_m'), '.1f')} m")
    if s.get("departures", 1) > 1:
        line += (f"; {s['departures_feasible']}/{s['departures']} departures feasible "
                 f"({s['sweep_seconds']:.1f} s)")
    return line


def _num(x, fmt: str) -> str:
    return "— (none)" if x is None else format(x, fmt)


STEP = Step("route", ("city", "nodes", "integrity"), ("route", "trip", "gnss.epoch_step_s"),
            step_sources(__name__, "route", "trip"), build, load_route,
            files=("route.json", "sweep.json", "sweep.csv"),
            preflight=preflight,
            describe=describe)
