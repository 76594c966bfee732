"""The demo's lte stage against an earlier release, side by side (issue 10's budget: no slower
than 1.5 × the stage before the issue). Each release runs from its own git worktree with its
own cache (built once, untimed); then the stage alone, `python -m pipeline run lte`, in
alternating rounds, with its wall time as the pipeline reports it and the peak RSS of its
process. Needs the project's git history (a clone, not an export)."""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = os.environ.get("LTE_BUDGET_BASELINE", "6ee3737")  # the last commit before issue 10
ROUNDS = int(os.environ.get("LTE_BUDGET_ROUNDS", "3"))
SCENARIO = "data/scenarios/helsinki.toml"
_SECONDS = re.compile(r"lte\s+ran\s+([0-9.]+) s")


def _lte_run(tree: Path, cache: Path, fresh: bool) -> tuple[float, float]:
    """One `pipeline run lte` in ``tree`` on ``cache`` (its lte folder removed first when
    ``fresh``): (stage seconds, peak RSS of the process in GB)."""
    if fresh:
        subprocess.run(["rm", "-rf", str(cache / "lte")], check=True)
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", "lte", "--scenario",
                             SCENARIO, "--cache", str(cache)], cwd=tree,
                            env={**os.environ, "PYTHONPATH": str(tree)},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = proc.stdout.read()
    proc.stdout.close()
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage: its peak RSS
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise RuntimeError(f"lte stage failed in {tree}:\n{out[-2000:]}")
    found = _SECONDS.findall(out.replace("\r", "\n"))
    if not found:
        raise RuntimeError(f"no 'lte ran … s' line from {tree}:\n{out[-2000:]}")
    return float(found[-1]), usage.ru_maxrss / 1e6  # KB → GB


def run() -> dict:
    rev = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        base_tree = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(base_tree), BASELINE],
                       cwd=ROOT, check=True, capture_output=True)
        try:
            trees = {"baseline": (base_tree, tmp / "cache-baseline"),
                     "this": (ROOT, tmp / "cache-this")}
            for tree, cache in trees.values():  # upstream stages and a warm-up, not timed
                _lte_run(tree, cache, fresh=False)
            runs = {name: [] for name in trees}
            for _ in range(ROUNDS):
                for name, (tree, cache) in trees.items():
                    runs[name].append(_lte_run(tree, cache, fresh=True))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT,
                           check=False, capture_output=True)
    median = {name: statistics.median(s for s, _ in r) for name, r in runs.items()}
    return {"baseline": BASELINE, "this": rev, "rounds": ROUNDS,
            "seconds": {name: [s for s, _ in r] for name, r in runs.items()},
            "peak_rss_gb": {name: [round(m, 3) for _, m in r] for name, r in runs.items()},
            "median_seconds": median,
            "ratio_of_medians": round(median["this"] / median["baseline"], 3),
            "ratios_per_round": [round(t[0] / b[0], 3)
                                 for b, t in zip(runs["baseline"], runs["this"], strict=True)],
            "budget": 1.5,
            "note": "alternating rounds on one machine; each stage run in a fresh process after "
                    "its lte folder is removed; the numba caches of both trees warm"}
