"""Regenerate gps_tle_20201201.txt: the GPS satellites of RTKLIB's TLE set of 2020-12-01.

Source: Debian package ``rtklib`` (2.4.3.b34), files ``/usr/share/rtklib/TLE_20201201txt.txt``
(a full-catalogue CelesTrak/Space-Track TLE set of 2020-12-01) and ``TLE_GNSS_SATNO.txt``
(catalogue number → PRN). Run:  python data/ephemeris/extract_gps_tle.py [RTKLIB_SHARE_DIR]
"""

import sys
from pathlib import Path

share = Path(sys.argv[1] if len(sys.argv) > 1 else "/usr/share/rtklib")
prn_of = {}
for line in (share / "TLE_GNSS_SATNO.txt").read_text().splitlines():
    f = line.split()
    if len(f) >= 2 and f[0].startswith("G") and f[0][1:].isdigit() and "OK" in line.split("#")[-1]:
        prn_of[f[1].rstrip("U")] = f[0]
lines = (share / "TLE_20201201txt.txt").read_text().splitlines()
out = []
for name, l1, l2 in zip(lines, lines[1:], lines[2:], strict=False):
    if l1.startswith("1 ") and l2.startswith("2 ") and l1[2:7].strip() in prn_of:
        prn = prn_of[l1[2:7].strip()]
        out.append((prn, f"GPS {prn} ({name[2:].strip()})", l1, l2))
out.sort()
dest = Path(__file__).with_name("gps_tle_20201201.txt")
dest.write_text("".join(f"{n}\n{a}\n{b}\n" for _, n, a, b in out))
print(f"{dest}: {len(out)} GPS satellites")
