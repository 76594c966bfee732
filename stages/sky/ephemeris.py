"""Ephemerides: satellite positions over time from broadcast Kepler records, GLONASS state
vectors (:mod:`stages.sky.glonass`), TLE sets (:mod:`stages.sky.tle`) and almanacs.

:class:`Ephemeris` is the interface every source serves; :class:`KeplerEphemeris` propagates
GPS LNAV, QZSS, Galileo I/NAV or F/NAV and BeiDou D1/D2 records by the user algorithm of each
ICD (IS-GPS-200 Table 20-IV and its equivalents), BeiDou GEO satellites with the extra rotation
of BDS-SIS-ICD-B1I 3.0 §5.2.4.12; :class:`MultiEphemeris` joins sources of several kinds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stages.frames import GM_M3_S2, OMEGA_E_RAD_S
from stages.sky.constellations import SKIPPED_SYSTEMS
from stages.sky.timescales import gps_seconds, utc_from_gps_seconds

GEO_INCLINATION_RAD = np.radians(-5.0)  # BDS-SIS-ICD-B1I 3.0 §5.2.4.12: R_X(−5°)

# Kepler element columns of KeplerEphemeris.elements (IS-GPS-200 Table 20-III names)
KEPLER_FIELDS = ("sqrt_a", "e", "i0", "omega0", "omega", "m0", "delta_n", "omega_dot",
                 "idot", "cuc", "cus", "crc", "crs", "cic", "cis", "toe_sow")


class EphemerisError(ValueError):
    """An ephemeris file or request that cannot be served; names the file or the span."""


@dataclass
class Ephemeris:
    """Base: per-satellite positions over time. ``ids`` like "G05"; ``skipped`` counts of the
    dropped records by reason; ``dropped`` the same reasons → which records (satellite id, or
    the line number where the id itself is unreadable); ``skipped_systems`` counts of the
    records of systems read past (SBAS, NavIC, or constellations not asked for) by letter."""

    source: str
    ids: list[str]
    skipped: dict = field(default_factory=dict)
    dropped: dict = field(default_factory=dict)
    skipped_systems: dict = field(default_factory=dict)

    def drop_summary(self) -> str:
        """'2 bad_checksum (G05, G12), 1 truncated (line 812)', or '' when nothing was dropped
        (records of other systems are not counted as dropped)."""
        parts = [f"{len(v)} {k} ({', '.join(v[:6])}{', …' if len(v) > 6 else ''})"
                 for k, v in self.dropped.items() if v and k != "other_systems"]
        return ", ".join(parts)

    def systems_summary(self) -> str:
        """'skipped by system: 2168 S (SBAS), 20 J' or '' when none was skipped."""
        parts = [f"{n} {s}{f' ({SKIPPED_SYSTEMS[s]})' if s in SKIPPED_SYSTEMS else ''}"
                 for s, n in sorted(self.skipped_systems.items()) if n]
        return f"skipped by system: {', '.join(parts)}" if parts else ""

    @property
    def systems(self) -> list[str]:
        """The system letters of ``ids``, each once, in id order."""
        return list(dict.fromkeys(i[0] for i in self.ids))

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
class RecordEphemeris(Ephemeris):
    """Broadcast records held one row per record: ``prn_index`` int[R] indexes ``ids``,
    ``toe_gps_s`` float[R] the reference time in full GPS seconds, ``fit_s`` float[R] the
    fit interval's length (centred on the reference time), ``healthy`` bool[R]."""

    prn_index: np.ndarray = None
    toe_gps_s: np.ndarray = None
    fit_s: np.ndarray = None
    healthy: np.ndarray = None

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
        # per satellite: argmin over that satellite's records (a few dozen a day)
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
        xyz[ok] = self.propagate(rec[ok], t - self.toe_gps_s[rec[ok]])
        return list(self.ids), xyz

    def propagate(self, records: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
        """ECEF positions [K, 3] of records [K] at dt_s [K] from their reference times."""
        raise NotImplementedError


@dataclass
class KeplerEphemeris(RecordEphemeris):
    """Broadcast or almanac Kepler records (one row per record).

    ``elements`` float[R, 16] in :data:`KEPLER_FIELDS` order (metres, radians, seconds; toe in
    the system's own seconds of week); ``gm_m3_s2``, ``omega_e_rad_s`` float[R] the ICD
    constants of each record's system and ``geo`` bool[R] the BeiDou GEO records (None: GPS's
    constants, no GEO, as for a GPS-only file).
    """

    elements: np.ndarray = None
    gm_m3_s2: np.ndarray | None = None
    omega_e_rad_s: np.ndarray | None = None
    geo: np.ndarray | None = None

    def propagate(self, records, dt_s):
        """:func:`kepler_position_ecef` of the records with their systems' constants."""
        def take(a, default):
            return np.full(len(records), default) if a is None else a[records]

        return kepler_position_ecef(self.elements[records], dt_s, take(self.gm_m3_s2, GM_M3_S2),
                                    take(self.omega_e_rad_s, OMEGA_E_RAD_S),
                                    take(self.geo, False))


def kepler_position_ecef(el: np.ndarray, tk_s: np.ndarray, gm_m3_s2=GM_M3_S2,
                         omega_e_rad_s=OMEGA_E_RAD_S, geo=False) -> np.ndarray:
    """ECEF positions of broadcast Kepler records (IS-GPS-200 Table 20-IV).

    The same algorithm serves Galileo (OS SIS ICD §5.1.1), QZSS (IS-QZSS-PNT) and BeiDou MEO/
    IGSO (BDS-SIS-ICD-B1I 3.0 §5.2.4.12) with their constants; BeiDou GEO records are rotated
    from the ICD's GEO frame: Ω_k = Ω0 + Ω̇ t_k − Ω̇e toe, then R_Z(Ω̇e t_k) R_X(−5°). Earth
    rotation is applied for the ECEF frame at the same instant (no signal transit time).

    Parameters
    ----------
    el : ndarray [K, 16]
        Records in :data:`KEPLER_FIELDS` order (√A, e, i0, Ω0, ω, M0, Δn, Ω̇, IDOT, Cuc, Cus,
        Crc, Crs, Cic, Cis, toe).
    tk_s : ndarray [K]
        Time from each record's toe, s (week crossovers already removed).
    gm_m3_s2, omega_e_rad_s : float or ndarray [K]
        Gravitational constant and Earth rotation rate of each record's ICD.
    geo : bool or ndarray [K]
        BeiDou GEO records.

    Returns
    -------
    ndarray [K, 3]
        ECEF positions, m.
    """
    (sqrt_a, e, i0, omega0, omega, m0, delta_n, omega_dot, idot,
     cuc, cus, crc, crs, cic, cis, toe_sow) = el.T
    a = sqrt_a**2
    n = np.sqrt(gm_m3_s2 / a**3) + delta_n  # corrected mean motion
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
    geo = np.broadcast_to(np.asarray(geo, dtype=bool), tk_s.shape)
    rate = np.where(geo, omega_dot, omega_dot - omega_e_rad_s)  # GEO: inertial Ω_k
    big_omega = omega0 + rate * tk_s - omega_e_rad_s * toe_sow
    co, so, ci = np.cos(big_omega), np.sin(big_omega), np.cos(inc)
    xyz = np.stack([xp * co - yp * ci * so, xp * so + yp * ci * co, yp * np.sin(inc)], axis=-1)
    if geo.any():
        g = xyz[geo]
        cx, sx = np.cos(GEO_INCLINATION_RAD), np.sin(GEO_INCLINATION_RAD)
        y1 = cx * g[:, 1] + sx * g[:, 2]  # R_X(φ) = [[1,0,0],[0,cφ,sφ],[0,−sφ,cφ]], φ = −5°
        z1 = -sx * g[:, 1] + cx * g[:, 2]
        phi_z = np.broadcast_to(omega_e_rad_s * tk_s, tk_s.shape)[geo]
        cz, sz = np.cos(phi_z), np.sin(phi_z)
        xyz[geo] = np.stack([cz * g[:, 0] + sz * y1, -sz * g[:, 0] + cz * y1, z1], axis=-1)
    return xyz


@dataclass
class MultiEphemeris(Ephemeris):
    """Several ephemerides as one: ``parts`` (e.g. a file's Kepler records and its GLONASS
    state vectors); ``ids`` their union in id order."""

    parts: list = field(default_factory=list)

    def positions_ecef(self, times_utc):
        """(ids, xyz_m [T, S, 3]) of every part, in :attr:`ids` order."""
        got = [p.positions_ecef(times_utc) for p in self.parts]
        where = {i: (k, j) for k, (ids, _) in enumerate(got) for j, i in enumerate(ids)}
        t = len(np.atleast_1d(times_utc))
        xyz = np.full((t, len(self.ids), 3), np.nan)
        for s, sat in enumerate(self.ids):
            k, j = where[sat]
            xyz[:, s] = got[k][1][:, j]
        return list(self.ids), xyz

    def span_utc(self):
        """The union of the parts' spans."""
        spans = [p.span_utc() for p in self.parts]
        return min(s[0] for s in spans), max(s[1] for s in spans)


def joined(parts: list[Ephemeris], source: str) -> Ephemeris:
    """One ephemeris of the parts of one file (the part itself when there is one); the parts
    share the file's record counts, and the join keeps them."""
    parts = [p for p in parts if p.ids]
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    return MultiEphemeris(source, sorted(i for p in parts for i in p.ids), first.skipped,
                          first.dropped, first.skipped_systems, parts=parts)


def counted(reasons: dict) -> dict:
    """Counts of a reason → [record ids] dict."""
    return {k: len(v) for k, v in reasons.items()}


def record_columns(source, rows: list[dict], dropped: dict, skipped_systems: dict,
                   skipped: dict | None = None) -> dict:
    """The :class:`RecordEphemeris` fields of parsed rows (keys ``sat``, ``toe_gps_s``,
    ``fit_s``, ``healthy``), as keyword arguments; ``skipped`` defaults to the counts of
    ``dropped``."""
    ids = sorted({r["sat"] for r in rows})
    index = {p: i for i, p in enumerate(ids)}
    return {"source": str(source), "ids": ids,
            "skipped": counted(dropped) if skipped is None else skipped, "dropped": dropped,
            "skipped_systems": dict(skipped_systems),
            "prn_index": np.array([index[r["sat"]] for r in rows], dtype=np.int64),
            "toe_gps_s": np.array([r["toe_gps_s"] for r in rows], dtype=float),
            "fit_s": np.array([r["fit_s"] for r in rows], dtype=float),
            "healthy": np.array([r["healthy"] for r in rows], dtype=bool)}


def kepler_ephemeris(source, rows: list[dict], dropped: dict, skipped_systems: dict,
                     constellations: dict, skipped: dict | None = None) -> KeplerEphemeris:
    """A :class:`KeplerEphemeris` of parsed rows (:func:`record_columns`' keys and
    ``elements``), each with its system's constants (``constellations``: letter →
    :class:`stages.sky.constellations.Constellation`)."""
    system = [constellations[r["sat"][0]] for r in rows]
    return KeplerEphemeris(
        **record_columns(source, rows, dropped, skipped_systems, skipped),
        elements=np.array([r["elements"] for r in rows], dtype=float).reshape(-1, 16),
        gm_m3_s2=np.array([c.gm_m3_s2 for c in system], dtype=float),
        omega_e_rad_s=np.array([c.omega_e_rad_s for c in system], dtype=float),
        geo=np.array([int(r["sat"][1:]) in c.geo_prns for r, c in zip(rows, system,
                                                                       strict=True)], bool))
