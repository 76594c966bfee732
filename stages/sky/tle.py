"""TLE sets of every constellation, propagated by SGP4 (``sgp4`` package) and rotated from
TEME to ECEF by the Greenwich mean sidereal time.

The satellite id comes from the name line ("GPS G05 (…)", "E11", "… (PRN 05)" for GPS) or, for
a full-catalogue file whose names carry none, from a catalogue-number map in the format of
RTKLIB's ``TLE_GNSS_SATNO.txt`` (id, catalogue number, designator, ``# …`` status). Each set
must fall in one of its constellation's orbit classes
(:data:`stages.sky.constellations.CONSTELLATIONS`): a GPS mean motion range would drop every
Galileo (1.70 rev/day), BeiDou MEO (1.86), GLONASS (2.13) and IGSO/GEO (1.0) satellite.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.sky.constellations import CONSTELLATIONS
from stages.sky.ephemeris import Ephemeris, EphemerisError, counted

TLE_VALID_DAYS = 7.0  # SGP4 on GNSS orbits drifts by a few km per day
_J2000 = np.datetime64("2000-01-01T12:00:00", "ns")


@dataclass
class TleEphemeris(Ephemeris):
    """SGP4 satellites (``sgp4.api.Satrec``), one per id, with their TLE epochs (UTC)."""

    satrecs: list = None
    epochs_utc: np.ndarray = None

    def span_utc(self):
        """The TLE epochs ± the validity assumed for a TLE set (``TLE_VALID_DAYS``)."""
        d = np.timedelta64(int(TLE_VALID_DAYS * 86400), "s")
        return self.epochs_utc.min() - d, self.epochs_utc.max() + d

    def positions_ecef(self, times_utc):
        """(ids, xyz_m [T, S, 3]) by SGP4 (TEME → ECEF)."""
        from sgp4.api import SatrecArray

        t = np.atleast_1d(np.asarray(times_utc, dtype="datetime64[ns]"))
        jd_ns = (t - _J2000).astype(np.int64)
        jd_day = np.floor(jd_ns / 86400e9)
        jd = 2451545.0 + jd_day
        fr = (jd_ns - jd_day * 86400e9) / 86400e9
        err, r_km, _ = SatrecArray(self.satrecs).sgp4(jd, fr)  # TEME [S, T, 3]
        theta = gmst_rad(jd, fr)
        c, s = np.cos(theta), np.sin(theta)
        x, y, z = r_km[..., 0], r_km[..., 1], r_km[..., 2]
        xyz = np.stack([c * x + s * y, -s * x + c * y, z], axis=-1) * 1e3  # R3(θ) TEME → PEF
        age = np.abs((t[None, :] - self.epochs_utc[:, None]).astype("timedelta64[s]")
                     .astype(float)) / 86400.0
        xyz[(err != 0) | (age > TLE_VALID_DAYS)] = np.nan
        return list(self.ids), np.transpose(xyz, (1, 0, 2))


def gmst_rad(jd_ut1: np.ndarray, fr: np.ndarray) -> np.ndarray:
    """Greenwich mean sidereal time (IAU 1982; Vallado, *Fundamentals of Astrodynamics*, eq. 3-47).

    Parameters
    ----------
    jd_ut1, fr : ndarray
        Julian date (UT1) split into whole and fractional parts, days.

    Returns
    -------
    ndarray
        GMST, radians in [0, 2π).
    """
    t = (jd_ut1 - 2451545.0 + fr) / 36525.0
    sec = (67310.54841 + (876600.0 * 3600 + 8640184.812866) * t + 0.093104 * t**2
           - 6.2e-6 * t**3)
    return np.radians((sec % 86400.0) / 240.0)


def tle_checksum_ok(line: str) -> bool:
    """The modulo-10 checksum of a TLE line (digits count their value, '-' counts 1)."""
    s = sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68])
    return len(line) >= 69 and line[68].isdigit() and s % 10 == int(line[68])


_ID_IN_NAME = re.compile(r"\b([GRECJ]\d{2})\b|\bPRN\s*0?(\d{1,2})\b")


def read_satno_map(path: Path) -> dict[str, str]:
    """Catalogue number → satellite id of an RTKLIB ``TLE_GNSS_SATNO.txt``-style file.

    Lines ``G05 35752U 09043A # …``; commented-out lines (``#G04 …``) are retired satellites,
    left out. Raises EphemerisError naming the file where it holds no such line.
    """
    out = {}
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as exc:
        raise EphemerisError(f"{path}: cannot read the catalogue-number map ({exc})") from None
    for line in text.splitlines():
        f = line.split()
        if len(f) >= 2 and re.fullmatch(r"[GRECJ]\d{2}", f[0]) and f[1][:-1].isdigit():
            out[f[1].rstrip("U")] = f[0]
    if not out:
        raise EphemerisError(f"{path}: no 'ID NORAD designator' line of a GNSS satellite "
                             "(expected RTKLIB's TLE_GNSS_SATNO.txt format)")
    return out


def parse_tle(path: Path, lines: list[str], constellations: tuple[str, ...],
              satno_map: dict[str, str] | None = None) -> TleEphemeris:
    """Two- or three-line sets of the constellations asked for; see the module docstring."""
    from sgp4.api import Satrec

    dropped: dict = {"bad_checksum": [], "no_prn": [], "non_physical": []}
    skipped_systems: dict = {}
    ids, sats, epochs = [], [], []
    name = None
    for i, line in enumerate(lines):
        if not line.startswith("1 ") or i + 1 >= len(lines) or not lines[i + 1].startswith("2 "):
            if line.strip() and not line.startswith("2 "):
                name = line[2:] if line.startswith("0 ") else line
            continue
        l1, l2 = line.rstrip(), lines[i + 1].rstrip()
        set_name, name = name, None  # a name line belongs to the one set that follows it
        m = _ID_IN_NAME.search(set_name or "")
        sat = (m.group(1) or f"G{int(m.group(2)):02d}") if m else None
        if satno_map is not None:
            sat = satno_map.get(l1[2:7].strip(), sat)
        if sat is None:
            if satno_map is None:
                dropped["no_prn"].append(f"line {i + 1}")
            continue  # with a map, a set it does not name is no GNSS satellite
        if sat[0] not in constellations:
            skipped_systems[sat[0]] = skipped_systems.get(sat[0], 0) + 1
            continue
        if not (tle_checksum_ok(l1) and tle_checksum_ok(l2)):
            dropped["bad_checksum"].append(sat)
            continue
        try:
            rec = Satrec.twoline2rv(l1, l2)
        except (ValueError, IndexError):
            dropped["bad_checksum"].append(sat)
            continue
        rev_day = rec.no_kozai * 1440.0 / (2 * np.pi)
        if not CONSTELLATIONS[sat[0]].physical_tle(rev_day, rec.ecco, np.degrees(rec.inclo)):
            dropped["non_physical"].append(sat)
            continue
        ids.append(sat)
        sats.append(rec)
        epochs.append(_J2000 + np.timedelta64(
            int(round(((rec.jdsatepoch - 2451545.0) + rec.jdsatepochF) * 86400e9)), "ns"))
    if len(set(ids)) != len(ids):  # keep the newest set per satellite
        newest = {}
        for k, p in enumerate(ids):
            if p not in newest or epochs[k] > epochs[newest[p]]:
                newest[p] = k
        keep = sorted(newest.values(), key=lambda k: ids[k])
        dropped["older_duplicates"] = sorted(ids[k] for k in set(range(len(ids))) - set(keep))
    else:
        keep = sorted(range(len(ids)), key=lambda k: ids[k])
    return TleEphemeris(source=str(path), ids=[ids[k] for k in keep], skipped=counted(dropped),
                        dropped=dropped, skipped_systems=skipped_systems,
                        satrecs=[sats[k] for k in keep],
                        epochs_utc=np.array([epochs[k] for k in keep], dtype="datetime64[ns]"))
