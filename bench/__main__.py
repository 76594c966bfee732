import importlib
import json
import sys

from bench.common import write

ALL = ["foundation", "sky", "atlas", "lte", "mhss", "route", "araim", "sweep", "nogil",
       "report", "terrain", "distributed", "lte_vs_p1411", "stations", "rooftop",
       "lossy_wedge"]
OPTIONAL = ["mutation", "scale", "lte_budget", "integrity_budget", "scale_budget",
            "same_artifacts", "lte_screen"]  # mutmut (make mutation); scale takes ~40 min; the
# budgets and same_artifacts need the git history (a worktree of an older commit)

names = sys.argv[1:] or ALL
for name in names:
    if name not in ALL + OPTIONAL:
        sys.exit(f"unknown benchmark {name!r} (known: {', '.join(ALL)})")
    result = importlib.import_module(f"bench.{name}").run()
    path = write(name, result)
    print(f"{path}: {json.dumps(result)}")
