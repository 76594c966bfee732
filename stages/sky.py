"""GPS satellite positions from RINEX navigation files, TLE sets and YUMA almanacs.

:func:`load_ephemeris` recognises the format by content. Broadcast (RINEX 2/3 LNAV) and almanac
(YUMA) records are propagated with the IS-GPS-200 Table 20-IV user algorithm, TLEs with SGP4
(``sgp4`` package) and rotated from TEME to ECEF by the Greenwich mean sidereal time. Times are
UTC ``datetime64[ns]`` at the edges and GPS seconds since 1980-01-06 inside.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stages.frames import GM_M3_S2, OMEGA_E_RAD_S, EnuFrame, azel_from_enu

GPS_EPOCH = np.datetime64("1980-01-06T00:00:00", "ns")
WEEK_S = 604800.0
# GPS − UTC in seconds from each UTC date on (IERS Bulletin C; unchanged since 2017-01-01).
LEAP_SECONDS = (
    ("1981-07-01", 1), ("1982-07-01", 2), ("1983-07-01", 3), ("1985-07-01", 4),
    ("1988-01-01", 5), ("1990-01-01", 6), ("1991-01-01", 7), ("1992-07-01", 8),
    ("1993-07-01", 9), ("1994-07-01", 10), ("1996-01-01", 11), ("1997-07-01", 12),
    ("1999-01-01", 13), ("2006-01-01", 14), ("2009-01-01", 15), ("2012-07-01", 16),
    ("2015-07-01", 17), ("2017-01-01", 18),
)
_LEAP_AT = np.array([np.datetime64(d, "ns") for d, _ in LEAP_SECONDS])
_LEAP_S = np.array([s for _, s in LEAP_SECONDS], dtype=float)
DEFAULT_FIT_INTERVAL_H = 4.0  # IS-GPS-200 20.3.4.4: fit interval flag 0 → 4 hours
TLE_VALID_DAYS = 7.0  # SGP4 on GPS orbits drifts by a few km per day
ALMANAC_VALID_DAYS = 7.0


class EphemerisError(ValueError):
    """An ephemeris file or request that cannot be served; names the file or the span."""


# --------------------------------------------------------------------------- time

def gps_minus_utc_s(times_utc) -> np.ndarray:
    """GPS − UTC leap seconds at UTC instants.

    Parameters
    ----------
    times_utc : array_like of datetime64
        UTC instants (from 1980-01-06).

    Returns
    -------
    ndarray of float
        Seconds (18 since 2017).
    """
    t = np.asarray(times_utc, dtype="datetime64[ns]")
    i = np.searchsorted(_LEAP_AT, t, side="right") - 1
    return np.where(i >= 0, _LEAP_S[np.clip(i, 0, None)], 0.0)


def gps_seconds(times_utc) -> np.ndarray:
    """GPS seconds since 1980-01-06 00:00 of UTC instants.

    Parameters
    ----------
    times_utc : array_like of datetime64
        UTC instants.

    Returns
    -------
    ndarray of float
        GPS time, s (leap seconds added).
    """
    t = np.asarray(times_utc, dtype="datetime64[ns]")
    return (t - GPS_EPOCH).astype("timedelta64[ns]").astype(np.int64) / 1e9 + gps_minus_utc_s(t)


def utc_from_gps_seconds(t_gps) -> np.ndarray:
    """UTC instants of GPS times (inverse of :func:`gps_seconds`).

    Parameters
    ----------
    t_gps : array_like
        GPS seconds since 1980-01-06.

    Returns
    -------
    ndarray of datetime64[ns]
    """
    t_gps = np.asarray(t_gps, dtype=float)
    approx = GPS_EPOCH + (t_gps * 1e9).astype("timedelta64[ns]")
    leap = gps_minus_utc_s(approx - np.timedelta64(18, "s"))
    return GPS_EPOCH + ((t_gps - leap) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def civil_gps_seconds(y, mo, d, h, mi, s) -> float:
    """GPS seconds of a calendar date written in GPS time (RINEX, SP3 epochs).

    Parameters
    ----------
    y, mo, d, h, mi : int
        Year, month, day, hour, minute.
    s : float
        Seconds.

    Returns
    -------
    float
        GPS seconds since 1980-01-06 (no leap seconds: the date is already GPS time).
    """
    t = np.datetime64(f"{int(y):04d}-{int(mo):02d}-{int(d):02d}T{int(h):02d}:{int(mi):02d}", "ns")
    return float((t - GPS_EPOCH).astype(np.int64) / 1e9 + float(s))


# --------------------------------------------------------------------------- ephemerides

# Kepler element columns of KeplerEphemeris.elements (IS-GPS-200 Table 20-III names)
KEPLER_FIELDS = ("sqrt_a", "e", "i0", "omega0", "omega", "m0", "delta_n", "omega_dot",
                 "idot", "cuc", "cus", "crc", "crs", "cic", "cis", "toe_sow")


@dataclass
class Ephemeris:
    """Base: per-satellite positions over time. ``ids`` like "G05"; ``skipped`` counts of the
    dropped records by reason; ``dropped`` the same reasons → which records (PRN, or the line
    number where the PRN itself is unreadable)."""

    source: str
    ids: list[str]
    skipped: dict = field(default_factory=dict)
    dropped: dict = field(default_factory=dict)

    def drop_summary(self) -> str:
        """'2 bad_checksum (G05, G12), 1 truncated (line 812)', or '' when nothing was dropped
        (records of other systems are not counted as dropped)."""
        parts = [f"{len(v)} {k} ({', '.join(v[:6])}{', …' if len(v) > 6 else ''})"
                 for k, v in self.dropped.items() if v and k != "other_systems"]
        return ", ".join(parts)

    def positions_ecef(self, times_utc) -> tuple[list[str], np.ndarray]:
        """(ids, xyz_m[T, S, 3]) at UTC instants; NaN where no valid record covers the epoch."""
        raise NotImplementedError

    def span_utc(self) -> tuple[np.datetime64, np.datetime64]:
        """First and last instant any record is valid."""
        raise NotImplementedError

    def check_covers(self, times_utc) -> None:
        """EphemerisError naming the covered span if ``times_utc`` fall outside all records."""
        lo, hi = self.span_utc()
        t = np.asarray(times_utc, dtype="datetime64[ns]")
        if t.min() > hi or t.max() < lo:
            def s(x):
                return str(x)[:19]

            raise EphemerisError(
                f"{self.source}: requested {s(t.min())}..{s(t.max())} UTC is outside the "
                f"ephemeris, which covers {s(lo)}..{s(hi)} UTC")


@dataclass
class KeplerEphemeris(Ephemeris):
    """Broadcast or almanac Kepler records (one row per record).

    ``prn_index`` int[R] indexes ``ids``; ``toe_gps_s`` float[R] (full GPS seconds);
    ``fit_s`` float[R] fit interval length; ``healthy`` bool[R]; ``elements`` float[R, 16]
    in :data:`KEPLER_FIELDS` order (metres, radians, seconds).
    """

    prn_index: np.ndarray = None
    toe_gps_s: np.ndarray = None
    fit_s: np.ndarray = None
    healthy: np.ndarray = None
    elements: np.ndarray = None

    def span_utc(self):
        """First and last instant a healthy record's fit interval covers."""
        ok = self.healthy
        lo = (self.toe_gps_s - self.fit_s / 2)[ok].min()
        hi = (self.toe_gps_s + self.fit_s / 2)[ok].max()
        return utc_from_gps_seconds(lo), utc_from_gps_seconds(hi)

    def select_records(self, t_gps: np.ndarray) -> np.ndarray:
        """Record index [T, S] with the nearest toe inside its fit interval, healthy; −1 if none."""
        n_sat = len(self.ids)
        dt = np.abs(t_gps[:, None] - self.toe_gps_s[None, :])  # [T, R]
        usable = self.healthy[None, :] & (dt <= self.fit_s[None, :] / 2)
        dt = np.where(usable, dt, np.inf)
        best = np.full((len(t_gps), n_sat), -1, dtype=np.int64)
        best_dt = np.full((len(t_gps), n_sat), np.inf)
        # per satellite: argmin over that satellite's records (R is small: ~12 per PRN a day)
        order = np.argsort(self.prn_index, kind="stable")
        bounds = np.searchsorted(self.prn_index[order], np.arange(n_sat + 1))
        for s in range(n_sat):
            rec = order[bounds[s]:bounds[s + 1]]
            if len(rec) == 0:
                continue
            j = np.argmin(dt[:, rec], axis=1)
            best[:, s] = rec[j]
            best_dt[:, s] = dt[np.arange(len(t_gps)), rec[j]]
        best[~np.isfinite(best_dt)] = -1
        return best

    def positions_ecef(self, times_utc):
        """(ids, xyz_m [T, S, 3]) from the record nearest each epoch (NaN: none covers it)."""
        t_gps = gps_seconds(times_utc)
        rec = self.select_records(t_gps)
        xyz = np.full((*rec.shape, 3), np.nan)
        ok = rec >= 0
        t = np.broadcast_to(t_gps[:, None], rec.shape)[ok]
        xyz[ok] = kepler_position_ecef(self.elements[rec[ok]], t - self.toe_gps_s[rec[ok]])
        return list(self.ids), xyz


