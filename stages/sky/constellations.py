"""The constellations as data: each one's ICD constants, time scale, record validity and the
physical ranges of its orbits (as gnss_lib_py keeps them: a table, not branches in code).

Satellite ids carry the system letter of RINEX 3: ``G05`` (GPS), ``E11`` (Galileo), ``C23``
(BeiDou), ``R07`` (GLONASS), ``J02`` (QZSS). SBAS (``S``) and NavIC (``I``) records are read
past and counted, by system, as skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

from stages.frames import GM_M3_S2, OMEGA_E_RAD_S


@dataclass(frozen=True)
class OrbitClass:
    """One kind of orbit a constellation flies: the ranges a record must fall in to be
    physical (a record outside every class of its constellation is corrupt even when every
    field parses). ``sqrt_a`` in √m (broadcast Kepler records), ``rev_per_day`` (TLE mean
    motion), inclination in degrees."""

    name: str
    sqrt_a: tuple[float, float]
    rev_per_day: tuple[float, float]
    inclination_deg: tuple[float, float]


@dataclass(frozen=True)
class Constellation:
    """A GNSS: its letter and name; ``gm_m3_s2`` and ``omega_e_rad_s``, the gravitational
    constant and Earth rotation rate of its ICD's user algorithm; ``fit_interval_h``, the
    validity of a broadcast record about its reference time where the file states none;
    ``eccentricity_max`` and ``orbits`` the plausibility ranges; ``geo_prns`` the PRNs whose
    broadcast elements are in the ICD's inclined GEO frame."""

    letter: str
    name: str
    gm_m3_s2: float
    omega_e_rad_s: float
    fit_interval_h: float
    eccentricity_max: float
    orbits: tuple[OrbitClass, ...]
    geo_prns: frozenset = frozenset()

    def physical_kepler(self, sqrt_a: float, e: float, inclination_deg: float) -> bool:
        """Whether broadcast elements fall in one of the orbit classes."""
        return 0.0 <= e < self.eccentricity_max and any(
            o.sqrt_a[0] < sqrt_a < o.sqrt_a[1]
            and o.inclination_deg[0] <= inclination_deg <= o.inclination_deg[1]
            for o in self.orbits)

    def physical_tle(self, rev_per_day: float, e: float, inclination_deg: float) -> bool:
        """Whether TLE mean elements fall in one of the orbit classes."""
        return 0.0 <= e < self.eccentricity_max and any(
            o.rev_per_day[0] < rev_per_day < o.rev_per_day[1]
            and o.inclination_deg[0] <= inclination_deg <= o.inclination_deg[1]
            for o in self.orbits)


GM_WGS84_M3_S2 = 3.986004418e14  # Galileo OS SIS ICD 2.0 §5.1.1; BDS-SIS-ICD-B1I 3.0 §5.2.4.11
# (CGCS2000); GLONASS ICD 5.1 §3.1.3 (PZ-90.11)
MEO_GSO = "GEO/IGSO"

CONSTELLATIONS: dict[str, Constellation] = {c.letter: c for c in (
    # IS-GPS-200 Table 20-IV constants; 20.3.4.4: fit interval flag 0 → 4 h. Nominal orbit
    # a ≈ 26,560 km (√a ≈ 5,154), i ≈ 55°, two revolutions per sidereal day.
    Constellation("G", "GPS", GM_M3_S2, OMEGA_E_RAD_S, 4.0, 0.1,
                  (OrbitClass("MEO", (5000.0, 5300.0), (1.9, 2.1), (45.0, 65.0)),)),
    # Galileo OS SIS ICD 2.0 §5.1.1 constants; a = 29,600 km (1.70 rev/day), i = 56°; E14
    # and E18 fly an eccentric orbit (e ≈ 0.16, a ≈ 27,977 km, 1.86 rev/day, i ≈ 50°). The
    # ICD's records carry no fit interval: the project takes GPS's 4 h about toe (batches are
    # refreshed every 10 min, so the nearest one is minutes old).
    Constellation("E", "Galileo", GM_WGS84_M3_S2, OMEGA_E_RAD_S, 4.0, 0.2,
                  (OrbitClass("MEO", (5200.0, 5600.0), (1.6, 1.9), (45.0, 60.0)),)),
    # BDS-SIS-ICD-B1I 3.0 §5.2.4.11 (CGCS2000: μ = 3.986004418e14, Ω̇e = 7.2921150e-5); MEO
    # a = 27,906 km (1.86 rev/day), IGSO/GEO a = 42,164 km; GEO PRNs 1-5 and 59-63 (§5.2.4.12
    # rotation). No fit interval in the records: 4 h about toe, as GPS (hourly updates).
    Constellation("C", "BeiDou", GM_WGS84_M3_S2, 7.2921150e-5, 4.0, 0.1,
                  (OrbitClass("MEO", (5100.0, 5450.0), (1.8, 1.95), (50.0, 60.0)),
                   OrbitClass(MEO_GSO, (6300.0, 6600.0), (0.95, 1.05), (0.0, 60.0))),
                  frozenset((1, 2, 3, 4, 5, 59, 60, 61, 62, 63))),
    # GLONASS ICD 5.1: state vectors at t_b, the centre of a 30-min interval (§4.4): valid
    # ± 15 min; a = 25,510 km (2.13 rev/day), i = 64.8°.
    Constellation("R", "GLONASS", GM_WGS84_M3_S2, 7.292115e-5, 0.5, 0.1,
                  (OrbitClass("MEO", (0.0, 0.0), (2.0, 2.3), (60.0, 70.0)),)),
    # IS-QZSS-PNT: GPS's constants; fit interval flag 0 → 2 h; quasi-zenith orbits
    # a = 42,164 km, i ≈ 41°, e ≈ 0.075, and a GEO.
    Constellation("J", "QZSS", GM_M3_S2, OMEGA_E_RAD_S, 2.0, 0.1,
                  (OrbitClass(MEO_GSO, (6300.0, 6600.0), (0.95, 1.05), (0.0, 50.0)),)),
)}
SYSTEMS = tuple(CONSTELLATIONS)  # "G", "E", "C", "R", "J": the order of the clock columns
SKIPPED_SYSTEMS = {"S": "SBAS", "I": "NavIC"}  # read past, counted by system


def system_of(sat_id: str) -> str:
    """The system letter of a satellite id ("E11" → "E")."""
    return sat_id[0]


def check_systems(letters, where: str = "constellations") -> tuple[str, ...]:
    """The letters as a tuple, in the order given; ValueError naming an unknown one.

    Parameters
    ----------
    letters : iterable of str
        Subset of G, E, C, R, J.
    where : str
        What names them, for the message.
    """
    out = tuple(letters)
    bad = [s for s in out if s not in CONSTELLATIONS]
    if bad or not out or len(set(out)) != len(out):
        raise ValueError(f"{where}: {list(out)} is not a non-empty list of distinct "
                         f"constellations among {', '.join(SYSTEMS)} (GPS, Galileo, BeiDou, "
                         f"GLONASS, QZSS)")
    return out
