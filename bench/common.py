"""Helpers shared by the benchmarks: timing, machine facts, result files."""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
WARM_UP_NODES = 300  # the untimed city the scale benches run first: Numba compiles there


def best_of(fn, repeat: int = 3) -> float:
    """Fastest wall time of ``repeat`` calls (s): the least-disturbed run on a shared machine."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def timed_stage(stage: str, cache_dir: str, upstream: tuple[str, ...] = ("nodes", "scene"),
                overrides: tuple[str, ...] = ()):
    """(config, runner, report) of one Helsinki stage run after its upstream, so that the
    report's seconds are the stage's own; ``overrides`` as ``--set`` items."""
    from pipeline.config import load_config
    from pipeline.runner import Runner

    cfg = load_config("data/scenarios/helsinki.toml", list(overrides))
    runner = Runner(cfg, cache_dir, echo=lambda s: None)
    for up in upstream:
        runner.run(up)
    return cfg, runner, runner.run(stage)[-1]


def machine() -> dict:
    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                       time.gmtime())}


def write(name: str, result: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps({"benchmark": name, "machine": machine(), **result}, indent=1))
    return path


_RAN = re.compile(r"^(\w+)\s+ran\s+([0-9.]+) s .*?(?:\[peak RSS ([0-9.]+) GB\])?$", re.M)


def pipeline_run(target: str, tree: Path, cache: Path, scenario: str,
                 overrides: tuple[str, ...] = ()) -> dict:
    """One ``python -m pipeline run TARGET`` in the source tree ``tree`` on ``cache``: per stage
    that ran its seconds and peak RSS as the pipeline reports them (``stages``), the wall time
    of the process (``wall_s``) and its own peak RSS (``process_peak_rss_gb``)."""
    sets = [a for o in overrides for a in ("--set", o)]
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", target, "--scenario",
                             scenario, "--cache", str(cache), *sets], cwd=tree,
                            env={**os.environ, "PYTHONPATH": str(tree)},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = proc.stdout.read()
    proc.stdout.close()
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage: its peak RSS
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f"{target} failed in {tree}:\n{out[-2000:]}")
    stages = {m[0]: {"seconds": float(m[1]), "peak_rss_gb": float(m[2]) if m[2] else None}
              for m in _RAN.findall(out.replace("\r", "\n"))}
    return {"stages": stages, "wall_s": round(wall, 1),
            "process_peak_rss_gb": round(usage.ru_maxrss / 1e6, 3)}  # KB → GB


def stage_run(stage: str, tree: Path, cache: Path, fresh: bool, scenario: str,
              overrides: tuple[str, ...] = ()) -> tuple[float, float]:
    """One ``python -m pipeline run STAGE`` (the stage's cache folder removed first when
    ``fresh``): (stage seconds as the pipeline reports them, peak RSS of the process in GB)."""
    if fresh:
        subprocess.run(["rm", "-rf", str(cache / stage)], check=True)
    run = pipeline_run(stage, tree, cache, scenario, overrides)
    if stage not in run["stages"]:
        raise RuntimeError(f"no '{stage} ran … s' line from {tree}")
    return run["stages"][stage]["seconds"], run["process_peak_rss_gb"]


def alternating_stage_runs(stage: str, cases: dict, rounds: int, scenario: str) -> dict:
    """``stage`` of each case (name → (tree, cache, overrides)) run once untimed (its upstream
    and a warm-up), then ``rounds`` times in alternation, each in a fresh process after its
    folder is removed. Returns ``seconds`` and ``peak_rss_gb`` per case (lists over the
    rounds) and ``median_seconds``."""
    for tree, cache, sets in cases.values():
        stage_run(stage, tree, cache, False, scenario, sets)
    runs = {name: [] for name in cases}
    for _ in range(rounds):
        for name, (tree, cache, sets) in cases.items():
            runs[name].append(stage_run(stage, tree, cache, True, scenario, sets))
    return {"seconds": {name: [s for s, _ in r] for name, r in runs.items()},
            "peak_rss_gb": {name: [round(m, 3) for _, m in r] for name, r in runs.items()},
            "median_seconds": {name: statistics.median(s for s, _ in r)
                               for name, r in runs.items()}}


class Worktree:
    """``with Worktree(commit) as path``: a detached git worktree of ``commit`` in a temporary
    folder, removed afterwards (needs the project's git history)."""

    def __init__(self, commit: str, folder: Path):
        self.commit, self.path = commit, folder / f"tree-{commit}"

    def __enter__(self) -> Path:
        root = Path(__file__).resolve().parents[1]
        subprocess.run(["git", "worktree", "add", "--detach", "-f", str(self.path),
                        self.commit], cwd=root, check=True, capture_output=True)
        return self.path

    def __exit__(self, *exc) -> None:
        root = Path(__file__).resolve().parents[1]
        subprocess.run(["git", "worktree", "remove", "--force", str(self.path)], cwd=root,
                       check=False, capture_output=True)


def revision() -> str:
    """``git describe --always --dirty`` of the project."""
    return subprocess.run(["git", "describe", "--always", "--dirty"],
                          cwd=Path(__file__).resolve().parents[1], check=True,
                          capture_output=True, text=True).stdout.strip()