def kepler_position_ecef(el: np.ndarray, tk_s: np.ndarray) -> np.ndarray:
    """ECEF positions of broadcast Kepler records (IS-GPS-200 Table 20-IV).

    Earth rotation is applied for the ECEF frame at the same instant (no signal transit time).

    Parameters
    ----------
    el : ndarray [K, 16]
        Records in :data:`KEPLER_FIELDS` order (√A, e, i0, Ω0, ω, M0, Δn, Ω̇, IDOT, Cuc, Cus,
        Crc, Crs, Cic, Cis, toe).
    tk_s : ndarray [K]
        Time from each record's toe, s (week crossovers already removed).

    Returns
    -------
    ndarray [K, 3]
        ECEF positions, m.
    """
    (sqrt_a, e, i0, omega0, omega, m0, delta_n, omega_dot, idot,
     cuc, cus, crc, crs, cic, cis, toe_sow) = el.T
    a = sqrt_a**2
    n = np.sqrt(GM_M3_S2 / a**3) + delta_n  # corrected mean motion
    m = m0 + n * tk_s
    ecc = m.copy()
    for _ in range(12):  # Newton on Kepler's equation M = E − e sin E
        ecc = ecc - (ecc - e * np.sin(ecc) - m) / (1.0 - e * np.cos(ecc))
    nu = np.arctan2(np.sqrt(1.0 - e**2) * np.sin(ecc), np.cos(ecc) - e)
    phi = nu + omega  # argument of latitude
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    u = phi + cus * s2 + cuc * c2
    r = a * (1.0 - e * np.cos(ecc)) + crs * s2 + crc * c2
    inc = i0 + idot * tk_s + cis * s2 + cic * c2
    xp, yp = r * np.cos(u), r * np.sin(u)
    big_omega = omega0 + (omega_dot - OMEGA_E_RAD_S) * tk_s - OMEGA_E_RAD_S * toe_sow
    co, so, ci = np.cos(big_omega), np.sin(big_omega), np.cos(inc)
    return np.stack([xp * co - yp * ci * so, xp * so + yp * ci * co, yp * np.sin(inc)], axis=-1)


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
        jd_ns = (t - np.datetime64("2000-01-01T12:00:00", "ns")).astype(np.int64)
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


