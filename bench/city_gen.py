"""A procedural city for scale benchmarks: an OSM XML street grid with blocks of buildings.

The grid: k × k intersections 100 m apart (residential streets, two-way), so the drivable
length is 2 k (k − 1) × 100 m and the road nodes at 11.1 m spacing number 17 k² − 16 k. Each
block keeps an 8 m setback from the street centrelines and is cut into 3 × 3 lots; a lot holds
a building with probability 0.8, a rectangle covering 60–95 % of the lot's width and depth,
its height log-normal with median 12 m and σ_ln 0.6, clipped to 3–150 m (tagged ``height``):
a plausible spread of mid-rise city blocks, not calibrated on any city. Four base stations
(30 m masts) stand 600 m from the centre on the diagonals. Everything is seeded.

Usage: ``python -m bench.city_gen NODES OUT_DIR`` writes ``city.osm``, ``cells.csv`` and
``scenario.toml`` (TLE ephemeris of data/ephemeris, the demo's departure).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BLOCK_M = 100.0
SETBACK_M = 8.0
LAT0, LON0 = 45.0, 7.0
M_PER_DEG_LAT = 111320.0


def side_for_nodes(nodes: int) -> int:
    """The smallest intersections per side k giving at least ``nodes`` road nodes at the default
    11.1 m spacing: each 100 m street segment holds 8 nodes between its intersections, so
    N = 8 · 2k(k − 1) + k² = 17k² − 16k."""
    return max(2, int(np.ceil((16 + np.sqrt(256 + 68 * nodes)) / 34)))


def _latlon(e_m, n_m):
    return LAT0 + n_m / M_PER_DEG_LAT, LON0 + e_m / (M_PER_DEG_LAT * np.cos(np.radians(LAT0)))


def write_city(out_dir: Path, nodes: int, seed: int = 0) -> dict:
    """Write the city of about ``nodes`` road nodes into ``out_dir``; returns its counts and
    the scenario path."""
    rng = np.random.default_rng(seed)
    k = side_for_nodes(nodes)
    half = (k - 1) * BLOCK_M / 2
    xs = np.arange(k) * BLOCK_M - half
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="integroute '
             'bench.city_gen">']
    node_id = 0

    def node(e, n):
        nonlocal node_id
        node_id += 1
        lat, lon = _latlon(e, n)
        lines.append(f'<node id="{node_id}" lat="{lat:.8f}" lon="{lon:.8f}" version="1"/>')
        return node_id

    grid = [[node(x, y) for x in xs] for y in xs]
    way_id = 0

    def way(refs, tags):
        nonlocal way_id
        way_id += 1
        body = "".join(f'<nd ref="{r}"/>' for r in refs)
        tag = "".join(f'<tag k="{a}" v="{b}"/>' for a, b in tags.items())
        lines.append(f'<way id="{way_id}" version="1">{body}{tag}</way>')

    street = {"highway": "residential"}
    for i in range(k):
        way(grid[i], street)  # east-west
        way([grid[j][i] for j in range(k)], street)  # north-south
    buildings = 0
    lot = (BLOCK_M - 2 * SETBACK_M) / 3
    for bx in xs[:-1]:
        for by in xs[:-1]:
            for li in range(3):
                for lj in range(3):
                    if rng.random() >= 0.8:
                        continue
                    w, d = lot * rng.uniform(0.6, 0.95, 2)
                    x0 = bx + SETBACK_M + li * lot + rng.uniform(0, lot - w)
                    y0 = by + SETBACK_M + lj * lot + rng.uniform(0, lot - d)
                    ring = [node(x0, y0), node(x0 + w, y0), node(x0 + w, y0 + d),
                            node(x0, y0 + d)]
                    h = float(np.clip(12.0 * np.exp(0.6 * rng.standard_normal()), 3.0, 150.0))
                    way([*ring, ring[0]], {"building": "yes", "height": f"{h:.1f}"})
                    buildings += 1
    lines.append("</osm>")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "city.osm").write_text("\n".join(lines) + "\n")
    sites = [_latlon(sx * 424.0, sy * 424.0) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    (out_dir / "cells.csv").write_text(
        "# SAMPLE base stations of the procedural benchmark city (bench/city_gen.py)\n"
        "id,lat,lon,height_m,tx_power_dbm,frequency_hz\n" + "".join(
            f"gen-{i + 1},{la:.7f},{lo:.7f},30.0,46.0,2.1e9\n" for i, (la, lo) in
            enumerate(sites)))
    row = xs[k // 2]  # the trip: two intersections of the middle street, ~1.4 km apart
    start = _latlon(xs[np.argmin(np.abs(xs + 700.0))], row)
    target = _latlon(xs[np.argmin(np.abs(xs - 700.0))], row)
    scenario = out_dir / "scenario.toml"
    scenario.write_text(f'''# procedural benchmark city, {k} x {k} intersections (bench/city_gen.py)
[scenario]
name = "gen{k}"
[area]
source = "city.osm"
[trip]
departure_utc = "2020-12-01T16:23:00Z"
start = [{start[0]:.7f}, {start[1]:.7f}]
target = [{target[0]:.7f}, {target[1]:.7f}]
[gnss]
ephemeris = "{ROOT / 'data/ephemeris/gnss_tle_20201201.txt'}"
[lte]
base_stations = "cells.csv"
''')
    return {"side": k, "buildings": buildings, "scenario": str(scenario)}


if __name__ == "__main__":
    print(write_city(Path(sys.argv[2]), int(sys.argv[1])))
