"""YUMA almanacs (GPS): Kepler elements without perturbations, propagated as broadcast
records (IS-GPS-200 Table 20-VI fields; 20.3.3.5.2.1)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from stages.sky.constellations import CONSTELLATIONS
from stages.sky.ephemeris import KeplerEphemeris, kepler_ephemeris
from stages.sky.timescales import WEEK_S

ALMANAC_VALID_DAYS = 7.0
_YUMA_KEYS = {
    "ID": "id", "Health": "health", "Eccentricity": "e", "Time of Applicability": "toa",
    "Orbital Inclination": "i0", "Rate of Right Ascen": "omega_dot", "SQRT(A)": "sqrt_a",
    "Right Ascen at Week": "omega0", "Argument of Perigee": "omega", "Mean Anom": "m0",
    "week": "week",
}
# YUMA weeks are modulo 1024; resolve them into the era that began at the 2019-04-07 rollover.
YUMA_WEEK_ERA = 2048
YUMA_BLOCK = re.compile(r"\*{4,} Week \d+ almanac for PRN-\d+ \*{4,}")


def parse_yuma(path: Path, text: str) -> KeplerEphemeris:
    """Every almanac block of a YUMA file; corrupt and non-physical blocks are counted."""
    rows = []
    dropped: dict = {"corrupt": [], "non_physical": []}
    gps = CONSTELLATIONS["G"]
    for block in YUMA_BLOCK.split(text)[1:]:
        values = {}
        for line in block.strip().splitlines():
            key, _, val = line.partition(":")
            for prefix, name in _YUMA_KEYS.items():
                if key.strip().startswith(prefix):
                    try:
                        values[name] = float(val.split()[0])
                    except (ValueError, IndexError):
                        pass
        valid_id = 0 < values.get("id", -1) < 100
        prn = f"G{int(values['id']):02d}" if valid_id else "PRN ?"
        if not valid_id or set(values) != set(_YUMA_KEYS.values()):
            dropped["corrupt"].append(prn)
            continue
        if not gps.physical_kepler(values["sqrt_a"], values["e"], np.degrees(values["i0"])):
            dropped["non_physical"].append(prn)
            continue
        week = values["week"] if values["week"] >= 1024 else values["week"] + YUMA_WEEK_ERA
        rows.append({"sat": prn, "toe_gps_s": week * WEEK_S + values["toa"],
                     "fit_s": 2 * ALMANAC_VALID_DAYS * 86400.0,
                     "healthy": values["health"] == 0,
                     "elements": [values["sqrt_a"], values["e"], values["i0"],
                                  values["omega0"], values["omega"], values["m0"], 0,
                                  values["omega_dot"], *[0.0] * 7, values["toa"]]})
    return kepler_ephemeris(path, rows, dropped, {}, CONSTELLATIONS)