# --------------------------------------------------------------------------- parsers

def load_ephemeris(path: str | Path) -> Ephemeris:
    """Read a GPS ephemeris: RINEX 2/3 navigation, TLE set or YUMA almanac (by content).

    Corrupt records are skipped and counted in ``Ephemeris.skipped``; non-GPS records of a
    mixed RINEX 3 file too.

    Parameters
    ----------
    path : str or Path
        The ephemeris file.

    Returns
    -------
    Ephemeris
        Broadcast, TLE or almanac records with ``positions_ecef``, ``span_utc`` and
        ``check_covers``.

    Raises
    ------
    EphemerisError
        The file is none of these formats or holds no usable GPS record; the message names it.
    """
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise EphemerisError(f"{path}: cannot read ephemeris file ({exc})") from None
    lines = text.splitlines()
    head = "\n".join(lines[:5])
    if "RINEX VERSION / TYPE" in head:
        eph = _parse_rinex_nav(path, lines)
    elif re.search(r"\*{4,} Week \d+ almanac", head):
        eph = _parse_yuma(path, text)
    elif any(ln.startswith("1 ") and nxt.startswith("2 ")  # a set in the first three lines
             for ln, nxt in itertools.pairwise(lines[:4])):
        eph = _parse_tle(path, lines)
    else:
        raise EphemerisError(f"{path}: not a GPS ephemeris (expected a RINEX 2/3 navigation "
                             "file, a TLE set or a YUMA almanac)")
    if not eph.ids:
        dropped = eph.drop_summary()
        raise EphemerisError(f"{path}: no usable GPS record ("
                             f"{f'skipped: {dropped}' if dropped else 'it holds none'})")
    return eph


