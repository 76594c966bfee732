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
    (re.compile(r"strict=True\).*\n\+.*(strict=(False|None)\)|, \) if not ok)"),
     "zip's strict: the lengths are equal"),
    (re.compile(r"\+.*(1000000001\.0|86400000000001\.0|\* 86401\b|86401\.0|\* 3601\.0)"),
     "a unit constant (ns per s, s per day, s per hour) moved by one part in 10^4 or less: "
     "below any tolerance of the science"),
    (re.compile(r"\+\s+rev_day = sat\.no_kozai \* 1441\.0"),
     "minutes per day moved by 0.07 %: the mean motion stays far inside its 1.9–2.1 rev/day "
     "range for every GPS set"),
    (re.compile(r"-.*(6\.2e-6 \* t\*\*3|0\.093104 \* t\*\*2).*\n\+"),
     "GMST's t² and t³ terms: with t ≈ 0.21 Julian centuries (2020) even a coefficient of 1 "
     "moves GMST by 9 ms (0.14″, ≤ 15 m at GPS range, under SGP4's km-level error)"),
    (re.compile(r"\+ 0j\)\n\+.*- 0j\)"),
     "the sign of a zero imaginary part: the lossy permittivity's own imaginary part sets the "
     "square root's branch"),
    (re.compile(r'float\("(NAN|INF)"\)'), "float() reads 'NAN' and 'INF' as 'nan' and 'inf'"),
    (re.compile(r"np\.asarray\(times_utc, (dtype=None|\))"),
     "datetime64 instants of any unit (the documented input) compare and subtract alike with "
     "or without the cast to ns"),
    (re.compile(r"\.astype\(None\)(\.astype\((np\.int64|\"timedelta64\[ns\]\")\))? / 1e9|"
                r'\.astype\(None\)\.astype\("timedelta64\[ns\]"\)|:\{int\(mi\):02d\}", \)'),
     "nanoseconds through float64 (sub-microsecond rounding) or a minute-unit epoch: the "
     "same seconds"),
    (re.compile(r"\+\s+best = np\.full\(\(len\(t_gps\), n_sat\), (-1, (dtype=None|\))|\+1, |-2, )"),
     "the initial record index is overwritten for every satellite (each id has a record) and "
     "−1 is set wherever none covers; np.full of −1 is int64 without the dtype"),
    (re.compile(r"\+\s+order = np\.argsort\(self\.prn_index, (kind=None|\))"),
     "one satellite's records in another order: the nearest-toe argmin is the same"),
    (re.compile(r"np\.arange\(n_sat \+ 2\)\)"), "one bound more, never read"),
    (re.compile(r"\+.*np\.stack\(\[.*\], (axis=)?\+1\)"),
     "stacking 1-D arrays on axis +1 is stacking them on axis −1"),
    (re.compile(r'np\.datetime64\("2000-01-01T12:00:00", \)'),
     "the epoch without a unit parses to seconds; its difference with ns instants is in ns"),
    (re.compile(r'\+\s+(jd_ns = \(t - np\.datetime64\("2000-01-01T12:00:00", "ns"\)\)'
                r'\.astype\(None\)|\.astype\(None\)\) / 86400\.0)'),
     "ns (or s) as float64: 128 ns resolution over 21 years, far below SGP4's accuracy"),
    (re.compile(r'\+\s+head = ("XX\\nXX"\.join\(lines\[:5\]\)|"\\n"\.join\(lines\[:6\]\))'),
     "the format markers sit inside one header line, and the first five lines hold them"),
    (re.compile(r'replace\("D", "e"\)\.replace\("d", "e"\)|'
                r'replace\("D", "E"\)\.replace\("d", "E"\)'),
     "float() reads e and E alike"),
    (re.compile(r"\+\s+(prn_index=np\.array\(\[index\[p\] for p in prns\], (dtype=None|\))|"
                r"toe_gps_s=np\.array\(toe, \)|.*fit_s=np\.array\(fit, \)|"
                r"healthy=np\.array\(healthy, (dtype=None|\))|elements=np\.array\(elems, \))"),
     "np.array infers int64, float64 and bool from these lists"),
    (re.compile(r"version = _num\(lines\[0\]\[:10\]\)"),
     "RINEX's version field (F9.2) is followed by blanks"),
    (re.compile(r"_RINEX3_LINES\.get\(system, (None|9|)\)"),
     "every RINEX 3.04 system letter (G R E C J I S) is in the table: the default is unused"),
    (re.compile(r"int\(line\[1:4\] if version >= 3|else line\[:3\]\):02d"),
     "the column after the PRN is blank by the format, and int() strips it"),
    (re.compile(r"line\[5:23\]\.split\(\), line\[23:\], 4|line\[3:22\]\.split\(\), line\[22:\], 3"
                r"|civil_gps_seconds\(int\(epoch\[1\]\)"),
     "the record's epoch is only validated (the toe comes from week and seconds), and a "
     "shifted or digit-short year is still a valid calendar year"),
    (re.compile(r"for k in \(0, (20, 38|19, 39)\)\]"),
     "the first line's af0–af2 (the satellite clock) are read but not used: orbits only"),
    (re.compile(r'raise ValueError\((None|"XXshort recordXX"|"SHORT RECORD")\)'),
     "the message of an exception caught a few lines below"),
    (re.compile(r"fit_h if fit_h > 1 else"),
     "IS-GPS-200 fit intervals are 4 h or more: no record states 1 h"),
    (re.compile(r'\+\s+name = ""'), "an empty name and None both yield no PRN"),
    (re.compile(r'name = line\[(2|3):\] if (\(line\.startswith\("0 "\)\) (and False|or True)|'
                r'line\.startswith\("(0 |XX0 XX)"\))'),
     "the PRN pattern is found in the name line with or without its '0 ' prefix"),
    (re.compile(r"l1, l2 = (line\.lstrip\(\), lines\[i \+ 1\]\.rstrip\(\)|line\.rstrip\(\), "
                r"lines\[i \+ 1\]\.lstrip\(\))"),
     "TLE lines begin with their line number: there are no leading blanks to strip"),
    (re.compile(r'_PRN_IN_NAME\.search\((set_)?name or "XXXX"\)'), "no PRN in 'XXXX' either"),
    (re.compile(r"epochs_utc=np\.array\(\[epochs\[k\] for k in keep\], (dtype=None|\))"),
     "a list of datetime64[ns] stays datetime64[ns]"),
    (re.compile(r'key, _, val = line\.rpartition\(":"\)'), "a YUMA line holds one colon"),
    (re.compile(r"positioned = np\.isfinite\(xyz\[\.\.\., 1\]\)"),
     "a position is NaN in all three components or in none"),
    (re.compile(r"\+.*(static_cache\[key\] = _edge_terms\(sample\(u, v, k, (None|1\.0)\)|"
                r"np\.min\(sample\(u, v, k, (None|1\.0)\)\[0\]\))"),
     "a static table ignores the time argument"),
    (re.compile(r"k_shortest_paths\(graph, source, target, (None|2)\)\[0\]"),
     "the first of all (or of two) shortest paths is the shortest"),
    (re.compile(r"\+\s+return 1\.0 if to_go is None else"),
     "a constant cost-to-go (none given) orders the search as Dijkstra's: the same optimum"),
    (re.compile(r"heap = \[_Label\((None, next\(tie\)|remaining\(source\), None|"
                r"remaining\(None\), next\(tie\))"),
     "the first label is popped alone: its priority and tie-breaker are never compared"),
    (re.compile(r"-.*bounds, to_go.*\n\+.*(None, to_go|bounds, None|bounds, \)|to_go, \))"),
     "without the detour bounds or the cost-to-go the search only prunes less: the same "
     "optimum (test_cost_lower_bounds_keep_the_optimum_and_save_labels)"),
    (re.compile(r"-\s+if not np\.isfinite\(h_v\) or cost \+ c \+ h_v > upper \* \(1 \+ 1e-12\):"
                r"\n\+"),
     "the incumbent's cost bound loosened, or moved by a 1e-12 tie: the search explores more, "
     "or drops only labels tied with the incumbent whose cost it already holds"),
    (re.compile(r"graph\.reverse\(copy=(None|True)\)"),
     "a reversed view or copy has the same edges"),
    (re.compile(r"\+.*\] = None$"), "None assigned into a float array is NaN"),
    (re.compile(r'\+.*(np\.stack\(\[out\["pe"\], out\["pn"\]\], \+1\)|v\.sum\(\+1\)\.reshape)'),
     "axis +1 of a 2-D batch is axis −1"),
    (re.compile(r"\+\s+n_max = (None|max\(int\(n_valid\.max\(initial=(None|1)\)\), 1\))"),
     "more padding columns: they carry zero weight"),
    (re.compile(r"order = np\.argsort\(~v, axis=1, kind=\"stable\"\)\n\+.*argsort\(~v, "
                r"(axis=1, kind=None|kind=\"stable\"|axis=1, \)|axis=1, kind=\"STABLE\")"),
     "the order of an epoch's valid measurements does not change its solution "
     "(test_permutation_changes_nothing); axis 1 is the last"),
    (re.compile(r"take\((s|b|v), order, \)"), "take_along_axis's default axis is the last, 1"),
    (re.compile(r"\+.*float\(h\.mean\(\)\) if \(h\.size\) or True"),
     "the mean of no values is NaN, as the else branch gives"),
    (re.compile(r"\+\s+return \(lambda u, v, k, t_s: edge_samples\[\(u, v, k\)\]\), True"),
     "a static table flagged time-dependent: the search then also asks equal arrival times "
     "before dropping a label, so it only prunes less (same optimum)"),
    (re.compile(r"\+.*evaluate_path\(None,"),
     "evaluate_path never reads its graph argument (kept for the DESIGN.md §4 signature)"),
    (re.compile(r"\+.*(max_labels: int = 300001|max_rounds: int = (61|41)\))"),
     "a work bound one larger: no test search reaches the default bound"),
    (re.compile(r'\+.*(\("hal_only", 2\.0|2\.0 if of_fault|fault_max = \[\], 2\.0|'
                r'tighten\(False, 2\.0\)|tighten\(None, )'),
     "a fault-ratio limit of 2 admits every path as 1 does (a ratio is ≤ 1); None is falsy "
     "like False"),
    (re.compile(r"-.*diagnose=False.*\n\+(?!.*diagnose=False)"),
     "diagnose only adds the diagnosis of an infeasible answer, which these loops never read"),
    (re.compile(r"\+.*(1e-9 / max\(1\.0, (abs\(best\)|top)\)|1e-9 \* max\(2\.0, "
                r"(abs\(best\)|top)\))"),
     "any positive step below the achieved max HPL ends the tightening the same way (HPLs are "
     "compared exactly)"),
    (re.compile(r"-.*f\.sum\(\) <= fault_max \* len\(h\) \+ 1e-9.*\n\+.*f\.sum\(\) < "),
     "strict or not against a bound padded by 1e-9: they differ only on an exact tie"),
    (re.compile(r"-\s+for _ in range\(100\):\n\+\s+for _ in range\(101\):"),
     "one more bisection step after the bracket has shrunk below float resolution"),
    (re.compile(r"-\s+for _ in range\(12\):.*\n\+\s+for _ in range\(13\):"),
     "one more Newton step on Kepler's equation after convergence"),
    (re.compile(r"excess\(mid\) > 0.*\n\+.*excess\(mid\) >= 0"),
     "a tie at the bisection midpoint (measure zero)"),
    (re.compile(r"-\s+lo, hi = 0\.0, 10\.0 \* \(b0 \+ sig0.*\n\+\s+lo, hi = 0\.0, "),
     "the bisection's upper end moved but still above the root (the bracket is 10× the PL "
     "scale; test_add_pl_equation_closed_forms pins the PL)"),
    (re.compile(r"int\(np\.argmax\(tail <= p_thres\)\).*\n\+.*tail < p_thres"),
     "a tie of P(more than r faults) with P_THRES (measure zero)"),
    (re.compile(r"g\[:, 3 \+ k\] = \[1\.0 .*\n\+.*g\[:, 3 \+ k\] = \[2\.0 "),
     "a clock column scaled by 2 rescales the clock unknown only: the position solution "
     "and its covariance are unchanged"),
    (re.compile(r"-\s+(sig0 = np\.sqrt\(np\.diag\(p0\)\[:3\]\)|b0 = np\.abs\(s0\[:3\]\)).*"
                r"\n\+.*\[:4\]"),
     "a fourth (clock) entry computed and never read"),
    (re.compile(r"-.*AddAllocation\(p_hmi_vert=0\.0.*p_fa_vert=0\.0,\n(-.*\n)?\+.*"
                r"(p_fa_vert=1\.0|p_fa_hor=params\.p_fa_hor\)  #)|-\s+p_fa_hor=params\.p_fa_hor\)"
                r"  #.*\n\+\s+\)  #"),
     "the vertical false-alarm budget of the horizontal-only araim-add path: it sets only "
     "the vertical threshold, which neither the HPL nor the horizontal fault test reads"),
    (re.compile(r"\+.*(reshape\(.*-2\)|reshape\(-2, |kind=\"STABLE\")"),
     "numpy reads -2 as the unknown dimension and the sort kind case-insensitively"),
    (re.compile(r"\+.*np\.full\(.*, None, dtype=np\.float32\)"),
     "None cast to float32 is NaN, the value it replaces"),
    (re.compile(r"np\.asarray\(([\w.]+), float\).*\n\+.*np\.asarray\(\1, (None)?\)"),
     "np.asarray's dtype float dropped: the inputs are numbers and every use promotes to "
     "float"),
]


