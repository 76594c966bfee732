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


def test_rinex3_skips_the_systems_not_asked_for_by_their_record_starts(tmp_path):
    glonass = ["R05 2021 04 28 02 15 00" + _d19(1e-5) * 3] + ["    " + _d19(1.0) * 4] * 3
    galileo = _record(3, "E11", RECORD)
    sbas = ["S20 2021 04 28 02 15 00" + _d19(1e-5) * 3] + ["    " + _d19(1.0) * 4] * 3
    lines = _header(3) + glonass + galileo + sbas + _record(3, "G07", RECORD)
    eph = load_ephemeris(_write(tmp_path, "mixed.rnx", lines), constellations=["G"])
    assert eph.ids == ["G07"]
    np.testing.assert_allclose(eph.elements[0], [RECORD[k] for k in ELEMENT_KEYS], rtol=1e-12)
    # the records start on lines 4 (R, 4 lines), 8 (E, 8 lines) and 16 (S, 4 lines)
    assert eph.dropped["other_systems"] == ["line 4", "line 8", "line 16"]
    assert eph.skipped_systems == {"R": 1, "E": 1, "S": 1}
    assert eph.systems_summary() == "skipped by system: 1 E, 1 R, 1 S (SBAS)"
    # asked for every system: the GLONASS state (x = 1 km) and the Galileo record (√A of a
    # GPS orbit) are not physical for their constellations; SBAS is still read past
    every = load_ephemeris(_write(tmp_path, "mixed.rnx", lines))
    assert every.ids == ["G07"] and every.dropped["non_physical"] == ["R05", "E11"]
    assert every.skipped_systems == {"S": 1}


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
    assert eph.skipped == {"corrupt": 1, "truncated": 1, "non_physical": 1, "other_systems": 0,
                           "same_satellite_and_time": 0}


def test_rinex_that_is_not_navigation_is_refused(tmp_path):
    obs = [f"{'2.11':>9}{'':11}{'O: OBSERVATION DATA':20}{'M':20}RINEX VERSION / TYPE",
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
            + _yuma_block(12, 131, drop="Health") + _yuma_block(14, 131, sqrt_a=4000.0)
            + _yuma_block(1, 1024) + _yuma_block(16, 131, drop="ID"))
    path = _write(tmp_path, "almanac.alm", [text])
    eph = load_ephemeris(path)
    assert eph.ids == ["G01", "G05", "G09"] and eph.source == str(path)
    # records in file order (G05, G09, G01); week 131 is modulo 1024 in the 2019 era:
    # 2048 + 131; a full week number (≥ 1024) stays
    np.testing.assert_array_equal(eph.toe_gps_s, [(2048 + 131) * WEEK_S + 405504.0,
                                                  2179 * WEEK_S + 405504.0,
                                                  1024 * WEEK_S + 405504.0])
    np.testing.assert_array_equal(eph.fit_s, 14 * 86400.0)
    np.testing.assert_allclose(eph.elements[0], [5153.6, 0.0125, 0.96875, -2.75, 0.625, 1.25,
                                                 0, -8.25e-9, 0, 0, 0, 0, 0, 0, 0, 405504.0])
    assert eph.dropped["corrupt"] == ["PRN ?", "G12", "PRN ?"]
    assert eph.dropped["non_physical"] == ["G14"]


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


def test_rinex_blank_lines_blank_fields_two_digit_prns_and_bad_epochs(tmp_path):
    blank_fit = _record(2, "G12", RECORD)
    blank_fit[7] = blank_fit[7][:3 + 19] + " " * 19  # fit interval left blank: 0 → 4 h
    bad_epoch = _record(2, "G14", RECORD)
    bad_epoch[0] = bad_epoch[0][:2] + " 21 13 28" + bad_epoch[0][11:]  # month 13
    lines = _header(2) + [""] + blank_fit + ["   "] + bad_epoch
    eph = load_ephemeris(_write(tmp_path, "gaps.21n", lines))
    assert eph.ids == ["G12"] and eph.fit_s[0] == DEFAULT_FIT_INTERVAL_H * 3600.0
    assert eph.dropped["corrupt"] == ["G14"]
    rnx3 = load_ephemeris(_write(tmp_path, "g21.rnx", _header(3) + _record(3, "G21", RECORD)))
    assert rnx3.ids == ["G21"]


