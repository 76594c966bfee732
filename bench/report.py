"""Report time and size on a procedural 20,000-building city (the report's figures and HTML
from synthetic artifacts: footprints, 5,000 road nodes, 4 paths, 61 epochs)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

from stages import report as rep


def _city(n_buildings: int, rng) -> tuple[list, np.ndarray]:
    side = int(np.ceil(np.sqrt(n_buildings)))
    cells = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)
    cells = cells[:n_buildings] * 25.0
    w, h = rng.uniform(8, 20, (2, n_buildings))
    polys = [shapely.Polygon([(x, y), (x + a, y), (x + a, y + b), (x + a / 2, y + b + 3),
                              (x, y + b)]) for (x, y), a, b in zip(cells, w, h, strict=True)]
    nodes = rng.uniform(0, side * 25.0, (5000, 2))
    return polys, nodes


def run() -> dict:
    rng = np.random.default_rng(1)
    polys, nodes = _city(20_000, rng)
    extent = (nodes[:, 0].min() - 50, nodes[:, 0].max() + 50, nodes[:, 1].min() - 50,
              nodes[:, 1].max() + 50)
    hpl = rng.gamma(4, 6, (5000, 61))
    paths = {f"path {k}": nodes[rng.choice(5000, 150)] for k in range(4)}
    profiles = {k: (np.full(149, 11.1), rng.gamma(4, 6, 149), rng.random(149) < 0.2)
                for k in paths}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        rep.plot_map(polys, paths, {k: v[1] for k, v in profiles.items()}, np.zeros((0, 2)),
                     40.0, out / "map.png", extent)
        stats = rep.integrity_statistics(hpl, rng.random(hpl.shape) < 0.3, hpl < 1e9)
        rep.plot_integrity_map(polys, nodes, stats, 40.0, extent, out / "imap.png")
        rep.html_report("bench", ["a line"], [], polys, paths, profiles, np.zeros((0, 2)), [],
                        40.0, {"map": out / "map.png", "integrity": out / "imap.png"},
                        out / "report.html", extent, {"xy": nodes, "labels": [str(i) for i in
                                                                              range(31)],
                                                      "hpl_m": hpl[:, :31].T})
        seconds = time.perf_counter() - t0
        size = (out / "report.html").stat().st_size
    return {"buildings": len(polys), "road_nodes": len(nodes), "report_seconds": round(seconds, 2),
            "report_html_mb": round(size / 1e6, 2), "bytes_per_building": round(size / len(polys))}