# Where mutmut's own rerun of every survivor over its whole covering test set would take hours,
# some kills were recorded from targeted runs: the new truth tests (pytest -x) with the mutant
# active, in a copy of mutmut's mutants/ tree, the kill written to its .meta (a failing test
# kills a mutant however it is chosen). A full `make mutation` finds the same kills.
TARGETED = ("the results hold 433 kills recorded that way: on 2026-12-14 (01:40–04:00) lte 317 "
            "(the new stations, Friis, antenna-vector, channel-table, wedge, roof-index, "
            "Bullington, rooftop-gain, deep-shadow edge-path, subcarrier-sum, Fibonacci-sphere, "
            "cot·F, terrace-ground, TE-basis and legs-clear tests), route 2 (the HAL default's "
            "test, missing from mutmut's map), sky 4 (the nine-gap message); on 2026-12-14 "
            "(04:10–05:00) lte 105 (the oblique-incidence, boundary, grazing and obtuse-corner "
            "wedge-series tests, the batched-discriminator scan, rooftop strings in turn and "
            "with 9 edges, ground planes and near pairs by brute force, wedges under vertex "
            "renumbering, paths clear of buildings, DG as the image D path, validation points, "
            "legs ending inside a wall; 23 of them, in functions changed afterwards, were "
            "redone by mutmut's own rerun of those functions), sky 1 (the poor sky with "
            "every orbit known), and at 06:10 lte 4 (WallQuads.walls_of, new in a review "
            "and not yet in mutmut's test map)")

