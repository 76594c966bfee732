"""Regenerate gnss_tle_20201201.txt: the GNSS satellites of RTKLIB's TLE set of 2020-12-01.

Source: Debian package ``rtklib`` (2.4.3.b34), files ``/usr/share/rtklib/TLE_20201201txt.txt``
(a full-catalogue CelesTrak/Space-Track TLE set of 2020-12-01) and ``TLE_GNSS_SATNO.txt``
version 1.19 (catalogue number → satellite id, with each satellite's status in 2020-12).
Kept: GPS, GLONASS, Galileo, BeiDou and QZSS satellites whose status is ``OK``; each name line
becomes ``<system> <id> (<catalogue name>)`` so that ``stages.sky`` reads the id from it.
Run:  python data/ephemeris/extract_gnss_tle.py [RTKLIB_SHARE_DIR]
"""

import sys
from pathlib import Path

SYSTEMS = {"G": "GPS", "R": "GLONASS", "E": "GALILEO", "C": "BEIDOU", "J": "QZSS"}
share = Path(sys.argv[1] if len(sys.argv) > 1 else "/usr/share/rtklib")
sat_of = {}
for line in (share / "TLE_GNSS_SATNO.txt").read_text().splitlines():
    f = line.split()
    if (len(f) >= 2 and f[0][:1] in SYSTEMS and f[0][1:].isdigit()
            and line.split("#")[-1].split()[-1:] == ["OK"]):
        sat_of[f[1].rstrip("U")] = f[0]
lines = (share / "TLE_20201201txt.txt").read_text().splitlines()
out = []
for name, l1, l2 in zip(lines, lines[1:], lines[2:], strict=False):
    if l1.startswith("1 ") and l2.startswith("2 ") and l1[2:7].strip() in sat_of:
        sat = sat_of[l1[2:7].strip()]
        out.append((sat, f"{SYSTEMS[sat[0]]} {sat} ({name[2:].strip()})", l1, l2))
out.sort()
dest = Path(__file__).with_name("gnss_tle_20201201.txt")
dest.write_text("".join(f"{n}\n{a}\n{b}\n" for _, n, a, b in out))
counts = {s: sum(o[0][0] == s for o in out) for s in SYSTEMS}
listed = ", ".join(f"{SYSTEMS[s]} {n}" for s, n in counts.items())
print(f"{dest}: {len(out)} satellites ({listed})")
