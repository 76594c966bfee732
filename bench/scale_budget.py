"""The scale guard: the 10k-node procedural city (bench/city_gen.py), city → report, this tree
against an earlier commit side by side — each from its own git worktree, in a fresh cache and
a fresh process per run, in alternating rounds — with every stage's seconds and peak RSS and
the ratios of lte, integrity and the total. Run it whenever stages/lte, stages/mhss or
stages/atlas change (a budget measured on the demo alone once hid a 4.5 × lte slowdown at
scale). Both trees read one scenario: the city written by this tree, the GPS sets of the demo
TLE set, ``[gps]`` (which this tree reads as ``[gnss]``). Needs the project's git history.

This tree also runs the multi-GNSS receiver (GPS + Galileo + BeiDou + GLONASS + QZSS, the
whole demo TLE set) on the same city, in its own cache.

``SCALE_BUDGET_BASELINE`` (default c3c41c4, the commit before issue 34),
``SCALE_BUDGET_NODES`` (10000), ``SCALE_BUDGET_ROUNDS`` (1).
"""

from __future__ import annotations

import os
import statistics
import tempfile
from pathlib import Path

from bench.city_gen import write_city
from bench.common import WARM_UP_NODES, Worktree, pipeline_run, revision

ROOT = Path(__file__).resolve().parents[1]
BASELINE = os.environ.get("SCALE_BUDGET_BASELINE", "c3c41c4")
NODES = int(os.environ.get("SCALE_BUDGET_NODES", "10000"))
ROUNDS = int(os.environ.get("SCALE_BUDGET_ROUNDS", "1"))
MULTI_GNSS = (f'gnss.ephemeris="{ROOT / "data/ephemeris/gnss_tle_20201201.txt"}"',
              'gnss.constellations=["G", "E", "C", "R", "J"]')


def _scenario(folder: Path, nodes: int) -> tuple[str, int]:
    """A procedural city both trees read; (scenario path, buildings)."""
    made = write_city(folder, nodes)
    lines = (ROOT / "data/ephemeris/gnss_tle_20201201.txt").read_text().splitlines()
    gps = [lines[k:k + 3] for k in range(0, len(lines), 3) if lines[k].startswith("GPS ")]
    (folder / "gps.tle").write_text("".join("\n".join(s) + "\n" for s in gps))
    path = Path(made["scenario"])
    text = path.read_text()
    head, _, rest = text.partition("[gnss]\n")
    rest = "\n".join(ln for ln in rest.splitlines() if not ln.startswith("ephemeris"))
    path.write_text(f'{head}[gps]\nephemeris = "gps.tle"\n{rest}\n')
    return str(path), made["buildings"]


def run() -> dict:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        scenario, buildings = _scenario(tmp / "city", NODES)
        warm, _ = _scenario(tmp / "warm", WARM_UP_NODES)
        with Worktree(BASELINE, tmp) as base_tree:
            cases = {"baseline": (base_tree, ()), "this": (ROOT, ()),
                     "this_multi_gnss": (ROOT, MULTI_GNSS)}
            for name, (tree, sets) in cases.items():
                pipeline_run("report", tree, tmp / f"warm-{name}", warm, sets)
            runs = {name: [] for name in cases}
            for r in range(ROUNDS):
                for name, (tree, sets) in cases.items():
                    runs[name].append(pipeline_run("report", tree, tmp / f"cache-{name}-{r}",
                                                   scenario, sets))

    def median(name, stage=None):
        return statistics.median(run["wall_s"] if stage is None else
                                 run["stages"][stage]["seconds"] for run in runs[name])

    stages = list(runs["this"][0]["stages"])
    return {"baseline": BASELINE, "this": revision(), "rounds": ROUNDS, "nodes_target": NODES,
            "buildings": buildings, "runs": runs,
            "median_seconds": {name: {**{s: median(name, s) for s in stages},
                                      "total": median(name)} for name in runs},
            "ratios": {s: round(median("this", s) / median("baseline", s), 3)
                       for s in ("lte", "integrity", "atlas")} |
                      {"total": round(median("this") / median("baseline"), 3)},
            "multi_gnss_over_baseline": {s: round(median("this_multi_gnss", s)
                                                  / median("baseline", s), 3)
                                         for s in ("integrity", "route")} |
                                        {"total": round(median("this_multi_gnss")
                                                        / median("baseline"), 3)},
            "note": "each run city → report in a fresh cache and process; the trees alternate "
                    "within a round; Numba kernels compiled beforehand on a 300-node city"}