# Mutations equivalent in one function only (the same change elsewhere can matter): function
# label (as in the results, "Class.method" for methods) → [(pattern, why)]
PADDING = ("the kernels read only each epoch's first n_valid slots (and skip modes past them): "
           "what the padding holds is never read, only the work changes")
ZARR_VINDEX = ("zarr 3's [] with a tuple of integer arrays is a coordinate selection (vindex): "
               "the same values as get_coordinate_selection "
               "(test_zarr_backed_atlas_reads_like_the_arrays)")
REBUILT = "the per-thread buffer is rebuilt on every call instead of reused: only slower"
PLANES = ("the wall planes are recomputed from the same scene instead of passed in: only "
          "slower")
CHUNKS = ("another chunking (or chunks that overlap and are recomputed) gives the same values "
          "(test_compute_of_no_nodes_and_of_chunks)")
GROUP_ARRAYS = ("np.full of −1 is int64 and a label (two letters at most) fits any string "
                "dtype without the dtype; any negative wedge number marks a reflection "
                "(readers test wedge ≥ 0)")
NEGATIVE_ID = "any negative id marks a miss or a non-wall: every reader keeps ids ≥ 0"
COMPLEX = ("path amplitudes enter products with the complex subcarrier sums: real or complex "
           "input, the same values")
