"""CPU utilisation of the Numba-heavy stages under the threaded scheduler, with the kernels
compiled ``nogil=True`` (the code as it is) and without (a copy of the sources with the flag
stripped), side by side in one run on the demo."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = r"""
import json, resource, sys, time
from pipeline.config import load_config
from pipeline.runner import Runner
runner = Runner(load_config(sys.argv[1]), sys.argv[2], echo=lambda s: None)
runner.run("nodes"); runner.run("scene"); runner.run("sky")
out = {}
for stage in ("atlas", "lte", "integrity"):
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    runner.run(stage)
    r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    out[stage] = {"seconds": round(t1 - t0, 2), "cpu_utilisation": round(cpu / (t1 - t0), 2)}
print(json.dumps(out))
"""


def _tree(tmp: Path, nogil: bool) -> Path:
    src = tmp / ("nogil" if nogil else "gil")
    for d in ("stages", "pipeline", "data"):
        shutil.copytree(ROOT / d, src / d, ignore=shutil.ignore_patterns("__pycache__"))
    if not nogil:
        for f in (src / "stages").rglob("*.py"):
            f.write_text(f.read_text().replace("nogil=True, ", "").replace(", nogil=True", ""))
    return src


def run() -> dict:
    results: dict = {"cpus": 2}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {name: _tree(Path(tmp), name == "nogil") for name in ("gil", "nogil")}
        for trial in range(2):  # alternate, the second round with warm Numba caches
            for name, src in trees.items():
                out = subprocess.run([sys.executable, "-c", PROBE,
                                      str(src / "data/scenarios/helsinki.toml"),
                                      str(Path(tmp) / f"cache-{name}-{trial}")], cwd=src,
                                     capture_output=True, text=True, check=True)
                results[f"{name}_trial{trial}"] = json.loads(out.stdout.strip().splitlines()[-1])
    return results