def test_undecodable_bytes_and_unreadable_paths(tmp_path):
    p = tmp_path / "latin1.21n"
    p.write_bytes("\n".join(_header(2)[:1] + ["Zürich caf\xe9".ljust(60) + "COMMENT"]
                            + _header(2)[1:] + _record(2, "G05", RECORD)).encode("latin-1"))
    assert load_ephemeris(p).ids == ["G05"]
    with pytest.raises(EphemerisError, match=f"{tmp_path.name}: cannot read ephemeris file"):
        load_ephemeris(tmp_path)


def _tle_checksum(line: str) -> str:
    """Line with its modulo-10 checksum (digits, '-' counts 1) in column 69."""
    body = line[:68]
    return body + str(sum(int(c) if c.isdigit() else c == "-" for c in body) % 10)


def _tle_sets():
    from tests.conftest import ROOT

    lines = (ROOT / "data/ephemeris/gnss_tle_20201201.txt").read_text().splitlines()
    first = next(k for k, ln in enumerate(lines) if ln.startswith("GPS G01 "))
    return [lines[k:k + 3] for k in range(first, first + 12, 3)]  # G01..G04: name, 1, 2


def test_tle_sets_names_duplicates_and_dropped(tmp_path):
    g1, g2, g3, g4 = _tle_sets()
    older = [g1[0], _tle_checksum(g1[1][:18] + "20333.60854663" + g1[1][32:]), g1[2]]
    three_line = ["0 GPS BIIF-1  (PRN 25)", g2[1], g2[2]]
    no_prn = ["NAVSTAR SOMETHING", g2[1], g2[2]]
    bad_sum = [g3[0], g3[1][:68] + str((int(g3[1][68]) + 1) % 10), g3[2]]
    leo = [g4[0], g4[1], _tle_checksum(g4[2][:52] + "15.00000000" + g4[2][63:])]
    text = [*three_line, *older, *leo, *g1, *no_prn, *bad_sum]  # file order ≠ PRN order
    eph = load_ephemeris(_write(tmp_path, "gps.tle", text))
    assert eph.ids == ["G01", "G25"]
    assert eph.dropped == {"bad_checksum": ["G03"], "no_prn": ["line 14"],
                           "non_physical": ["G04"], "older_duplicates": ["G01"]}
    assert eph.skipped == {"bad_checksum": 1, "no_prn": 1, "non_physical": 1,
                           "older_duplicates": 1}
    # the newer G01 set is kept: its epoch is day 335 of 2020 minus 0.39 d, 2020-11-29T14:36
    assert str(eph.epochs_utc[0])[:16] == "2020-11-29T14:36"
    assert eph.source == str(tmp_path / "gps.tle") and len(eph.satrecs) == 2
    assert eph.drop_summary() == ("1 bad_checksum (G03), 1 no_prn (line 14), "
                                  "1 non_physical (G04), 1 older_duplicates (G01)")


def test_drop_summary_truncates_and_leaves_other_systems_out():
    from stages.sky import Ephemeris

    e = Ephemeris("x", [], dropped={"corrupt": [f"G{k:02d}" for k in range(1, 8)],
                                    "truncated": [], "other_systems": ["line 9"]})
    assert e.drop_summary() == "7 corrupt (G01, G02, G03, G04, G05, G06, …)"
    six = Ephemeris("x", [], dropped={"corrupt": [f"G{k:02d}" for k in range(1, 7)]})
    assert six.drop_summary() == "6 corrupt (G01, G02, G03, G04, G05, G06)"


def test_fit_interval_edges_and_uncovered_epochs(tmp_path):
    eph = load_ephemeris(_write(tmp_path, "one.21n", _header(2) + _record(2, "G05", RECORD)))
    toe = eph.toe_gps_s[0]
    half = eph.fit_s[0] / 2
    rec = eph.select_records(np.array([toe - half, toe + half, toe + half + 1.0]))
    np.testing.assert_array_equal(rec[:, 0], [0, 0, -1])  # the fit interval's ends included
    lo, hi = eph.span_utc()
    with pytest.raises(EphemerisError, match=r"one\.21n: requested 2021-05-01T00:00:00\.\.2021-05-"
                                             r"01T00:00:00 UTC is outside the ephemeris, which "
                                             rf"covers {str(lo)[:19]}\.\.{str(hi)[:19]} UTC"):
        eph.check_covers(np.array(["2021-05-01T00:00:00"], dtype="datetime64[ns]"))
    eph.check_covers(np.array([lo, hi]))  # the span's ends are inside