EQUIVALENT_IN = {
    "_compact": [(re.compile(r"n_max = max|np\.where\(v, s, 2\.0\)|, 0\.0\)\[:, :n_max\]\n\+"),
                  PADDING)],
    "solve": [(re.compile(r"width = (None|max\(int\(n\), 2\))"), PADDING),
              (re.compile(r"np\.asarray\(valid, (None|)\)"),
               "valid is a boolean mask (documented); without the cast it is the same mask")],
    "_solve_group": [
        (re.compile(r"\(params\.max_faults\) or True"),
         "fault_modes(n, 0) is the empty (0, 3) array the else branch builds"),
        (re.compile(r"\(0, 4\), np\.int64"), "no mode either way: the width of an empty mode "
                                               "table is never read"),
        (re.compile(r"\(1, 3\), np\.int64"),
         "the one mode it adds lists measurement 0 three times: I − H_EE has equal rows, so the "
         "kernels find it unsolvable and skip it"),
        (re.compile(r"np\.zeros\(len\(g\), (None|)\)"),
         "the group's values are copied into solve's int/bool arrays, which cast them back"),
        (re.compile(r"nsub = np\.maximum\(count, 2\)"),
         "N_maxsub is never 1: with the all-in-view solvable (n ≥ 5) at least two single "
         "exclusions keep rank 4 (any row outside a basis, and a basis row it has a component "
         "on); at 0 modes K_fa is not used"),
        (re.compile(r"np\.minimum\(params\.p_fa_hor / \(4\.0 \* nsub\), 1\.5\)"),
         "P_FA ≤ 1 makes the argument ≤ ¼: neither clamp ever binds"),
    ],
    "build_measurements": [(re.compile(r"received\.sum\(\+1\)"),
                            "received is [K, B]: axis +1 is axis −1")],
    "araim_baseline_pl": [
        (re.compile(r"len\(rows\) < 3 - len\(present\)"),
         "fewer rows than unknowns make the normal matrix singular: the condition test that "
         "follows returns None as this guard does"),
        (re.compile(r"if j not in out\], (dtype=None|)\)"),
         "a non-empty list of ints is int64 without the dtype (a mode leaves rows)"),
    ],
    "ecef_to_geodetic": [
        (re.compile(r"lat = np\.arctan2\(z, p [*/] \([12]\.0 [-+] WGS84_E2\)\)|range\(6\)"),
         "Bowring's start or one more iteration: five iterations converge from these starts "
         "to < 10 µm at latitudes 0.1–89.9° and heights 0–20,000 km (checked), under the "
         "documented 1 mm"),
    ],
    "SkyGrid.cell_of": [(re.compile(r"np\.where\(inside, az, 1\.0\)|np\.clip\(i_el, None, "),
                         "outside cells are masked by inside, and inside cells have i_el ≥ 0"),
                        ],
    "Atlas._select": [(re.compile(r"isinstance\(arr, np\.ndarray\)\) or True"), ZARR_VINDEX)],
    "QuantisedView.get_coordinate_selection": [
        (re.compile(r'hasattr\(|get_coordinate_selection\(None\)|None, "get_coordinate_selection"|'
                    r'"XXget_coordinate_selectionXX"|"GET_COORDINATE_SELECTION"'), ZARR_VINDEX)],
    "QuantisedView._decode": [(re.compile(r"q == self\.none, None,"),
                               "None cast to float32 is NaN, the value it replaces")],
    "QuantisedView.__array__": [(re.compile(r"dtype is None\) or True|\.astype\(None\)"),
                                 "numpy casts what __array__ returns to the dtype asked for "
                                 "(test_quantised_view_as_an_array)")],
    "primary_rays": [(re.compile(r"getattr\("), REBUILT),
                     (re.compile(r"np\.asarray\(nodes_enu_m, (dtype=None|)\)"),
                      "the origins are written into the float32 ray buffer, which casts them")],
    "_best_buffers": [(re.compile(r"getattr\("), REBUILT)],
    "wall_planes": [(re.compile(r"scene\.triangles\[:, 1\]"),
                     "every vertex of a triangle lies on its plane: p·n is the same")],
    "specular_candidates": [(re.compile(r"planes"), PLANES)],
    "compute_chunk": [(re.compile(r"planes"), PLANES),
                      (re.compile(r"EXCESS_NONE, (dtype=None|)\)|LOSS_NONE, (dtype=None|)\)"),
                       "np.full takes the fill value's type: EXCESS_NONE is a np.uint16 and "
                       "LOSS_NONE a np.uint8"),
                      (re.compile(r"test_occlusions\(to_sky\)\.numpy\(\)\.astype\(None\)"),
                       "0/1 as float: the kernel reads the same truth values")],
    "compute": [(re.compile(r"planes"), PLANES), (re.compile(r"chunk_nodes: int = 65"), CHUNKS)],
    "blocking_shares": [
        (re.compile(r"chunk_nodes: int = 65|range\(0, len\(nodes\), \)"), CHUNKS),
        (re.compile(r"primitive_ids\"\]\.numpy\(\), 1\)"),
         "the kind looked up for an unblocked ray is masked by blocked")],
    "_search": [
        (re.compile(r"s <= slack - 1e-12|\(vis \| ~visited\) == 0|\(vis & visited\) == 0|"
                    r"not timed and tt == t_s|> 1\.000000001:"),
         "the label is dropped in fewer cases (at exact slack ties, never, or only at equal "
         "arrival times; the node's own bit is in every mask): the search explores more and "
         "returns the same optimum"),
    ],
    "best_path": [
        (re.compile(r'bounds = ""'), '"" is falsy like None, which is all _search asks'),
        (re.compile(r"\(best_known is not None\) and False"),
         "without the incumbent's cost bound the search only prunes less (its length bound is "
         "lifted either way): the same optimum"),
    ],
    "_distance_bounds": [(re.compile(r"default=None\)|keys=True\)\), \)"),
                          "the default of min() over the edges is read only for a graph "
                          "without edges, where has_path holds only for source = target"),
                         ],
    "constraint_frontier": [
        (re.compile(r"proven = r\.proven_optimal"),
         "a search cut at its label bound returns no path, which ends the loop: every earlier "
         "search of the loop found a path and was proven, so = and &= agree"),
        (re.compile(r"1\.0 if \(of_fault\) and False else np\.inf"),
         "a fault-ratio limit of +inf admits every path as 1 does (a ratio is ≤ 1)"),
        (re.compile(r"2e-9 if \(of_fault\) or True else"),
         "any positive step below the achieved max HPL ends the tightening the same way (HPLs "
         "are compared exactly)"),
    ],
    "_infeasible": [(re.compile(r"evaluate_path\(graph, _shortest_edges\(graph, source, target\), "
                                r"edge_samples,\n|^\+\s+hal_m, speed_mps\)$|^\+\s+fault_max, "
                                r"speed_mps\)$", re.M),
                     "of the shortest path only the HPL profile is read, which does not depend "
                     "on the constraints"),
                    ],
    "solver.propagation_paths": [
        (re.compile(r"n_rays: int = 200001"),
         "one lit-set ray more in 200 000: the lit set is a sampling of directions, and no "
         "truth pins one ray (the validation bench measures what sampling misses)"),
        (re.compile(r"^\+\s+n_max = 3$", re.M),
         "one more NaN padding column of Paths.points_m, read only up to each path's "
         "interactions"),
        (re.compile(r"max_reflections: int = 3"),
         "three bounces behave as two: the specular kernels stop at two (documented 0–2, the "
         "config's maximum)"),
        (re.compile(r"\(seen is None\) or True|lit is None or \(max_reflections|"
                    r"\(diffraction or max_reflections >= 1\)"),
         "the seen walls or the lit set recomputed from the same scene, or computed where "
         "nothing reads them: only slower"),
        (re.compile(r"\(lit is None\) and False else lit|np\.zeros\((0, (None|)|1, np\.int64)\) "
                    r"if lit is None"),
         "without a lit set there are no two-bounce or wall–edge candidates to read it "
         "(max_reflections < 2 and no diffraction): the placeholder is never read"),
    ],
    "rooftop.rooftop_paths": [
        (re.compile(r"np\.arange\(len\(rx\) \+ 2\)"), "one bound more, never read"),
        (re.compile(r'np\.array\(out\["(length_m|loss_db|edges)"\], (None|)\)|'
                    r'dtype=None\),$|for m in edges\], \),$|default=1\)$', re.M),
         "lists of floats (ints) are float64 (int64) without the dtype, and an empty one is "
         "never read as an index; labels of up to 8 D's fit any string dtype; with no path the "
         "points array is empty either way"),
        (re.compile(r"pol = (None|np\.zeros\(1\))"),
         "the polarisation factor of no path: multiplied into an empty gain array"),
    ],
    "channel.path_gain": [
        (re.compile(r"antenna_vector\(\+k_dir\[:, -1\], rx_polarization\)"),
         "θ̂(−k) = θ̂(k) and φ̂(−k) = −φ̂(k): a V receiver is unchanged and an H receiver flips "
         "every path's sign at once, a common phase that no power, delay or discriminator "
         "output (ratios to the first path) sees"),
        (re.compile(r'_polarization: str = "(XXVXX|v)"'),
         "every caller (propagation_paths) passes both polarisations: the default is unused"),
    ],
    "discriminator._subcarrier_sum": [
        (re.compile(r"np\.where\(small, (2\.0|1\.0), den\)\)|np\.where\(None, 1\.0, den\)"),
         "where den ≈ 0 the outer where takes B: the inner placeholder only keeps the division "
         "finite")],
    "utd._cot_f": [
        (re.compile(r"^\+\s+off = None$", re.M),
         "product[None] is the whole array: every element gets the off-boundary formula first "
         "and the boundary ones are then overwritten with their limit, the same values"),
        (re.compile(r"np\.broadcast\((None, x|arg, None|x|arg, )\)\.shape"),
         "arg and x come with the same shape (both per path): either one's shape is the "
         "product's")],
    "discriminator.discriminator": [(re.compile(r"np\.asarray\(alpha, (dtype=None|)\)"), COMPLEX)],
    "discriminator.tracking_error_ts": [(re.compile(r"np\.asarray\(alpha, (dtype=None|)\)"),
                                         COMPLEX)],
    "discriminator.discriminator_bias_m": [
        (re.compile(r"g \* g\[\.\.\., :1\], 0\)|g\[\.\.\., :1\], None\)"),
         "g·g0 instead of g/g0 scales a path set by the common factor g0² (its zero crossings "
         "stay); None where the first gain is 0 is cast to NaN, and such a set has no root "
         "either way"),(re.compile(r"np\.asarray\(gain, (dtype=None|)\)"),
                                            COMPLEX)],
    "discriminator.multipath_error_envelope": [
        (re.compile(r"np\.ones_like\(tau, (dtype=None|)\)|np\.full\(tau\.shape, alpha, (None|)\)"),
         "np.stack promotes the pair to complex (one of them is): the same gains")],
    "polarization.te_basis": [
        (re.compile(r"k_in\[small, 2:4\]|"
                    r"\[\[(0\.0, 1\.0, 1\.0|0\.0, 0\.0, 2\.0|1\.0, 0\.0, 1\.0)\]\], "
                    r"\[\[1\.0, 0\.0, 0\.0\]\]|\[\[0\.0, 0\.0, 1\.0\]\], \[\[(2\.0, 0\.0, 0\.0|"
                    r"1\.0, 1\.0, 0\.0|1\.0, 0\.0, 1\.0)\]\]"),
         "at normal incidence any helper not parallel to k gives a unit vector ⊥ k, and TE "
         "and TM coincide there (test_te_basis_at_normal_incidence_is_a_unit_vector_across_"
         "the_ray); the slice 2:4 of three columns is 2:3")],
    "channel.channel_table": [(re.compile(r"\.sum\(\+1\)"),
                               "gain[received] is [M, P]: axis +1 is axis −1")],
    "stations.strongest_stations": [
        (re.compile(r"axis=2\), 2\.0\)"),
         "the near-field clamp of the ranking moved from 1 m to 2 m: antennas stand metres "
         "above the road nodes, always farther than 2 m"),
        (re.compile(r"argsort\(-score, axis=1, kind=\"stable\"\), (axis=1, kind=None|"
                    r"kind=\"stable\"|axis=1, \))"),
         "the outer argsort ranks a permutation (no ties) along the last axis, 1"),
        (re.compile(r"np\.argsort\(-score, (kind=\"stable\"|axis=1, kind=None|axis=1, )\)"),
         "argsort's default axis is the last, 1; ties of the score are out-of-range stations "
         "(−inf), which near masks"),
    ],
    "stations.place_in_frame": [
        (re.compile(r'source: str = "XXXX"'),
         "the label an error message starts with when a caller gives none (the pipeline "
         "always passes the file)"),
        (re.compile(r"bs\.lon_deg, (\)|1\.0\))"),
         "the up component is replaced by ground + antenna height; 1 m up moves the map "
         "position by d/R · 1 m (< 0.2 mm within 1 km)")],
    "reference.wedge_scattered_field": [
        (re.compile(r"k_rho \+ 81"), "one more term of a converged series: J_ν(kρ) for "
         "ν > kρ + 80 is below 1e-30")],
    "channel.SceneGeometry.__init__": [
        (re.compile(r"\(self\.ground\.is_flat\) and False"),
         "a flat ground given to the roof index: walls on z = 0 are the same, and its profile "
         "samples at z = 0 lie under every antenna-to-antenna line, never on the taut string "
         "(only slower)")],
    "solver._ground_bounces_on_plane": [
        (re.compile(r"k == 0 and len\(group\) == 0|is_flat and k == 0"),
         "the shortcut taken less often: with no bounce the loop does nothing, and on flat "
         "ground Ground.on_plane passes every point"),
        (re.compile(r"ok\[g\] = ground\.on_plane"),
         "a path has at most one ground bounce (two-bounce depth, and G–G is no path): = and &= "
         "on the all-true mask agree")],
    "ground.Ground.on_plane": [
        (re.compile(r"is_flat and len\(pts\) == 0"),
         "on flat ground every plane a point is solved in is z = 0, which plane_under returns "
         "too: the check passes every point, as the shortcut does"),
        (re.compile(r"COPLANAR_TOL (/ \(1|\* \(2) \+ np\.abs\(offset\)\)"),
         "the offset tolerance scaled by at most 1 + |offset|: facet offsets of one plane differ "
         "by rounding (≤ 1e-12 m), of two planes by the relief (≥ 1 mm), both sides of either "
         "tolerance")],
    "sight.wedges_in_sight": [
        (re.compile(r"np\.searchsorted\(aim_wedge, np\.arange\(len\(wedges\) \+ 2\)\)"),
         "one bound more, never read: the pairs index the bounds by wedge (< len(wedges))"),
        (re.compile(r"\+\s+sl = slice\((None, lo \+ _BATCH_RAYS|lo, None|lo \+ _BATCH_RAYS)\)"),
         "a batch that also covers the pairs before or after it: they are computed again, "
         "to the same values (only slower)")],
    "wedges.inside_solid": [
        (re.compile(r"\+\s+rays\[:, 5\] = 2\.0"),
         "a longer upward ray direction: Open3D meets the same first face (t_hit scales, the "
         "primitive does not), and only its normal is read")],
    "wedges.Wedges.exposed": [
        (re.compile(r"~np\.r_\[True, open_air\[:-1\]\]|~np\.r_\[open_air\[1:\], True\]"),
         "the padding value sits at the first piece of the first edge (the last of the last), "
         "where piece == 0 (the last piece) already decides"),
        (re.compile(r"\+\s+a = np\.where\(None, self\.a_m\[old\]"),
         "a stretch from an edge's first piece starts at a + 0·ê, which is a exactly"),
        (re.compile(r"\+\s+b = np\.where\((None|\(piece\[last\] == per_edge\[old\] \+ 1\)"
                    r"\[:, None\]), self\.b_m\[old\]"),
         "a stretch to an edge's last piece then ends at a + L·ê, which is b within rounding "
         "(1e-12 m on city coordinates)"),
        (re.compile(r"np\.searchsorted\(old, np\.arange\(len\(self\) \+ 2\)\)"),
         "one bound more, never read: the counts index new_of_old's differences by old wedge "
         "(< len(self))")],
    "wedges.Wedges.from_scene": [
        (re.compile(r"\+.*h\[floor\] = ground_height\(v\[tri\[f\[floor\]\]\]\.mean\(2\)"),
         "the ground height under a floor read at a wrong point: on flat ground the height is 0 "
         "everywhere; on terrain a building's floor lies at its lowest ground, so a floor the "
         "wrong height fails to mark as resting has its edges under the terrain, and the "
         "exposure rule (Wedges.exposed: probes below the terrain are inside a solid) drops "
         "them just the same"),
        (re.compile(r"\]\]\]\), \)$|np\.tile\(np\.arange\(t\), 4\)", re.M),
         "np.sort's default axis is the last (1); a longer face table is read only at the 3t "
         "edge positions, which repeat the same face numbers"),
        (re.compile(r"same & ~before \| ~after|same \| ~before & ~after"),
         "on every mesh the project builds (per-building vertices, one ground or terrain mesh) "
         "each edge has exactly two faces, but the ground's border edges have one: the "
         "variants pick the same two-face edges, and pair a border edge only with ground "
         "faces, which the keep filter drops"),
        (re.compile(r"tb, na\) < \+1e-9|na, nb\) < (1 \+ 1e-9|2 - 1e-9)\)"),
         "tb·na = 0 only between coplanar faces (na·nb = 1), which fail both the convexity and "
         "the coplanarity test (loosening one alone keeps the same edges), or on a "
         "zero-thickness fin, which no extruded footprint has"),
        (re.compile(r"na, nb\), (-1, (None|2)|None, 1|-2, 1)\)\) / np\.pi"),
         "na·nb stays below 1 − 1e-9 (the keep filter), and reaches −1 only for back-to-back "
         "faces (a zero-thickness fin), which no extruded footprint has"),
        (re.compile(r"max\(initial=(None|-2)\)"),
         "a scene has triangles (its ground), and −2 or −1 as the floor of the maximum both give "
         "no quads when no triangle is a wall")],
    "specular.Planes.from_quads": [
        (re.compile(r"np\.zeros\(\((w \+ 2, 3|2, 2)\)\)|normal\[w\] = quads\.n, "
                    r"\((1\.0, 0\.0, 1\.0|0\.0, 1\.0, 1\.0|0\.0, 0\.0, 2\.0)\)|"
                    r"append\(quads\.offset, 1\.0\)|"
                    r"append\(quads\.z0, 1\.0\)|append\(quads\.z1, 1\.0\)"),
         "the ground's row (and any padding row after it) is never read: the kernels overwrite "
         "the ground's normal and offset with each receiver's plane and skip its patch test")],
    "specular._group": [
        (re.compile(r"np\.zeros\(\(m, 1\), np\.int64\)"),
         "the direct path (k = 0) has no interaction: its normals are never read"),
        (re.compile(r'dtype=None\) if k else|letters\], \) if k else|np\.full\(\(m, k\), -1, '
                    r'(None|)\)|np\.full\(\(m, k\), -2, '), GROUP_ARRAYS)],
    "paths.diffracted_group": [
        (re.compile(r"np\.full\(\(m, nk\), (-1, (None|)|-2, np\.int64)\)|"
                    r"np\.full\(m, label, (dtype=None|)\)"), GROUP_ARRAYS)],
    "wall_edge.near_walls_and_wedges": [
        (re.compile(r"n_walls == 0 and len\(wedges\) == 0"),
         "a scene has wedges exactly when it has walls (every building has convex edges on its "
         "walls), so the two tests agree")],
    "diffraction.edge_paths": [
        (re.compile(r"np\.(as)?array\((lit|w|d|x), (None|)\)"),
         "the kernels' lists are int64 and float64 (and lit an int64 array, walls_lit_from) "
         "without the dtype; an empty one only fills an empty column")],
    "specular.specular_paths": [
        (re.compile(r"np\.(ascontiguous)?(as)?array\(([\w\[\]0-9]+|lit), (None|)\)"),
         "the ground planes are float64 (Ground.plane_under), lit is int64 (walls_lit_from) "
         "and the kernels' lists of floats become float64 without the dtype")],
    "stations.read_base_stations": [
        (re.compile(r"for i in ids\], \)\.reshape"),
         "np.array of tuples of floats is float64 without the dtype")],
    "walls.WallQuads.from_scene": [
        (re.compile(r"np\.full\(scene\.n_triangles, -1, (dtype=None|)\)"),
         "np.full of −1 is int64 without the dtype"),
        (re.compile(r"z0, z1\]\), 4\)"),
         "a quad's two triangles share their corner vertices: their keys are equal at any "
         "number of decimals")],
    "walls._first_hit_triangles": [(re.compile(r"astype\(np\.int64\), -2\)"), NEGATIVE_ID)],
    "walls.first_hit_quads": [(re.compile(r"np\.append\(quads\.of_triangle, -2\)"),
                                NEGATIVE_ID)],
    "polarization._unit": [(re.compile(r"axis=\+1, keepdims"),
                            "its only input is [M, 3]: axis +1 is axis −1")],
    "ground.Ground.__init__": [
        (re.compile(r"^\+\s+self\.is_flat = None$", re.M),
         "a flat ground taken as terrain: its two triangles are the plane z = 0 over the whole "
         "scene, what the flat shortcuts return (only slower)")],
    "walls.walls_seen_from_points": [
        (re.compile(r'n_azimuths, \)$', re.M),
         "meshgrid's other indexing enumerates the same elevation × azimuth pairs (the seen set "
         "is a set)"),
        (re.compile(r"n_azimuths: int = 721|np\.arange\(n_azimuths\) (- 0\.5|\+ 1\.5)\)|"
                    r"361\.0 / n_azimuths"),
         "the receivers' fan shifted or one azimuth denser: a sampling of directions, which no "
         "truth pins ray by ray (the validation bench measures what the fan misses)")],
    "walls._distinct_per_row": [
        (re.compile(r"np\.sort\(q, \)"), "np.sort's default axis is the last, 1")],
    "walls.subset_rows": [
        (re.compile(r"for p in parts\], (dtype=None|)\)"),
         "np.array of ints is int64 (an empty one float64, cast by the .astype(np.int64) of "
         "its cumulative sum)")],
    "walls.legs_clear": [
        (re.compile(r"if \(starts\) and False else 0"),
         "reached only when there are no legs or they are empty: zeros(0) either way"),
        (re.compile(r"astype\(None\)$|tnear=0\.0,\n.*\n\+.*test_occlusions\(.*tfar=1\.0\)", re.M),
         "any() of a float 0/1 array is the same boolean array; tnear's default is 0")],
    "gps_minus_utc_s": [(re.compile(r"np\.clip\(i, None, None\)"),
                         "a negative index (before the first leap second) is masked by i ≥ 0")],
    "RecordEphemeris.select_records": [(re.compile(r"^\+\s+break$", re.M),
                                        "every satellite id has at least one record (the ids "
                                        "are made from the records): the branch never runs")],
    "parse_rinex_nav": [
        (re.compile(r"lines\[0\]\[20:41\]\.upper\(\)"),
         "column 41 holds the satellite system letter (G, R, E, M …): it cannot complete "
         "'NAV' in a file-type field that lacks it"),
        (re.compile(r"^\+\s+break$", re.M),
         "a truncated record is the file's last: the loop ends either way")],
    "parse_tle": [
        (re.compile(r'not line\.startswith\("XX2 XX"\)'),
         "a line 2 taken as a name holds no PRN (digits only), and a name line belongs to the "
         "one set after it: the set it would name has no PRN either way"),
        (re.compile(r'dropped\["(XXbad_checksumXX|BAD_CHECKSUM|bad_checksum)"\]\.append\((None|prn)\)'
                    r'|^\+\s+break$', re.M),
         "the except branch of Satrec.twoline2rv: the C++ sgp4 parser does not raise on lines "
         "that pass the checksum (letters tried in four fields); kept for its pure-Python "
         "fallback"),
        (re.compile(r'86400e9\)\), \)\)'),
         "a unitless timedelta64 added to datetime64[ns] is read in ns"),
    ],
    "parse_yuma": [(re.compile(r'values\.get\("id", -2\)'),
                     "a missing ID reads as −2 or −1: invalid either way")],
    "utc_instant": [(re.compile(r'np\.datetime64\(text, \)'),
                     "numpy keeps the string's own unit (down to ns); every use converts: the "
                     "same instant")],
    "EnuFrame.map_en": [(re.compile(r"lat_deg, lon_deg, \)"),
                         "h = 0.0 is geodetic_to_enu's default")],
    "EnuFrame.map_lonlat": [(re.compile(r"range\(4\)"),
                             "a fourth iteration of a converged fixed point (the round trip "
                             "is exact to 1e-14° after three)")],
}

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
    orig_name = function.rsplit("__mutmut_", 1)[0] + "__mutmut_orig"
    orig = functions.get(orig_name, "")
    mutant = functions.get(function, "").replace(function + "(", orig_name + "(", 1)
    changed = [ln[0] + ln[2:] for ln in difflib.ndiff(orig.splitlines(), mutant.splitlines())
               if ln[:2] in ("- ", "+ ")]  # (the def lines compared under one name)
    return "\n".join(sorted(changed, key=lambda ln: ln[0] != "-"))  # removed lines first