# Physical ranges of a GPS orbit (IS-GPS-200 nominal: a ≈ 26,560 km, e ≤ 0.02, i ≈ 55°): a
# record outside them is corrupt even when every field parses.
SQRT_A_RANGE = (5000.0, 5300.0)  # √m
ECCENTRICITY_MAX = 0.1
INCLINATION_RANGE_DEG = (45.0, 65.0)
MEAN_MOTION_RANGE_REV_DAY = (1.9, 2.1)  # TLE: two revolutions per sidereal day


def _physical_orbit(sqrt_a: float, e: float, i0_rad: float) -> bool:
    lo, hi = INCLINATION_RANGE_DEG
    return (SQRT_A_RANGE[0] < sqrt_a < SQRT_A_RANGE[1] and 0.0 <= e < ECCENTRICITY_MAX
            and lo <= np.degrees(i0_rad) <= hi)


def _dropped(skipped_ids: dict) -> tuple[dict, dict]:
    """(counts, ids) of a reason → [record ids] dict."""
    return {k: len(v) for k, v in skipped_ids.items()}, skipped_ids


def _num(s: str) -> float:
    s = s.strip().replace("D", "E").replace("d", "e")
    return float(s) if s else 0.0


def _kepler_from_lists(path, prns, toe, fit, healthy, elems, dropped) -> KeplerEphemeris:
    ids = sorted(set(prns))
    index = {p: i for i, p in enumerate(ids)}
    counts, dropped = _dropped(dropped)
    return KeplerEphemeris(
        source=str(path), ids=ids, skipped=counts, dropped=dropped,
        prn_index=np.array([index[p] for p in prns], dtype=np.int64),
        toe_gps_s=np.array(toe, dtype=float), fit_s=np.array(fit, dtype=float),
        healthy=np.array(healthy, dtype=bool),
        elements=np.array(elems, dtype=float).reshape(-1, 16))


# lines per record by system in RINEX 3 (RINEX 3.04 Table A4 onwards)
_RINEX3_LINES = {"G": 8, "E": 8, "C": 8, "J": 8, "I": 8, "R": 4, "S": 4}


