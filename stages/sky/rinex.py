"""RINEX 2, 3 and 4 navigation files: GPS LNAV, QZSS, Galileo I/NAV and F/NAV, BeiDou D1/D2
and GLONASS FDMA records (RINEX 3.05 Tables A6–A16; RINEX 4.00 Tables A5–A21).

Records of the constellations asked for become :class:`~stages.sky.ephemeris.KeplerEphemeris`
rows and :class:`~stages.sky.glonass.GlonassEphemeris` state vectors; SBAS and NavIC records,
and those of constellations not asked for, are read past and counted by system. Galileo: one
record per satellite and toe, the I/NAV one (the E1-B message an E1 OS receiver decodes); an
F/NAV record is used only where no I/NAV record of its satellite has its toe. A record that
repeats another's satellite and toe is counted and left out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.sky.constellations import CONSTELLATIONS, SKIPPED_SYSTEMS
from stages.sky.ephemeris import (
    EphemerisError,
    counted,
    joined,
    kepler_ephemeris,
    record_columns,
)
from stages.sky.glonass import GlonassEphemeris
from stages.sky.timescales import (
    BDT_WEEK0_GPS_WEEK,
    GPST_MINUS_BDT_S,
    WEEK_S,
    civil_gps_seconds,
    gps_minus_utc_s,
)

KEPLER_LINES = 8  # epoch line + 7 broadcast-orbit lines (G, E, C, J, I)
STATE_LINES = 4  # epoch line + 3 (GLONASS, SBAS; RINEX 3.05 and 4 add a fourth for GLONASS)
# RINEX 4 message types the readers know (others are read past, counted as ``message_type``)
V4_MESSAGES = {"G": ("LNAV",), "J": ("LNAV",), "E": ("INAV", "FNAV"), "C": ("D1", "D2"),
               "R": ("FDMA",)}
GALILEO_INAV_BITS = 0b101  # data sources bit 0 (I/NAV E1-B) or bit 2 (I/NAV E5b-I)
GALILEO_FNAV_BIT = 0b10
GALILEO_E1B_HEALTH_BITS = 0b111  # E1-B data validity (bit 0) and signal health (bits 1-2)
GALILEO_E5A_HEALTH_BITS = 0b111000  # E5a data validity and health (F/NAV)
GLONASS_RADIUS_M = (24.5e6, 26.5e6)  # a = 25,510 km, near-circular (ICD 5.1 §3.1.1)


def _num(s: str) -> float:
    s = s.strip().replace("D", "E").replace("d", "e")
    return float(s) if s else 0.0


def _records(lines: list[str], body: int, version: float, rinex2_system: str):
    """(line number, system letter, record lines, RINEX 4 message type) of each record;
    ``rinex2_system`` the one system of a RINEX 2 file ("G" or "R")."""
    i, n = body, len(lines)
    while i < n:
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        if version >= 4:
            head = line[1:].split() if line.startswith(">") else []
            j = i + 1
            while j < n and not lines[j].startswith(">"):
                j += 1
            block = [ln for ln in lines[i + 1:j] if ln.strip()]
            if head[:1] == ["EPH"] and block:
                yield i + 2, block[0][0], block, head[2] if len(head) > 2 else ""
            elif not head:
                yield i + 1, "?", [line], ""
            i = j
        elif version >= 3:
            j = i + 1
            while j < n and lines[j][:1] == " " and lines[j].strip():
                j += 1
            yield i + 1, line[0], lines[i:j], ""
            i = j
        else:  # RINEX 2: fixed record lengths, the file type gives the system
            size = STATE_LINES if rinex2_system == "R" else KEPLER_LINES
            yield i + 1, rinex2_system, lines[i:i + size], ""
            i += size


def _values(rec: list[str], version: float) -> tuple[list[str], list[float]]:
    """(epoch fields, broadcast values) of a record; ValueError where a field is not a number."""
    if version >= 3:
        epoch, first, col = rec[0][4:23].split(), rec[0][23:], 4
    else:
        epoch, first, col = rec[0][2:22].split(), rec[0][22:], 3
    vals = [_num(first[k:k + 19]) for k in (0, 19, 38)]
    for ln in rec[1:]:
        vals += [_num(ln[col + k:col + k + 19]) for k in (0, 19, 38, 57)]
    return epoch, vals


def _epoch_seconds(epoch: list[str]) -> float:
    """Seconds since 1980-01-06 of a record epoch, in the record's own time scale."""
    y = int(epoch[0])
    if y < 100:  # RINEX 2: two-digit year
        y += 2000 if y < 80 else 1900
    return civil_gps_seconds(y, *epoch[1:5], epoch[5])


