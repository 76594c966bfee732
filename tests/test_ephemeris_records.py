"""Ephemeris parsers on hand-written records: every field the file states comes back where
IS-GPS-200 / RINEX 2.11 / RINEX 3.04 / YUMA put it, and every dropped record is named."""

import numpy as np
import pytest

from stages.sky import (
    DEFAULT_FIT_INTERVAL_H,
    WEEK_S,
    EphemerisError,
    civil_gps_seconds,
    gps_minus_utc_s,
    kepler_position_ecef,
    load_ephemeris,
)

# one broadcast record in RINEX order (RINEX 2.11 Table A4): af0 af1 af2 | IODE Crs Δn M0 |
# Cuc e Cus √A | toe Cic Ω0 Cis | i0 Crc ω Ω̇ | IDOT L2 week L2P | acc health TGD IODC |
# TTM fit
RECORD = dict(af0=1.5e-4, af1=-2.0e-12, af2=0.0, iode=33.0, crs=-51.25, dn=4.5e-9, m0=1.25,
              cuc=-2.5e-6, e=0.0125, cus=7.5e-6, sqrt_a=5153.625, toe=345600.0, cic=1.5e-7,
              om0=-2.75, cis=-3.5e-8, i0=0.96875, crc=250.5, om=0.625, omdot=-8.25e-9,
              idot=2.5e-10, l2=1.0, week=2155.0, l2p=0.0, acc=2.0, health=0.0, tgd=-1.0e-8,
              iodc=33.0, tt=338400.0, fit=0.0)
# the same record in KEPLER_FIELDS order (stages.sky.KeplerEphemeris.elements)
ELEMENT_KEYS = ("sqrt_a", "e", "i0", "om0", "om", "m0", "dn", "omdot", "idot", "cuc", "cus",
                "crc", "crs", "cic", "cis", "toe")


def _d19(v: float, exponent: str = "D") -> str:
    return f"{v:19.12E}".replace("E", exponent)


def _record(version: int, sat: str, fields: dict, exponent: str = "D") -> list[str]:
    """One navigation record: the epoch line and seven broadcast-orbit lines."""
    v = list(fields.values())
    if version >= 3:
        lines = [f"{sat} 2021 04 28 02 00 00" + "".join(_d19(x, exponent) for x in v[:3])]
        indent = "    "
    else:
        lines = [f"{int(sat[1:]):2d} 21  4 28  2  0  0.0" + "".join(_d19(x, exponent)
                                                             for x in v[:3])]
        indent = "   "
    for k in range(3, 31, 4):
        lines.append(indent + "".join(_d19(x, exponent) for x in v[k:k + 4]))
    return lines


def _header(version: int) -> list[str]:
    kind = "N: GNSS NAV DATA    M: MIXED" if version >= 3 else "N: GPS NAV DATA"
    return [f"{version:9.2f}           {kind}".ljust(60) + "RINEX VERSION / TYPE",
            "integroute test".ljust(60) + "PGM / RUN BY / DATE",
            "".ljust(60) + "END OF HEADER"]


def _write(tmp_path, name, lines):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_rinex2_record_fields_land_in_their_kepler_columns(tmp_path):
    unhealthy = dict(RECORD, health=1.0, fit=6.0, toe=352800.0)
    lines = (_header(2) + _record(2, "G05", RECORD) + _record(2, "G02", unhealthy, "d"))
    eph = load_ephemeris(_write(tmp_path, "brdc.21n", lines))
    assert eph.ids == ["G02", "G05"] and list(eph.prn_index) == [1, 0]
    np.testing.assert_allclose(eph.elements[0], [RECORD[k] for k in ELEMENT_KEYS], rtol=1e-12)
    np.testing.assert_allclose(eph.elements[1, 15], 352800.0)
    np.testing.assert_array_equal(eph.toe_gps_s, [2155 * WEEK_S + 345600.0,
                                                  2155 * WEEK_S + 352800.0])
    # fit interval flag 0 → 4 h (IS-GPS-200 20.3.4.4); a stated 6 h is kept
    np.testing.assert_array_equal(eph.fit_s, [DEFAULT_FIT_INTERVAL_H * 3600.0, 6 * 3600.0])
    np.testing.assert_array_equal(eph.healthy, [True, False])
    assert eph.source == str(tmp_path / "brdc.21n") and sum(eph.skipped.values()) == 0
    # the span is the healthy record's fit interval only: toe ± 2 h
    lo, hi = eph.span_utc()
    assert (hi - lo) == np.timedelta64(4 * 3600, "s")


def test_rinex3_skips_other_systems_by_their_record_length(tmp_path):
    glonass = ["R05 2021 04 28 02 15 00" + _d19(1e-5) * 3] + ["    " + _d19(1.0) * 4] * 3
    galileo = _record(3, "E11", RECORD)
    lines = _header(3) + glonass + galileo + _record(3, "G07", RECORD)
    eph = load_ephemeris(_write(tmp_path, "mixed.rnx", lines))
    assert eph.ids == ["G07"]
    np.testing.assert_allclose(eph.elements[0], [RECORD[k] for k in ELEMENT_KEYS], rtol=1e-12)
    # the records start on lines 4 (R, 4 lines) and 8 (E, 8 lines)
    assert eph.dropped["other_systems"] == ["line 4", "line 8"]
    assert eph.skipped["other_systems"] == 2


