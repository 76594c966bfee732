"""Mutation score of the pure-Python science (mutmut, configured in pyproject.toml): per
module, the share of mutants the tests kill, and every survivor by function."""

from __future__ import annotations

import collections
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTMUT = [sys.executable, "-m", "mutmut"]


def run() -> dict:
    subprocess.run([*MUTMUT, "run", "--max-children", "2"], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL)
    listing = subprocess.run([*MUTMUT, "results", "--all", "true"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
    status = collections.defaultdict(collections.Counter)
    survivors = collections.defaultdict(list)
    for line in listing.splitlines():
        m = re.match(r"stages\.(\w+)\.(?:x_)?(.+?)__mutmut_(\d+): (\w+)", line.strip())
        if m:
            module, function, number, state = m.groups()
            status[module][state] += 1
            if state == "survived":
                survivors[module].append(f"{function.replace('ǁ', '.').strip('.x')}#{number}")
    out = {}
    for module, counts in sorted(status.items()):
        total = sum(counts.values())
        killed = counts["killed"] + counts["timeout"]
        out[module] = {"mutants": total, "killed": killed, "score": round(killed / total, 3),
                       "survivors": survivors[module]}
    return {"tool": "mutmut 3.8.1", "modules": out,
            "note": "survivors are listed, not yet each killed or explained as equivalent"}