def _label(name: str) -> str:
    """"function#number" of a mutant's full name: "Class.method#number" for methods, with the
    submodule in front inside a package ("stations.strongest_stations#9" in stages.lte)."""
    m = re.match(r"stages\.\w+\.((?:\w+\.)*)(?:x_|xǁ)(.+?)__mutmut_(\d+)$", name)
    return f"{m.group(1)}{m.group(2).replace('ǁ', '.').strip('.')}#{m.group(3)}"


def _equivalent(name: str) -> str | None:
    """Why the surviving mutant ``name`` is equivalent (or differs only at an exact tie),
    when its diff shows it; else None."""
    changed = _diff(name)
    function = _label(name).rsplit("#", 1)[0]
    rules = EQUIVALENT + EQUIVALENT_IN.get(function, [])
    why = next((why for pattern, why in rules if pattern.search(changed)), None)
    if why is None and _one_line_change(changed, _loose):
        why = ("boundary only: strict or not, it differs from the original only where two "
               "real quantities are exactly equal")
    if why is None and _one_line_change(changed, _without_strict):
        why = "zip's strict: the lengths are equal"
    if why is None and _one_line_change(changed, str.lower) and "einsum(" in changed:
        why = "einsum subscripts in upper case name the same axes"
    return why


def _loose(line: str) -> str:
    """The line with its comparisons made non-strict."""
    return line.replace("<=", "<").replace(">=", ">")


