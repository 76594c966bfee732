"""The sky at any points, without a road graph: ``integroute sky --points FILE``.

Points come from a CSV with ``lat,lon`` and optionally ``height_m`` (antenna above the
ground — the terrain where ``area.terrain`` is set; default ``roads.receiver_height_m``).
The city and scene stages are built (or reused) as for a route; the atlas of the points is
computed directly (not cached) and written as ``points_sky.csv`` (per point: LOS,
reflected-only and blocked shares of the sky above the mask, whether it lies inside a building
footprint) and one polar sky plot per point.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from stages import atlas as atlas_mod
from stages.nodes import points_in_footprints
from stages.terrain import TerrainSurface

MAX_PLOTS = 50


class PointsError(ValueError):
    """A points file that cannot be used; the message names the file and the line."""


def read_points(path: Path, default_height_m: float) -> tuple[np.ndarray, list[str]]:
    """(lat, lon, height_m) [P, 3] and a name per point from a CSV; PointsError otherwise."""
    try:
        rows = list(csv.DictReader(path.read_text().splitlines()))
    except (OSError, UnicodeDecodeError) as exc:
        raise PointsError(f"{path}: cannot read the points ({exc})") from None
    if not rows or not {"lat", "lon"} <= set(rows[0]):
        raise PointsError(f"{path}: expected a header with lat,lon[,height_m][,name]")
    out, names = [], []
    for line, row in enumerate(rows, start=2):
        try:
            lat, lon = float(row["lat"]), float(row["lon"])
            h = float(row.get("height_m") or default_height_m)
        except (TypeError, ValueError):
            raise PointsError(f"{path}: line {line}: lat, lon and height_m must be numbers") \
                from None
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and 0 <= h <= 1000):
            raise PointsError(f"{path}: line {line}: {lat}, {lon}, {h} m is out of range")
        out.append((lat, lon, h))
        names.append(row.get("name") or f"point {line - 1}")
    return np.array(out, dtype=float), names


def sky_at_points(runner, points_path: Path, out_dir: Path) -> Path:
    """Write points_sky.csv and the sky plots of the points into ``out_dir``; its path."""
    cfg = runner.cfg
    points, names = read_points(points_path, cfg.roads.receiver_height_m)
    city, scene = runner.artifact("city"), runner.artifact("scene")
    e, n = city.frame.map_en(points[:, 1], points[:, 0])
    enu = np.column_stack([e, n, points[:, 2]])
    mesh = runner.artifact("terrain")
    if mesh is not None:  # heights are above the terrain under each point
        ground = TerrainSurface(mesh.vertices_m, mesh.triangles).height_m(enu[:, :2])
        if not np.isfinite(ground).all():
            first = names[int(np.flatnonzero(~np.isfinite(ground))[0])]
            raise PointsError(f"{points_path}: {first} lies off the terrain of area.terrain")
        enu[:, 2] += ground
    inside = points_in_footprints(enu[:, :2], list(city.buildings.geometry)) >= 0
    a = cfg.atlas
    atlas = atlas_mod.compute(scene.build_bvh(), enu, a.az_step_deg, a.el_step_deg,
                              cfg.gps.el_mask_deg)
    shares = atlas_mod.sky_fractions(atlas)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = out_dir / "points_sky.csv"
    with open(table, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["name", "lat", "lon", "height_m", "inside_building", *shares])
        for k, name in enumerate(names):
            w.writerow([name, *points[k], bool(inside[k]),
                        *(round(float(v[k]), 4) for v in shares.values())])
    for k in range(min(len(names), MAX_PLOTS)):
        atlas_mod.plot_node_sky(atlas, k, out_dir / f"sky_{k + 1:03d}.png",
                                title=f"{names[k]}" + (" (inside a building footprint: its "
                                                       "sky is blocked)" if inside[k] else ""))
    if inside.any():
        print(f"warning: {int(inside.sum())} of {len(names)} points lie inside a building "
              f"footprint (e.g. {names[int(np.flatnonzero(inside)[0])]}): their sky is "
              f"blocked by that building")
    return table