def test_dropped_records_are_named_by_reason(tmp_path):
    bad_prn = _record(2, "G03", RECORD)
    bad_prn[0] = "X3" + bad_prn[0][2:]
    lines = (_header(2) + bad_prn + _record(2, "G04", dict(RECORD, sqrt_a=1000.0))
             + _record(2, "G06", dict(RECORD, e=0.0)) + _record(2, "G08", RECORD)[:5])
    eph = load_ephemeris(_write(tmp_path, "dropped.21n", lines))
    assert eph.ids == ["G06"]  # a circular orbit is physical
    assert eph.dropped["corrupt"] == ["line 4"]
    assert eph.dropped["non_physical"] == ["G04"]
    assert eph.dropped["truncated"] == ["G08"]
    assert eph.skipped == {"corrupt": 1, "truncated": 1, "non_physical": 1, "other_systems": 0}


def test_rinex_that_is_not_navigation_is_refused(tmp_path):
    obs = ["     2.11           O: OBSERVATION DATA    M".ljust(60) + "RINEX VERSION / TYPE",
           "".ljust(60) + "END OF HEADER"]
    with pytest.raises(EphemerisError, match=r"obs\.21o: RINEX file of type "
                                             r"'O: OBSERVATION DATA', not navigation"):
        load_ephemeris(_write(tmp_path, "obs.21o", obs))
    with pytest.raises(EphemerisError, match="nohead.21n: RINEX header has no END OF HEADER"):
        load_ephemeris(_write(tmp_path, "nohead.21n", _header(2)[:2] + _record(2, "G05",
                                                                              RECORD)))


def _yuma_block(prn: int, week: int, sqrt_a: float = 5153.6, drop: str = "") -> str:
    rows = {"ID": f"{prn:02d}", "Health": "000", "Eccentricity": "0.1250000000E-001",
            "Time of Applicability(s)": "405504.0000",
            "Orbital Inclination(rad)": "0.9687500000", "Rate of Right Ascen(r/s)":
                "-0.8250000000E-008", "SQRT(A)  (m 1/2)": f"{sqrt_a:.6f}",
            "Right Ascen at Week(rad)": "-0.2750000000E+001",
            "Argument of Perigee(rad)": "0.6250000000", "Mean Anom(rad)": "0.1250000000E+001",
            "Af0(s)": "0.0", "Af1(s/s)": "0.0", "week": f"{week}"}
    body = "".join(f"{k + ':':28s}{v}\n" for k, v in rows.items() if k != drop)
    return f"******** Week {week % 1024} almanac for PRN-{prn:02d} ********\n{body}\n"


def test_yuma_fields_weeks_and_dropped_blocks(tmp_path):
    text = (_yuma_block(5, 131) + _yuma_block(9, 2179) + _yuma_block(0, 131)
            + _yuma_block(12, 131, drop="Health") + _yuma_block(14, 131, sqrt_a=4000.0))
    eph = load_ephemeris(_write(tmp_path, "almanac.alm", [text]))
    assert eph.ids == ["G05", "G09"]
    # week 131 is modulo 1024 in the 2019 era: 2048 + 131; a full week number stays
    np.testing.assert_array_equal(eph.toe_gps_s, [(2048 + 131) * WEEK_S + 405504.0,
                                                  2179 * WEEK_S + 405504.0])
    np.testing.assert_array_equal(eph.fit_s, 14 * 86400.0)
    np.testing.assert_allclose(eph.elements[0], [5153.6, 0.0125, 0.96875, -2.75, 0.625, 1.25,
                                                 0, -8.25e-9, 0, 0, 0, 0, 0, 0, 0, 405504.0])
    assert eph.dropped["corrupt"] == ["PRN ?", "G12"] and eph.dropped["non_physical"] == ["G14"]


def test_civil_gps_seconds_and_leap_seconds():
    assert civil_gps_seconds(1980, 1, 6, 0, 0, 0) == 0.0
    assert civil_gps_seconds(2017, 1, 1, 0, 0, 30.5) == 1930 * WEEK_S + 30.5
    t = np.array(["1981-06-30T23:59:59", "1981-07-01T00:00:00", "1982-07-01T00:00:00"],
                 dtype="datetime64[ns]")
    np.testing.assert_array_equal(gps_minus_utc_s(t), [0.0, 1.0, 2.0])


def test_kepler_equation_solved_for_a_high_eccentricity():
    """E = 2 rad, e = 0.6 → M = E − e sin E; the radius must be a(1 − e cos E) (IS-GPS-200
    Table 20-IV), a test of the Newton iteration a near-circular GPS orbit cannot give."""
    e, ecc_anomaly, sqrt_a = 0.6, 2.0, 5153.6
    el = np.zeros((1, 16))
    el[0, :3] = sqrt_a, e, 0.0
    el[0, 5] = ecc_anomaly - e * np.sin(ecc_anomaly)
    xyz = kepler_position_ecef(el, np.zeros(1))
    assert np.linalg.norm(xyz) == pytest.approx(sqrt_a**2 * (1 - e * np.cos(ecc_anomaly)),
                                                abs=1e-3)
