"""The demo's lte stage against an earlier release, side by side (issue 10's budget: no slower
than 1.5 × the stage before the issue). Each release runs from its own git worktree with its
own cache (built once, untimed); then the stage alone, `python -m pipeline run lte`, in
alternating rounds, with its wall time as the pipeline reports it and the peak RSS of its
process. Needs the project's git history (a clone, not an export)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bench.common import Worktree, alternating_stage_runs, revision

ROOT = Path(__file__).resolve().parents[1]
BASELINE = os.environ.get("LTE_BUDGET_BASELINE", "6ee3737")  # the last commit before issue 10
ROUNDS = int(os.environ.get("LTE_BUDGET_ROUNDS", "3"))
SCENARIO = "data/scenarios/helsinki.toml"


def run() -> dict:
    rev = revision()
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        with Worktree(BASELINE, tmp) as base_tree:
            out = alternating_stage_runs("lte", {
                "baseline": (base_tree, tmp / "cache-baseline", ()),
                "this": (ROOT, tmp / "cache-this", ())}, ROUNDS, SCENARIO)
    median, seconds = out["median_seconds"], out["seconds"]
    return {"baseline": BASELINE, "this": rev, "rounds": ROUNDS, **out,
            "ratio_of_medians": round(median["this"] / median["baseline"], 3),
            "ratios_per_round": [round(t / b, 3) for b, t in
                                 zip(seconds["baseline"], seconds["this"], strict=True)],
            "budget": 1.5,
            "note": "alternating rounds on one machine; each stage run in a fresh process after "
                    "its lte folder is removed; the numba caches of both trees warm"}