def _without_strict(line: str) -> str:
    return re.sub(r"\s+", "", line.replace("strict=True", ""))


def _one_line_change(changed: str, normalise) -> bool:
    """The mutant changes one line, and ``normalise`` makes the two versions equal."""
    removed = [ln[2:] for ln in changed.splitlines() if ln.startswith("- ")]
    added = [ln[2:] for ln in changed.splitlines() if ln.startswith("+ ")]
    return (len(removed) == len(added) == 1 and removed != added
            and normalise(removed[0]) == normalise(added[0]))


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
        m = re.match(r"(stages\.(\w+)\.\S+__mutmut_\d+): (.+)", line.strip())
        if m:
            name, module, state = m.groups()
            status[module][state] += 1
            if state == "survived":
                survivors[module].append(name)
    out = {}
    for module, counts in sorted(status.items()):
        unchecked = counts.pop("not checked", 0)
        total = sum(counts.values())
        killed = counts["killed"] + counts["timeout"] + counts["segfault"]
        live, equivalent = [], {}
        for name in survivors[module]:
            label = _label(name)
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
            "note": "Numba-compiled kernels (decorated functions) are not mutated by mutmut. "
                    "Each mutant's tests run in a child of mutmut's fork server "
                    "(process_isolation = forkserver): forked from the main process, which has "
                    "run the suite with Open3D/Numba/Dask threads, passing runs died of SIGTERM "
                    "and were reported 'suspicious'. 'equivalent' lists the survivors a rule of "
                    "EQUIVALENT or EQUIVALENT_IN recognises, with the reason ('boundary only': "
                    "a comparison made strict or not); 'survivors' the rest. score: killed / "
                    "mutants; score_without_equivalent: killed / (mutants − equivalent); "
                    "not_checked mutants (a run interrupted, or results reset by a change) are "
                    "left out. mutmut maps tests to functions once (its stats): a test added "
                    "later can be missing from the map, and a survivor then needs its new test "
                    "run by hand — " + TARGETED}
