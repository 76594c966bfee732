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


# Mutations that cannot change a result, recognised from mutmut's diff: (pattern on the removed
# and added line pair, why it is equivalent)
EQUIVALENT = [
    (re.compile(r"dtype=float\)?.*\n\+.*(dtype=None|asarray\([^,()]*, \))"),
     "np.asarray's dtype=float dropped: the inputs are numbers and every use promotes to float"),
    (re.compile(r"errstate\("), "np.errstate's settings only silence warnings"),
    (re.compile(r"strict=True\).*\n\+.*strict=False"), "zip's strict: the lengths are equal"),
    (re.compile(r"/ 1e9\n\+.*/ 1000000001\.0"),
     "the unit constant moved by one part in 10^9: below any tolerance of the science"),
    (re.compile(r"\+ 0j\)\n\+.*- 0j\)"),
     "the sign of a zero imaginary part: the lossy permittivity's own imaginary part sets the "
     "square root's branch"),
]


def _equivalent(name: str) -> str | None:
    """Why the surviving mutant ``name`` is equivalent, when its diff shows it; else None."""
    diff = subprocess.run([*MUTMUT, "show", name], cwd=ROOT, capture_output=True,
                          text=True).stdout
    changed = "\n".join(ln for ln in diff.splitlines() if ln[:2] in ("- ", "+ "))
    return next((why for pattern, why in EQUIVALENT if pattern.search(changed)), None)


def run() -> dict:
    subprocess.run([*MUTMUT, "run", "--max-children", "2"], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL)
    listing = subprocess.run([*MUTMUT, "results", "--all", "true"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
    status = collections.defaultdict(collections.Counter)
    survivors = collections.defaultdict(list)
    for line in listing.splitlines():
        m = re.match(r"(stages\.(\w+)\.(?:x_)?(.+?)__mutmut_(\d+)): (\w+)", line.strip())
        if m:
            name, module, function, number, state = m.groups()
            status[module][state] += 1
            if state == "survived":
                survivors[module].append((name, function, number))
    out = {}
    for module, counts in sorted(status.items()):
        total = sum(counts.values())
        killed = counts["killed"] + counts["timeout"]
        live, equivalent = [], {}
        for name, function, number in survivors[module]:
            label = f"{function.replace('ǁ', '.').strip('.x')}#{number}"
            why = _equivalent(name)
            if why:
                equivalent[label] = why
            else:
                live.append(label)
        out[module] = {"mutants": total, "killed": killed, "score": round(killed / total, 3),
                       "equivalent": equivalent,
                       "score_without_equivalent": round(killed / max(total - len(equivalent),
                                                                      1), 3),
                       "survivors": live}
    return {"tool": "mutmut 3.8.1", "modules": out,
            "note": "survivors not recognised as equivalent are listed; not yet each killed"}