def _parse_rinex_nav(path: Path, lines: list[str]) -> KeplerEphemeris:
    version = _num(lines[0][:9])
    if "NAV" not in lines[0][20:40].upper():  # "N: GPS NAV DATA", "N: GNSS NAV DATA", …
        raise EphemerisError(f"{path}: RINEX file of type {lines[0][20:40].strip()!r}, "
                             "not navigation")
    body = next((i for i, ln in enumerate(lines) if "END OF HEADER" in ln), None)
    if body is None:
        raise EphemerisError(f"{path}: RINEX header has no END OF HEADER line")
    prns, toe, fit, healthy, elems = [], [], [], [], []
    dropped: dict = {"corrupt": [], "truncated": [], "non_physical": [], "other_systems": []}
    i = body + 1
    while i < len(lines):
        line, where = lines[i], f"line {i + 1}"
        if not line.strip():
            i += 1
            continue
        system = line[0] if version >= 3 else "G"
        n_lines = _RINEX3_LINES.get(system, 8)
        rec = lines[i:i + n_lines]
        i += n_lines
        if system != "G":
            dropped["other_systems"].append(where)
            continue
        try:
            prn = f"G{int(line[1:3] if version >= 3 else line[:2]):02d}"
        except ValueError:
            dropped["corrupt"].append(where)
            continue
        if len(rec) < n_lines:
            dropped["truncated"].append(prn)
            continue
        epoch, first, col = ((line[4:23].split(), line[23:], 4) if version >= 3
                             else (line[2:22].split(), line[22:], 3))
        try:
            vals = [_num(first[k:k + 19]) for k in (0, 19, 38)]
            for ln in rec[1:]:
                vals += [_num(ln[col + k:col + k + 19]) for k in (0, 19, 38, 57)]
            if len(vals) < 31:
                raise ValueError("short record")
            # validates the epoch fields (the toe is week + seconds: a 2-digit year may stay)
            civil_gps_seconds(int(epoch[0]), *epoch[1:5], epoch[5])
        except (ValueError, IndexError, TypeError):
            dropped["corrupt"].append(prn)
            continue
        (_af0, _af1, _af2, _iode, crs, dn, m0, cuc, e, cus, sqrt_a, toe_sow, cic, om0, cis,
         i0, crc, om, omdot, idot, _l2, week, _l2p, _acc, health, _tgd, _iodc, _tt,
         fit_h) = vals[:29]
        if not _physical_orbit(sqrt_a, e, i0):
            dropped["non_physical"].append(prn)
            continue
        prns.append(prn)
        toe.append(week * WEEK_S + toe_sow)
        fit.append((fit_h if fit_h > 0 else DEFAULT_FIT_INTERVAL_H) * 3600.0)
        healthy.append(health == 0)
        elems.append([sqrt_a, e, i0, om0, om, m0, dn, omdot, idot, cuc, cus, crc, crs, cic,
                      cis, toe_sow])
    return _kepler_from_lists(path, prns, toe, fit, healthy, elems, dropped)


def _tle_checksum_ok(line: str) -> bool:
    s = sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68])
    return len(line) >= 69 and line[68].isdigit() and s % 10 == int(line[68])


_PRN_IN_NAME = re.compile(r"\bPRN\s*0?(\d{1,2})\b|\b(G\d{2})\b")


def _parse_tle(path: Path, lines: list[str]) -> TleEphemeris:
    """Two- or three-line sets; the PRN comes from the name line ("... (PRN 05)" or "G05")."""
    from sgp4.api import Satrec

    dropped: dict = {"bad_checksum": [], "no_prn": [], "non_physical": []}
    ids, sats, epochs = [], [], []
    name = None
    for i, line in enumerate(lines):
        if not line.startswith("1 ") or i + 1 >= len(lines) or not lines[i + 1].startswith("2 "):
            if line.strip() and not line.startswith("2 "):
                name = line[2:] if line.startswith("0 ") else line
            continue
        l1, l2 = line.rstrip(), lines[i + 1].rstrip()
        set_name, name = name, None  # a name line belongs to the one set that follows it
        m = _PRN_IN_NAME.search(set_name or "")
        if not m:
            dropped["no_prn"].append(f"line {i + 1}")
            continue
        prn = m.group(2) or f"G{int(m.group(1)):02d}"
        if not (_tle_checksum_ok(l1) and _tle_checksum_ok(l2)):
            dropped["bad_checksum"].append(prn)
            continue
        try:
            sat = Satrec.twoline2rv(l1, l2)
        except (ValueError, IndexError):
            dropped["bad_checksum"].append(prn)
            continue
        rev_day = sat.no_kozai * 1440.0 / (2 * np.pi)
        lo, hi = MEAN_MOTION_RANGE_REV_DAY
        if not (lo < rev_day < hi and 0.0 <= sat.ecco < ECCENTRICITY_MAX and
                INCLINATION_RANGE_DEG[0] <= np.degrees(sat.inclo) <= INCLINATION_RANGE_DEG[1]):
            dropped["non_physical"].append(prn)
            continue
        ids.append(prn)
        sats.append(sat)
        epochs.append(np.datetime64("2000-01-01T12:00:00", "ns") + np.timedelta64(
            int(round(((sat.jdsatepoch - 2451545.0) + sat.jdsatepochF) * 86400e9)), "ns"))
    if len(set(ids)) != len(ids):  # keep the newest set per PRN
        newest = {}
        for k, p in enumerate(ids):
            if p not in newest or epochs[k] > epochs[newest[p]]:
                newest[p] = k
        keep = sorted(newest.values(), key=lambda k: ids[k])
        dropped["older_duplicates"] = sorted(ids[k] for k in set(range(len(ids))) - set(keep))
    else:
        keep = sorted(range(len(ids)), key=lambda k: ids[k])
    counts, dropped = _dropped(dropped)
    return TleEphemeris(source=str(path), ids=[ids[k] for k in keep], skipped=counts,
                        dropped=dropped,
                        satrecs=[sats[k] for k in keep],
                        epochs_utc=np.array([epochs[k] for k in keep], dtype="datetime64[ns]"))