def test_sky_window_names_the_epochs_and_satellites_without_an_orbit(tmp_path):
    from stages.frames import EnuFrame, ecef_to_geodetic
    from stages.sky import gps_seconds, sky_window, utc_from_gps_seconds

    # six satellites on one orbit; G01, G02 valid around toe, G03..G06 10 h later
    lines = _header(2)
    for k in range(1, 7):
        lines += _record(2, f"G{k:02d}", dict(RECORD, toe=RECORD["toe"] + (k > 2) * 36000.0))
    eph = load_ephemeris(_write(tmp_path, "six.21n", lines))
    toe = eph.toe_gps_s.min()
    _, xyz = eph.positions_ecef(utc_from_gps_seconds(np.array([toe])))
    lat, lon, _ = ecef_to_geodetic(xyz[0, 0])
    frame = EnuFrame(float(lat), float(lon))  # under the satellites: all at the zenith
    start = utc_from_gps_seconds(np.array([toe]))[0]
    lo, hi = (str(x)[:19] for x in eph.span_utc())
    with pytest.raises(EphemerisError, match=rf"six\.21n: at {str(start)[:19]} UTC only 2 "
                                             r"satellites are usable, and 4 of the file have no "
                                             r"valid orbit then \(G03, G04, G05, G06\); the "
                                             rf"records cover {lo}\.\.{hi} UTC as a whole$"):
        sky_window(eph, frame, start, 60.0, 30.0, 5.0)
    gap = utc_from_gps_seconds(np.array([toe + 5 * 3600.0]))[0]  # between the fit intervals
    end = gap + np.timedelta64(60, "s")
    with pytest.raises(EphemerisError, match=rf"no satellite position for {gap}\.\.{end} UTC"):
        sky_window(eph, frame, gap, 60.0, 30.0, 5.0)
    later = utc_from_gps_seconds(np.array([toe + 36000.0]))
    lat, lon, _ = ecef_to_geodetic(eph.positions_ecef(later)[1][0, 2])
    ok = sky_window(eph, EnuFrame(float(lat), float(lon)), later[0], 60, 30, 5)
    assert len(ok.times_utc) == 3 and ok.usable[:, 2:].all() and not ok.usable[:, :2].any()
    assert len(sky_window(eph, EnuFrame(float(lat), float(lon)), later[0], 59.5, 30,
                          5).times_utc) == 2  # epochs k·step ≤ the window only
    assert gps_seconds(ok.times_utc[-1:])[0] == pytest.approx(toe + 36060.0)
    assert (ok.el_deg[:, 2:] > 89.0).all()


def test_utc_instants_take_a_z_and_need_a_time():
    import warnings

    from stages.sky import utc_instant

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy deprecates parsing a zone suffix itself
        assert utc_instant("2020-12-01T16:23:00Z") == np.datetime64("2020-12-01T16:23", "ns")
    with pytest.raises(ValueError, match="'2020-12-01' is not an ISO-8601 UTC date-time"):
        utc_instant("2020-12-01")


def test_tle_set_order_truncation_and_names_that_belong_to_one_set(tmp_path):
    """Sets come out in PRN order whatever the file order; a trailing line 1 without its line 2
    is no set; a blank line between a name and its set is skipped; a dropped set's name does
    not pass to a following set that has none; parsing goes on after each dropped set."""
    g1, g2, g3, g4 = _tle_sets()
    bad_sum = [g3[0], g3[1][:68] + str((int(g3[1][68]) + 1) % 10), g3[2]]
    leo = [g4[0], g4[1], _tle_checksum(g4[2][:52] + "15.00000000" + g4[2][63:])]
    text = [*bad_sum, g2[1], g2[2], *leo, g2[0], "", g2[1], g2[2], *g1, g1[1]]
    eph = load_ephemeris(_write(tmp_path, "mixed.tle", text))
    assert eph.ids == ["G01", "G02"]  # file order G02, G01
    assert eph.dropped == {"bad_checksum": ["G03"], "no_prn": ["line 4"],
                           "non_physical": ["G04"]}
    two_line = load_ephemeris(_write(tmp_path, "two.tle", [*g2, *g1]))
    assert two_line.ids == ["G01", "G02"]


@pytest.mark.parametrize("lines", [
    ["# comment", "# comment", "# comment", "1 00000", "2 00000"],  # a set after line 3
    ["NAVSTAR 1", "1 00000", "NAVSTAR 2"],  # a line 1 with no line 2
    ["2 00000", "1 00000"],
])
def test_text_that_only_resembles_a_tle_set_is_no_ephemeris(tmp_path, lines):
    path = _write(tmp_path, "odd.txt", lines)
    with pytest.raises(EphemerisError, match=r"^\S*odd\.txt: not a GNSS ephemeris \(expected a "
                                             r"RINEX 2/3/4 navigation file \(plain or \.gz\), "
                                             r"a TLE set or a YUMA almanac\)$"):
        load_ephemeris(path)


