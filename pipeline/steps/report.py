"""report step: route.json + upstream artifacts → the offline report (HTML, tables, figures)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from pipeline.steps.base import Context, Step, step_sources
from stages import atlas as atlas_mod
from stages import report as report_mod
from stages.trip import NodeProfile

FILES = ("table.md", "table.csv", "paths.geojson", "report.html", "profiles.png", "map.png",
         "sky.png", "run.json")
PACKAGES = ("integroute", "numpy", "scipy", "open3d-cpu", "zarr", "dask", "distributed",
            "osmnx", "networkx", "pyrosm", "shapely", "numba", "sgp4", "plotly")


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in PACKAGES:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _figures(ctx: Context, route: dict, paths: list[dict]) -> tuple[dict, dict]:
    """Per shown path: (spacing, HPL, fault) of its nodes after the start, and node ENU xy;
    writes paths.geojson, profiles.png, map.png and sky.png."""
    cfg, out, rn = ctx.cfg, ctx.out_dir, ctx.upstream("nodes")
    profiles, xy, lonlat = {}, {}, {}
    for p in paths:
        if "profile" in p:
            prof = NodeProfile.from_dict(p["profile"])
            profiles[p["name"]] = (np.diff(prof.dist_m), prof.hpl_m[1:], prof.fault[1:])
            xy[p["name"]] = rn.nodes[["e_m", "n_m"]].to_numpy()[prof.node_id]
            lonlat[p["name"]] = rn.nodes[["lon_deg", "lat_deg"]].to_numpy()[prof.node_id]
    report_mod.paths_geojson(paths, lonlat, out / "paths.geojson")
    report_mod.plot_profiles(profiles, cfg.route.hal_m, out / "profiles.png")
    report_mod.plot_map(list(ctx.upstream("city").buildings.geometry), xy,
                        {k: v[1] for k, v in profiles.items()},
                        ctx.upstream("lte").bs_enu_m[:, :2], cfg.route.hal_m, out / "map.png")
    sky, start = ctx.upstream("sky"), route["start"]["node_id"]
    atlas_mod.plot_node_sky(ctx.upstream("atlas"), start, out / "sky.png",
                            (sky.ids, sky.az_deg, sky.el_deg),
                            f"sky at the start node {start}, {cfg.trip.departure_utc} + "
                            f"{cfg.trip.window_s:.0f} s (tracks: GPS satellites)")
    return profiles, xy


def build(ctx: Context) -> dict:
    """Write the report files from the route stage's paths and profiles (nothing re-run)."""
    cfg, out = ctx.cfg, ctx.out_dir
    route = ctx.upstream("route")
    paths = route["paths"]
    rows = report_mod.table_rows(paths)
    report_mod.write_table(rows, out / "table.md", out / "table.csv")
    profiles, xy = _figures(ctx, route, paths)
    verdict = report_mod.verdict(route["optimal"])
    lines = [f"scenario {cfg.scenario.name}, departure {cfg.trip.departure_utc}, "
             f"{cfg.trip.speed_kmh:g} km/h",
             f"start {route['start']['latlon']} (snapped {route['start']['snap_m']} m), target "
             f"{route['target']['latlon']} (snapped {route['target']['snap_m']} m)",
             f"constraints: fault ratio ≤ {cfg.route.fault_max:g}, HPL ≤ {cfg.route.hal_m:g} m "
             f"at every node, length ≤ {route['constraints']['max_distance_m']:.0f} m", verdict]
    lte = ctx.upstream("lte")
    report_mod.html_report(f"integroute — {cfg.scenario.name}", lines, rows,
                           list(ctx.upstream("city").buildings.geometry), xy, profiles,
                           lte.bs_enu_m[:, :2], lte.bs_ids, cfg.route.hal_m,
                           {"HPL and fault flags along each path (the seed's Fig. 3)":
                            out / "profiles.png", "map": out / "map.png",
                            "sky at the start node": out / "sky.png"}, out / "report.html")
    run = {"scenario": str(cfg.path), "config": {s: cfg.section(s) for s in
                                                 ("scenario", "area", "buildings", "scene",
                                                  "roads", "trip", "gps", "atlas", "lte",
                                                  "integrity", "route")},
           "stages": ctx.history, "versions": _versions()}
    (out / "run.json").write_text(json.dumps(report_mod.json_safe(run), indent=1, default=str))
    return {"paths": len(paths), "feasible": route["optimal"]["feasible"], "verdict": verdict}


def publish(report_dir: Path, route_dir: Path, dest: Path) -> Path:
    """Copy the report's files and the route stage's route.json to ``dest``; returns
    report.html."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        shutil.copy2(report_dir / name, dest / name)
    shutil.copy2(route_dir / "route.json", dest / "route.json")
    return dest / "report.html"


def report_folder(cfg) -> str:
    """``<scenario.name>``, or ``<scenario.name>-<hash>`` for a run with ``--set`` overrides
    (so that it never overwrites the scenario's own published report)."""
    if not cfg.overrides:
        return cfg.scenario.name
    digest = hashlib.sha256("\n".join(sorted(cfg.overrides)).encode()).hexdigest()[:8]
    return f"{cfg.scenario.name}-{digest}"


def present(runner) -> None:
    """After ``demo``: publish to ``reports/<folder>/`` (:func:`report_folder`), print the
    table and the verdict."""
    rep = runner.reports["report"]
    html_path = publish(rep.path, runner.reports["route"].path,
                        Path("reports") / report_folder(runner.cfg))
    print()
    print((rep.path / "table.md").read_text())
    print(rep.summary.get("verdict", ""))
    print(f"report: {html_path.resolve()}")


STEP = Step("report", ("route", "city", "nodes", "integrity", "lte", "sky", "atlas"),
            ("route", "trip", "scenario"), step_sources(__name__, "report"), build,
            lambda d: d, present=present,
            files=FILES,
            describe=lambda s: f"{s['paths']} paths; {s['verdict']}")
