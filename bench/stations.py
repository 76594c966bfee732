"""Many base stations: the Helsinki demo with 70 stations in range (seeded random 30 m masts
within 2.5 km of the centre, a project CSV), lte and integrity timed with the default
``lte.max_stations_per_node`` (8), side by side with the demo's own 4 stations; and the same
on the 10k-node procedural city (bench/city_gen.py, its own 4 stations against 70 within
2.5 km of its centre). ``STATIONS_CITY_NODES`` (10000; 0: the demo only).
Results: ``bench/results/stations.json``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from bench.city_gen import write_city
from pipeline.config import load_config
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
N_STATIONS = 70
CITY_NODES = int(os.environ.get("STATIONS_CITY_NODES", "10000"))


def _stations_csv(path: Path, frame) -> Path:
    rng = np.random.default_rng(7)
    r = 2500.0 * np.sqrt(rng.random(N_STATIONS))
    a = rng.uniform(0, 2 * np.pi, N_STATIONS)
    lon, lat = frame.map_lonlat(r * np.sin(a), r * np.cos(a))
    path.write_text("# 70 random SAMPLE sites (bench/stations.py)\n"
                    "id,lat,lon,height_m,tx_power_dbm,frequency_hz\n" + "".join(
                        f"r{i},{la:.7f},{lo:.7f},30.0,46.0,2.1e9\n"
                        for i, (la, lo) in enumerate(zip(lat, lon, strict=True))))
    return path


def _timed(cfg, cache: Path) -> dict:
    runner = Runner(cfg, cache, echo=lambda s: None)
    for up in ("atlas", "sky"):
        runner.run(up)
    lte = runner.run("lte")[-1]
    integ = runner.run("integrity")[-1]
    return {"lte_s": round(lte.seconds, 2), "pairs_traced": lte.summary["pairs_traced"],
            "lte_received": round(lte.summary["received_fraction"], 4),
            "lte_peak_rss_gb": lte.summary["peak_rss_gb"],
            "integrity_s": round(integ.seconds, 2),
            "integrity_node_epochs_per_s": integ.summary["node_epochs_per_s"],
            "median_n_lte": integ.summary["median_n_lte"],
            "integrity_peak_rss_gb": integ.summary["peak_rss_gb"]}


def _own_and_many(scenario: Path, tmp: Path) -> tuple[dict, dict]:
    """The scenario with its own stations, then with :data:`N_STATIONS` (one cache)."""
    cache = tmp / "cache"
    own = load_config(scenario)
    frame = Runner(own, cache, echo=lambda s: None).artifact("city").frame
    csv = _stations_csv(tmp / "s.csv", frame)
    many = load_config(scenario, [f"lte.base_stations={csv}"])
    return _timed(own, cache), _timed(many, cache)


def run() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        demo, many = _own_and_many(ROOT / "data/scenarios/helsinki.toml", Path(tmp) / "demo")
        out |= {"demo_4_stations": demo, f"{N_STATIONS}_stations_cap_8": many}
        if CITY_NODES:
            made = write_city(Path(tmp) / "city", CITY_NODES)
            own, many = _own_and_many(Path(made["scenario"]), Path(tmp) / "city")
            out |= {"city": {"nodes_target": CITY_NODES, "buildings": made["buildings"]},
                    "city_4_stations": own, f"city_{N_STATIONS}_stations_cap_8": many}
    return out
