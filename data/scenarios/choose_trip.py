"""Choose a demo trip whose candidate paths really differ (used for helsinki.toml).

Among intersection pairs 1.2–1.6 km apart (straight line), take the one whose k = 4 shortest
paths are the most different: the largest mean pairwise Jaccard distance of their edge sets.
Only the map is used (city and nodes), not any integrity result, so the choice does not favour
the planner. Run:  python data/scenarios/choose_trip.py [SCENARIO]
"""

import itertools
import sys

import numpy as np

from pipeline.config import load_config
from pipeline.runner import Runner
from stages.route import k_shortest_paths

cfg = load_config(sys.argv[1] if len(sys.argv) > 1 else "data/scenarios/helsinki.toml")
runner = Runner(cfg, "cache", echo=lambda s: None)
city, rn = runner.artifact("city"), runner.artifact("nodes")
inter = rn.nodes[rn.nodes["kind"] == "intersection"]
xy, ids = inter[["e_m", "n_m"]].to_numpy(), inter["osm_node"].to_numpy()
best = None
for a, b in itertools.permutations(range(len(ids)), 2):
    if not 1200 <= np.hypot(*(xy[a] - xy[b])) <= 1600:
        continue
    try:
        paths = [set(p) for p in k_shortest_paths(city.graph, ids[a], ids[b], 4)]
    except Exception:  # no path between them
        continue
    if len(paths) < 4:
        continue
    score = np.mean([1 - len(p & q) / len(p | q) for p, q in itertools.combinations(paths, 2)])
    if best is None or score > best[0]:
        best = (score, a, b)
score, a, b = best
for name, i in (("start", a), ("target", b)):
    lon, lat = city.frame.map_lonlat(*xy[i])
    print(f"{name} = [{lat:.6f}, {lon:.6f}]")
print(f"# straight-line {np.hypot(*(xy[a] - xy[b])):.0f} m, mean Jaccard distance {score:.2f}")