_YUMA_KEYS = {
    "ID": "id", "Health": "health", "Eccentricity": "e", "Time of Applicability": "toa",
    "Orbital Inclination": "i0", "Rate of Right Ascen": "omega_dot", "SQRT(A)": "sqrt_a",
    "Right Ascen at Week": "omega0", "Argument of Perigee": "omega", "Mean Anom": "m0",
    "week": "week",
}
# YUMA weeks are modulo 1024; resolve them into the era that began at the 2019-04-07 rollover.
YUMA_WEEK_ERA = 2048


def _parse_yuma(path: Path, text: str) -> KeplerEphemeris:
    prns, toe, fit, healthy, elems = [], [], [], [], []
    dropped: dict = {"corrupt": [], "non_physical": []}
    for block in re.split(r"\*{4,} Week \d+ almanac for PRN-\d+ \*{4,}", text)[1:]:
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
        if not _physical_orbit(values["sqrt_a"], values["e"], values["i0"]):
            dropped["non_physical"].append(prn)
            continue
        week = values["week"] if values["week"] >= 1024 else values["week"] + YUMA_WEEK_ERA
        prns.append(prn)
        toe.append(week * WEEK_S + values["toa"])
        fit.append(2 * ALMANAC_VALID_DAYS * 86400.0)
        healthy.append(values["health"] == 0)
        elems.append([values["sqrt_a"], values["e"], values["i0"], values["omega0"],
                      values["omega"], values["m0"], 0, values["omega_dot"], *[0.0] * 7,
                      values["toa"]])
    return _kepler_from_lists(path, prns, toe, fit, healthy, elems, dropped)


# --------------------------------------------------------------------------- the sky

@dataclass
class Sky:
    """Satellites over the departure window, seen from the area centre.

    ``times_utc`` datetime64[ns][T]; ``ids`` [S]; ``xyz_m`` float64[T, S, 3] (ECEF);
    ``az_deg``, ``el_deg`` float64[T, S]; ``usable`` bool[T, S] (position known, above mask).
    """

    times_utc: np.ndarray
    ids: list[str]
    xyz_m: np.ndarray
    az_deg: np.ndarray
    el_deg: np.ndarray
    usable: np.ndarray

    @property
    def without_orbit(self) -> list[str]:
        """Satellites of the file with no valid orbit at some epoch of the window."""
        gap = ~np.isfinite(self.xyz_m[..., 0]).all(axis=0)
        return [i for i, g in zip(self.ids, gap, strict=True) if g]


MIN_SATELLITES = 4  # unknowns of a GPS-only fix (E, N, U, clock)


