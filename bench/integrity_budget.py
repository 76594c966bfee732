"""The demo's integrity stage before and after the multi-GNSS receiver (issue 34's budget:
the multi-GNSS receiver's stage at most 3 × the GPS-only one), side by side: the commit before
the issue (GPS only) and this tree with the seed's receiver and with GPS + Galileo + BeiDou +
GLONASS + QZSS, each stage run in a fresh process in alternating rounds, with its peak RSS.
Needs the project's git history."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bench.common import Worktree, alternating_stage_runs, revision

ROOT = Path(__file__).resolve().parents[1]
BASELINE = os.environ.get("INTEGRITY_BUDGET_BASELINE", "c3c41c4")  # the last commit before it
ROUNDS = int(os.environ.get("INTEGRITY_BUDGET_ROUNDS", "3"))
SCENARIO = "data/scenarios/helsinki.toml"
MULTI = ('gnss.constellations=["G", "E", "C", "R", "J"]',)


def run() -> dict:
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        with Worktree(BASELINE, tmp) as base_tree:
            out = alternating_stage_runs("integrity", {
                "baseline_gps": (base_tree, tmp / "cache-baseline", ()),
                "this_gps": (ROOT, tmp / "cache-this", ()),
                "this_multi_gnss": (ROOT, tmp / "cache-this", MULTI)}, ROUNDS, SCENARIO)
    median = out["median_seconds"]
    return {"baseline": BASELINE, "this": revision(), "rounds": ROUNDS, **out,
            "multi_gnss_over_baseline_gps": round(median["this_multi_gnss"]
                                                  / median["baseline_gps"], 2),
            "multi_gnss_over_this_gps": round(median["this_multi_gnss"] / median["this_gps"], 2),
            "this_gps_over_baseline_gps": round(median["this_gps"] / median["baseline_gps"], 2),
            "budget": 3.0,
            "note": "alternating rounds on one machine; each stage in a fresh process after its "
                    "integrity folder is removed (this tree's two receivers share one cache: "
                    "each receiver's integrity entry has its own key)"}
