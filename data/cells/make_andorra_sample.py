"""Regenerate andorra_sample.csv: a SAMPLE layout of 4 LTE base stations (not real sites).

For the Encamp scenario (data/scenarios/andorra.toml) on the shared Andorra extract and its
SRTM3 tile: two ridge sites — the highest DEM post within 1.5 km of the area centre on each
side of the valley (north and south of the centre), a 30 m mast (lte.default_height_m) — and
two rooftop sites, the tallest building of the west and of the east half, antenna 3 m above
the roof at the roof edge nearest the centre, 1 m outside the wall. 46 dBm (40 W), 2.1 GHz.
Heights are above the terrain at the site. Run:  python data/cells/make_andorra_sample.py
"""

import tomllib
from pathlib import Path

import numpy as np
import shapely

from stages.city import build_city
from stages.terrain import read_dem

here = Path(__file__).parent
scenario = tomllib.loads((here.parent / "scenarios" / "andorra.toml").read_text())["area"]
base = here.parent / "scenarios"
city = build_city(base / scenario["source"], bbox_deg=tuple(scenario["bbox"]))
dem = read_dem(base / scenario["terrain"])
rows = []
lat, lon = np.meshgrid(dem.lat_deg, dem.lon_deg, indexing="ij")
e, n = city.frame.map_en(lon, lat)
near = np.hypot(e, n) <= 1500.0
for k, side in enumerate((n > 0, n < 0)):
    i = np.flatnonzero((near & side).ravel())[np.argmax(dem.heights_m[near & side])]
    rows.append(f"sample-{k + 1},{lat.ravel()[i]:.7f},{lon.ravel()[i]:.7f},30.0,46.0,2.1e9")
b = city.buildings
x = b.geometry.representative_point().x.to_numpy()
for k, half in enumerate((x < 0, x >= 0)):
    i = np.flatnonzero(half)[np.argmax(b["height_m"].to_numpy()[half])]
    ring = b.geometry.iloc[i].exterior
    edge = ring.interpolate(ring.project(shapely.Point(0, 0)))
    out = np.array([edge.x, edge.y]) * (1 - 1.0 / np.hypot(edge.x, edge.y))  # 1 m toward centre
    lo, la = city.frame.map_lonlat(out[0], out[1])
    rows.append(f"sample-{k + 3},{la:.7f},{lo:.7f},{b['height_m'].iloc[i] + 3.0:.1f},46.0,2.1e9")
dest = here / "andorra_sample.csv"
dest.write_text("# SAMPLE base-station layout (not real sites): see README.md\n"
                "id,lat,lon,height_m,tx_power_dbm,frequency_hz\n" + "\n".join(rows) + "\n")
print(dest.read_text())
