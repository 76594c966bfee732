"""Time scales of the GNSS: UTC, GPS time and the offsets of the others to it.

Times are UTC ``datetime64[ns]`` at the edges and GPS seconds since 1980-01-06 00:00 inside.
Galileo System Time and QZSS time are steered to GPS time (Galileo OS SIS ICD §5.1.2, IS-QZSS-PNT
§3.2.4): their week and second of week are GPS's, as RINEX 3 writes them. BeiDou Time began at
2006-01-01 00:00 UTC, 1356 GPS weeks and 14 leap seconds after the GPS epoch, so
BDT = GPST − 14 s (BDS-SIS-ICD-B1I 3.0 §5.1.2). GLONASS time is UTC(SU) + 3 h (GLONASS ICD 5.1
§3.3.3); RINEX writes GLONASS epochs in UTC.
"""

from __future__ import annotations

import numpy as np

GPS_EPOCH = np.datetime64("1980-01-06T00:00:00", "ns")
WEEK_S = 604800.0
BDT_WEEK0_GPS_WEEK = 1356  # BDS-SIS-ICD-B1I 3.0 §5.1.2: BDT week 0 began 2006-01-01 00:00 UTC
GPST_MINUS_BDT_S = 14.0  # BDS-SIS-ICD-B1I 3.0 §5.1.2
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
    """Seconds since 1980-01-06 00:00 of a calendar date, counted without leap seconds.

    For a date written in GPS time (RINEX GPS/Galileo/QZSS epochs, SP3) this is GPS time; for
    one in BDT add :data:`GPST_MINUS_BDT_S`; for one in UTC (RINEX GLONASS epochs) add
    :func:`gps_minus_utc_s`.

    Parameters
    ----------
    y, mo, d, h, mi : int
        Year, month, day, hour, minute.
    s : float
        Seconds.

    Returns
    -------
    float
        Seconds since 1980-01-06 00:00 of the same scale.
    """
    t = np.datetime64(f"{int(y):04d}-{int(mo):02d}-{int(d):02d}T{int(h):02d}:{int(mi):02d}", "ns")
    return float((t - GPS_EPOCH).astype(np.int64) / 1e9 + float(s))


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