def parse_rinex_nav(path: Path, lines: list[str], constellations: tuple[str, ...]):
    """Every usable record of the constellations asked for; see the module docstring.

    Parameters
    ----------
    path : Path
        The file, for messages.
    lines : list of str
        Its text.
    constellations : tuple of str
        System letters to read (G, E, C, R, J).

    Returns
    -------
    Ephemeris
        A KeplerEphemeris, a GlonassEphemeris, or both joined.

    Raises
    ------
    EphemerisError
        Not a navigation file, no END OF HEADER, a record of a system letter the reader does
        not know, or a GLONASS record without its frequency channel (the message names the
        file and the line).
    """
    version = _num(lines[0][:9])
    kind = lines[0][20:40].upper()
    if "NAV" not in kind:  # "N: GPS NAV DATA", "NAVIGATION DATA", "G: GLONASS NAV DATA", …
        raise EphemerisError(f"{path}: RINEX file of type {lines[0][20:40].strip()!r}, "
                             "not navigation")
    body = next((i for i, ln in enumerate(lines) if "END OF HEADER" in ln), None)
    if body is None:
        raise EphemerisError(f"{path}: RINEX header has no END OF HEADER line")
    rinex2_system = "R" if kind.startswith("G") or "GLONASS" in kind else "G"
    dropped: dict = {"corrupt": [], "truncated": [], "non_physical": [], "other_systems": []}
    other_messages: dict = {}
    skipped_systems: dict = {}
    kepler: dict = {}  # (sat, toe) → row; I/NAV rows replace F/NAV ones
    glonass: dict = {}
    duplicates = 0
    for line_no, system, rec, message in _records(lines, body + 1, version, rinex2_system):
        where = f"line {line_no}"
        if system in SKIPPED_SYSTEMS or (system in CONSTELLATIONS
                                         and system not in constellations):
            skipped_systems[system] = skipped_systems.get(system, 0) + 1
            dropped["other_systems"].append(where)
            continue
        if system not in CONSTELLATIONS:
            raise EphemerisError(f"{path}: {where}: record of system {system!r}, which the "
                                 "reader does not know (RINEX system letters: G, R, E, C, J, "
                                 "S, I)")
        try:
            prn = int(rec[0][1:3].replace(" ", "0") if version >= 3 else rec[0][:2])
        except ValueError:
            dropped["corrupt"].append(where)
            continue
        sat = f"{system}{prn:02d}"
        if version >= 4 and message not in V4_MESSAGES[system]:
            other_messages[message] = other_messages.get(message, 0) + 1
            continue
        size = STATE_LINES if system == "R" else KEPLER_LINES
        if len(rec) < size:
            dropped["truncated"].append(sat)
            continue
        try:
            epoch, vals = _values(rec[:size], version)
            t_epoch = _epoch_seconds(epoch)
        except (ValueError, IndexError, TypeError):
            dropped["corrupt"].append(sat)
            continue
        if system == "R":
            row = _glonass_row(path, where, sat, rec, vals, t_epoch, version)
            table = glonass
        else:
            row = _kepler_row(sat, vals, message)
            table = kepler
        if row is None:
            dropped["non_physical"].append(sat)
            continue
        key = (sat, row["toe_gps_s"])
        if key in table:
            if table[key].get("fnav") and not row.get("fnav"):
                table[key] = row  # the I/NAV record of that toe replaces the F/NAV one
            duplicates += 1
            continue
        table[key] = row
    skipped = {**counted(dropped), "same_satellite_and_time": duplicates,
               **{f"message_{m}": c for m, c in other_messages.items()}}
    parts = [kepler_ephemeris(path, list(kepler.values()), dropped, skipped_systems,
                              CONSTELLATIONS, skipped)]
    if glonass:
        parts.append(_glonass_ephemeris(path, list(glonass.values()), dropped,
                                        skipped_systems, skipped))
    return joined(parts, str(path)) if kepler or glonass else parts[0]


