"""Mutation score of the pure-Python science (mutmut, configured in pyproject.toml): per
module, the share of mutants the tests kill, and every survivor by function."""

from __future__ import annotations

import ast
import collections
import difflib
import functools
import os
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


@functools.cache
def _functions(path: Path) -> dict[str, str]:
    """Source of every function (methods included) of a mutated module, by name."""
    lines = path.read_text().splitlines()
    return {node.name: "\n".join(lines[node.lineno - 1:node.end_lineno])
            for node in ast.walk(ast.parse("\n".join(lines)))
            if isinstance(node, ast.FunctionDef)}


def _diff(name: str) -> str:
    """The lines a mutant changes ("- " removed, "+ " added), from mutmut's mutated copy of the
    module (what ``mutmut show`` prints, without a process per mutant)."""
    dotted, function = name.rsplit(".", 1)
    path = ROOT / "mutants" / (dotted.replace(".", "/") + ".py")
    functions = _functions(path)
    orig = functions.get(function.rsplit("__mutmut_", 1)[0] + "__mutmut_orig", "")
    mutant = functions.get(function, "")
    return "\n".join(ln[0] + ln[2:] for ln in difflib.ndiff(orig.splitlines(),
                                                            mutant.splitlines())
                     if ln[:2] in ("- ", "+ ") and ln[2:3] == " ")  # the def lines differ by name


def _equivalent(name: str) -> str | None:
    """Why the surviving mutant ``name`` is equivalent, when its diff shows it; else None."""
    changed = _diff(name)
    return next((why for pattern, why in EQUIVALENT if pattern.search(changed)), None)


def run() -> dict:
    env = dict(os.environ, INTEGROUTE_SHARED_DATA=str(ROOT.parent / "shared" / "data"))
    subprocess.run([*MUTMUT, "run", "--max-children", "2"], cwd=ROOT, check=True, env=env,
                   stdout=subprocess.DEVNULL)
    return collect()


def collect() -> dict:
    """Per-module scores from mutmut's saved results (after a whole or an interrupted run:
    mutants not yet checked are counted apart and left out of the score)."""
    listing = subprocess.run([*MUTMUT, "results", "--all", "true"], cwd=ROOT, check=True,
                             capture_output=True, text=True).stdout
    status = collections.defaultdict(collections.Counter)
    survivors = collections.defaultdict(list)
    for line in listing.splitlines():
        m = re.match(r"(stages\.(\w+)\.(?:x_)?(.+?)__mutmut_(\d+)): (.+)", line.strip())
        if m:
            name, module, function, number, state = m.groups()
            status[module][state] += 1
            if state == "survived":
                survivors[module].append((name, function, number))
    out = {}
    for module, counts in sorted(status.items()):
        unchecked = counts.pop("not checked", 0)
        total = sum(counts.values())
        killed = counts["killed"] + counts["timeout"] + counts["segfault"]
        live, equivalent = [], {}
        for name, function, number in survivors[module]:
            label = f"{function.replace('ǁ', '.').strip('.x')}#{number}"
            why = _equivalent(name)
            if why:
                equivalent[label] = why
            else:
                live.append(label)
        # suspicious: mutmut's word for a test run that ended abnormally (a crash, a signal):
        # no verdict; the score counts it as a survivor, score_decided leaves it out
        decided = total - counts["suspicious"]
        out[module] = {"mutants": total, "killed": killed,
                       "score": round(killed / max(total, 1), 3),
                       "score_decided": round(killed / max(decided, 1), 3),
                       "no_tests": counts["no tests"], "suspicious": counts["suspicious"],
                       "not_checked": unchecked, "equivalent": equivalent,
                       "score_without_equivalent":
                           round(killed / max(total - len(equivalent), 1), 3),
                       "survivors": live}
    return {"tool": "mutmut 3.8.1", "modules": out,
            "note": "Numba-compiled kernels (decorated functions) are not mutated by mutmut; "
                    "survivors not recognised as equivalent are listed; not yet each killed"}