def test_a_file_of_dropped_records_says_so(tmp_path):
    g1 = _tle_sets()[0]
    path = _write(tmp_path, "bad.tle", [g1[0], g1[1][:68] + str((int(g1[1][68]) + 1) % 10),
                                        g1[2]])
    with pytest.raises(EphemerisError, match=r"^\S*bad\.tle: no usable record \(skipped: "
                                             r"1 bad_checksum \(G01\)\)$"):
        load_ephemeris(path)
    nameless = _write(tmp_path, "nameless.tle", g1[1:])
    with pytest.raises(EphemerisError, match=r"nameless\.tle: no usable record \(skipped: "
                                             r"1 no_prn \(line 1\)\)$"):
        load_ephemeris(nameless)
    with pytest.raises(EphemerisError, match=r"none\.21n: no usable record \(it holds "
                                             r"none\)$"):
        load_ephemeris(_write(tmp_path, "none.21n", _header(2)))


def test_yuma_ids_at_the_edges_and_a_non_physical_block_before_good_ones(tmp_path):
    text = (_yuma_block(14, 131, sqrt_a=4000.0) + _yuma_block(99, 131) + _yuma_block(100, 131)
            + _yuma_block(2, 131))
    eph = load_ephemeris(_write(tmp_path, "edge.alm", [text]))
    assert eph.ids == ["G02", "G99"]
    assert eph.dropped == {"corrupt": ["PRN ?"], "non_physical": ["G14"]}


def test_sky_window_lists_eight_of_nine_satellites_without_an_orbit(tmp_path):
    from stages.frames import EnuFrame, ecef_to_geodetic
    from stages.sky import sky_window, utc_from_gps_seconds

    lines = _header(2)
    for k in range(1, 12):  # G01, G02 valid around toe; G03..G11 (nine) 10 h later
        lines += _record(2, f"G{k:02d}", dict(RECORD, toe=RECORD["toe"] + (k > 2) * 36000.0))
    eph = load_ephemeris(_write(tmp_path, "eleven.21n", lines))
    toe = eph.toe_gps_s.min()
    _, xyz = eph.positions_ecef(utc_from_gps_seconds(np.array([toe])))
    lat, lon, _ = ecef_to_geodetic(xyz[0, 0])
    start = utc_from_gps_seconds(np.array([toe]))[0]
    listed = ", ".join(f"G{k:02d}" for k in range(3, 11))
    with pytest.raises(EphemerisError, match=rf"and 9 of the file have no valid orbit then "
                                             rf"\({listed}, …\); the records cover"):
        sky_window(eph, EnuFrame(float(lat), float(lon)), start, 60.0, 30.0, 5.0)


def test_a_poor_sky_with_every_orbit_known_is_no_ephemeris_error(tmp_path):
    """Four clustered satellites overhead at the start, setting through a 71° mask after
    ~36 min; G05's orbit (toe 3 h later) starts 30 min into the window. Epochs with fewer
    than 4 usable satellites come only after G05 has an orbit: a poor sky, returned for MHSS
    to judge, not an ephemeris error (that is for epochs where satellites lack an orbit)."""
    from stages.frames import EnuFrame, ecef_to_geodetic
    from stages.sky import sky_window, utc_from_gps_seconds

    lines = _header(2)
    for k in range(1, 5):
        lines += _record(2, f"G{k:02d}", dict(RECORD, m0=RECORD["m0"] + 0.001 * k))
    lines += _record(2, "G05", dict(RECORD, toe=RECORD["toe"] + 3 * 3600.0))
    eph = load_ephemeris(_write(tmp_path, "five.21n", lines))
    start = utc_from_gps_seconds(np.array([eph.toe_gps_s.min() + 1800.0]))[0]
    _, xyz = eph.positions_ecef(np.array([start]))
    lat, lon, _ = ecef_to_geodetic(xyz[0, 0])  # under G01 at the start
    sky = sky_window(eph, EnuFrame(float(lat), float(lon)), start, 3600.0, 180.0, 71.0)
    n_usable = sky.usable.sum(1)
    missing = ~np.isfinite(sky.xyz_m[..., 0]).all(1)
    assert missing[:10].all() and not missing[10:].any()  # G05 from 30 min on
    assert (n_usable[:13] == 4).all() and (n_usable[13:] == 0).all()