def _kepler_row(sat: str, vals: list[float], message: str) -> dict | None:
    """A Kepler row of one G/E/C/J record's 31 values (RINEX 3.05 Tables A6–A14 order), or None
    where the orbit is not physical."""
    if len(vals) < 31:
        raise ValueError("short record")
    (_af0, _af1, _af2, _iode, crs, dn, m0, cuc, e, cus, sqrt_a, toe_sow, cic, om0, cis,
     i0, crc, om, omdot, idot, codes, week, _l2p, accuracy, health, _tgd, _iodc, _tt,
     fit_h) = vals[:29]
    system = CONSTELLATIONS[sat[0]]
    if not system.physical_kepler(sqrt_a, e, np.degrees(i0)):
        return None
    toe_gps = week * WEEK_S + toe_sow
    fnav = False
    healthy = health == 0
    fit = fit_h if fit_h > 0 else system.fit_interval_h  # IS-GPS-200 20.3.4.4: 0 → 4 h
    if sat[0] == "C":  # BDT week and seconds (BDS-SIS-ICD-B1I 3.0 §5.1.2)
        toe_gps = (week + BDT_WEEK0_GPS_WEEK) * WEEK_S + toe_sow + GPST_MINUS_BDT_S
        fit = system.fit_interval_h
    elif sat[0] == "E":  # data sources and health bits (RINEX 3.05 Table A8)
        sources = int(codes)
        fnav = message == "FNAV" or (sources & GALILEO_FNAV_BIT and not
                                     sources & GALILEO_INAV_BITS)
        bits = GALILEO_E5A_HEALTH_BITS if fnav else GALILEO_E1B_HEALTH_BITS
        healthy = (int(health) & bits) == 0 and accuracy >= 0  # SISA < 0: NAPA
        fit = system.fit_interval_h
    elif sat[0] == "J":  # IS-QZSS-PNT: fit interval flag 0 = 2 h, 1 = more than 2 h
        fit = {0.0: system.fit_interval_h, 1.0: 4.0}.get(fit_h, fit_h)
    return {"sat": sat, "toe_gps_s": toe_gps, "fit_s": fit * 3600.0, "healthy": healthy,
            "fnav": fnav,
            "elements": [sqrt_a, e, i0, om0, om, m0, dn, omdot, idot, cuc, cus, crc, crs, cic,
                         cis, toe_sow]}


def _glonass_row(path, where, sat, rec, vals, t_epoch_utc, version) -> dict | None:
    """A GLONASS row (RINEX 3.05 Table A10): t_b in GPS seconds, state in m and m/s."""
    col = 4 if version >= 3 else 3
    if not rec[2][col + 57:col + 76].strip():
        raise EphemerisError(f"{path}: {where}: GLONASS record of {sat} has no frequency "
                             "channel (BROADCAST ORBIT - 2, field 4)")
    _tau, _gamma, _tk, x, vx, ax, health, y, vy, ay, k, z, vz, az = vals[:14]
    pos = np.array([x, y, z]) * 1e3
    if not GLONASS_RADIUS_M[0] < np.linalg.norm(pos) < GLONASS_RADIUS_M[1]:
        return None
    t_utc = np.datetime64("1980-01-06", "ns") + np.timedelta64(int(round(t_epoch_utc * 1e9)),
                                                               "ns")
    return {"sat": sat, "toe_gps_s": t_epoch_utc + float(gps_minus_utc_s(t_utc)),
            "fit_s": CONSTELLATIONS["R"].fit_interval_h * 3600.0, "healthy": health == 0,
            "state": [*pos, vx * 1e3, vy * 1e3, vz * 1e3], "acc": [ax * 1e3, ay * 1e3, az * 1e3],
            "channel": int(k)}


def _glonass_ephemeris(path, rows, dropped, skipped_systems, skipped) -> GlonassEphemeris:
    return GlonassEphemeris(
        **record_columns(path, rows, dropped, skipped_systems, skipped),
        state=np.array([r["state"] for r in rows], dtype=float),
        acc_ls=np.array([r["acc"] for r in rows], dtype=float),
        channel=np.array([r["channel"] for r in rows], dtype=np.int64))