def sky_window(eph: Ephemeris, frame: EnuFrame, departure_utc, window_s: float,
               step_s: float, el_mask_deg: float) -> Sky:
    """Positions and az/el of every satellite at ``departure + k·step`` for k·step ≤ window.

    Parameters
    ----------
    eph : Ephemeris
        From :func:`load_ephemeris`.
    frame : EnuFrame
        Local frame whose origin is the viewpoint (the area centre).
    departure_utc : str or datetime64
        First epoch (ISO-8601 UTC).
    window_s, step_s : float
        Window length and epoch step, s.
    el_mask_deg : float
        Elevation mask, degrees.

    Returns
    -------
    Sky
        ``times_utc`` [T], ``ids`` [S], ``xyz_m`` [T, S, 3], ``az_deg``, ``el_deg``, ``usable``
        [T, S] (healthy, positioned and above the mask).

    Raises
    ------
    EphemerisError
        The window falls outside every record's validity (the message names the covered
        span), or at some epoch fewer than 4 satellites are usable while satellites of the file
        lack an orbit then (the message names the epoch and the satellites).
    """
    t0 = utc_instant(departure_utc)
    times = t0 + (np.arange(0.0, window_s + 1e-9, step_s) * 1e9).astype("timedelta64[ns]")
    eph.check_covers(times)
    ids, xyz = eph.positions_ecef(times)
    lo, hi = eph.span_utc()
    if np.isnan(xyz).all():
        raise EphemerisError(f"{eph.source}: no satellite position for {times[0]}..{times[-1]}"
                             f" UTC (records cover {lo}..{hi})")
    positioned = np.isfinite(xyz[..., 0])
    az, el = np.full(positioned.shape, np.nan), np.full(positioned.shape, np.nan)
    az[positioned], el[positioned] = azel_from_enu(frame.ecef_to_enu(xyz[positioned]))
    usable = positioned & (el >= el_mask_deg)
    short = np.flatnonzero((usable.sum(axis=1) < MIN_SATELLITES) & ~positioned.all(axis=1))
    if len(short):
        t = short[0]
        gaps = [i for i, ok in zip(ids, positioned[t], strict=True) if not ok]
        raise EphemerisError(
            f"{eph.source}: at {str(times[t])[:19]} UTC only {int(usable[t].sum())} satellites "
            f"are usable, and {len(gaps)} of the file have no valid orbit then "
            f"({', '.join(gaps[:8])}{', …' if len(gaps) > 8 else ''}); the records cover "
            f"{str(lo)[:19]}..{str(hi)[:19]} UTC as a whole")
    return Sky(times, ids, xyz, az, el, usable)


def utc_instant(value) -> np.datetime64:
    """A UTC instant from an ISO-8601 string ("2020-12-01T16:23:00Z") or a datetime64.

    Raises
    ------
    ValueError
        Not an ISO-8601 date-time; the message quotes it.
    """
    text = str(value).strip()
    if text.endswith("Z"):
        text = text[:-1]
    try:
        t = np.datetime64(text, "ns")
    except ValueError:
        t = None
    if t is None or np.isnat(t) or "T" not in text:
        raise ValueError(f"{value!r} is not an ISO-8601 UTC date-time (e.g. "
                         f"2020-12-01T16:23:00Z)")
    return t


def plot_sky(sky: Sky, path: Path, title: str = "") -> None:  # pragma: no mutate block
    """Polar sky plot of the satellite tracks (north up, azimuth clockwise), PRN-labelled.

    Parameters
    ----------
    sky : Sky
        From :func:`sky_window`.
    path : Path
        PNG to write.
    title : str
        Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(90, 0)
    ax.set_rticks([80, 60, 40, 20, 0])
    for s, prn in enumerate(sky.ids):
        ok = np.isfinite(sky.el_deg[:, s]) & (sky.el_deg[:, s] >= 0)
        if not ok.any():
            continue
        th, r = np.radians(sky.az_deg[ok, s]), sky.el_deg[ok, s]
        ax.plot(th, r, lw=1.5)
        ax.plot(th[-1:], r[-1:], "o", ms=4, color=ax.lines[-1].get_color())
        ax.annotate(prn, (th[-1], r[-1]), fontsize=8, xytext=(3, 3), textcoords="offset points")
    ax.set_rlim(90, 0)
    ax.set_title(title or f"GPS sky {str(sky.times_utc[0])[:19]} UTC", fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
