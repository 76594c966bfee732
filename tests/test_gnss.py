"""Multi-GNSS orbits against independent truths: the CODE MGEX precise orbit of the day for
every constellation's broadcast records, the published BeiDou GEO slot, the GLONASS ICD's
worked example; RINEX 3 and 4 and gzip alike; the errors a user meets."""

import gzip

import numpy as np
import pytest

from stages.frames import ecef_to_geodetic
from stages.sky import (
    CONSTELLATIONS,
    EphemerisError,
    integrate_state,
    kepler_position_ecef,
    load_ephemeris,
    utc_from_gps_seconds,
)
from stages.sky.timescales import BDT_WEEK0_GPS_WEEK, GPST_MINUS_BDT_S, WEEK_S
from tests.conftest import ROOT, shared_file
from tests.sp3 import read_sp3

MOJN = "gnss/MOJN00DNK_R_20201770000_01D_MN.rnx.gz"
MOJN_SP3 = "gnss/COD0MGXFIN_20201770000_01D_05M_ORB.SP3"
DEMO_TLE = ROOT / "data/ephemeris/gnss_tle_20201201.txt"


@pytest.fixture(scope="module")
def mojn():
    return load_ephemeris(shared_file(MOJN))


def _errors_by_system(eph, sp3_path, step=6):
    """3-D broadcast − precise distances (m) per system, every ``step``-th SP3 epoch."""
    t_gps, truth = read_sp3(sp3_path)
    ids, xyz = eph.positions_ecef(utc_from_gps_seconds(t_gps[::step]))
    out = {}
    for j, sat in enumerate(ids):
        if sat in truth:
            d = np.linalg.norm(xyz[:, j] - truth[sat][::step], axis=1)
            out.setdefault(sat[0], []).append(d[np.isfinite(d)])
    return {s: np.concatenate(v) for s, v in out.items()}


def test_a_real_mixed_file_holds_every_constellation(mojn):
    """MOJN's 2020-06-25 file: GPS 31, GLONASS 23, Galileo 24, BeiDou 29, QZSS 3 satellites
    (shared/data/README.md), SBAS records read past and counted."""
    counts = {s: sum(i[0] == s for i in mojn.ids) for s in "GRECJ"}
    assert counts == {"G": 31, "R": 23, "E": 24, "C": 29, "J": 3}
    assert mojn.skipped_systems == {"S": 2168}
    assert "2168 S (SBAS)" in mojn.systems_summary()


def test_broadcast_orbits_of_every_constellation_against_the_precise_orbit(mojn):
    """Medians of 1–3 m for G, E, C (MEO/IGSO) and J, a few metres for R (the issue's and
    shared/data's expectation; SP3 is the centre of mass, broadcast orbits mostly the antenna
    phase centre)."""
    err = _errors_by_system(mojn, shared_file(MOJN_SP3))
    bounds = {"G": (2.0, 4.0), "E": (2.0, 10.0), "C": (3.0, 8.0), "J": (3.0, 5.0),
              "R": (5.0, 8.0)}  # (median, 95th percentile) in metres
    for system, (median, p95) in bounds.items():
        e = err[system]
        assert len(e) > 40, system
        assert np.median(e) < median and np.percentile(e, 95) < p95, (
            system, np.median(e), np.percentile(e, 95))
        print(f"{system}: n={len(e)} median {np.median(e):.2f} m, p95 "
              f"{np.percentile(e, 95):.2f} m")
    assert np.median(err["G"]) > 0.3  # broadcast, not a copy of the precise orbit


def test_beidou_geo_stays_on_its_slot_and_needs_the_icd_rotation(mojn):
    """C05 is the GEO at 58.75° E (BDS GEO slots, CSNO); broadcast in the ICD's inclined GEO
    frame, it stays within 1° of that longitude and 2° of the equator all day only with the
    R_X(−5°) rotation of BDS-SIS-ICD-B1I 3.0 §5.2.4.12."""
    times = np.datetime64("2020-06-25T00:00", "ns") + np.arange(0, 86400, 600) * np.int64(10**9)
    ids, xyz = mojn.positions_ecef(times)
    lat, lon, h = ecef_to_geodetic(xyz[:, ids.index("C05")])
    ok = np.isfinite(lat)
    assert ok.sum() > 100
    assert np.all(np.abs(lon[ok] - 58.75) < 1.0) and np.all(np.abs(lat[ok]) < 2.0)
    assert np.all(np.abs(h[ok] / 1e3 - 35786) < 50)  # geostationary height
    kep = mojn.parts[0]
    rec = np.flatnonzero(np.array(kep.ids)[kep.prn_index] == "C05")
    assert kep.geo[rec].all() and not kep.geo[np.array(kep.ids)[kep.prn_index] == "C06"].any()
    dt = np.arange(-7200.0, 7200.0, 600.0)
    r = np.repeat(rec[:1], len(dt))
    unrotated = kepler_position_ecef(kep.elements[r], dt, kep.gm_m3_s2[r],
                                     kep.omega_e_rad_s[r], False)
    assert np.abs(ecef_to_geodetic(unrotated)[0]).max() > 3.0  # the test tells them apart


def test_glonass_integration_matches_the_icd_worked_example():
    """GLONASS CDMA ICD (2016) Appendix J.2, the simplified algorithm: from t_b = 11700 s to
    t_i = 12300 s the position goes to (7523.174853, −10506.962176, 21999.239866) km,
    published to the millimetre. Its published velocity (0.95012609, 2.85568710, 1.04068137)
    km/s lacks the luni-solar term the position includes: it differs from ours by exactly the
    broadcast acceleration × 600 s."""
    state = np.array([[7003.008789, -12206.626953, 21280.765625,
                       0.7835417, 2.8042530, 1.3525150]]) * 1e3
    acc = np.array([[0.0, 1.7e-9, -5.41e-9]]) * 1e3
    got = integrate_state(state, acc, np.array([600.0]))[0]
    np.testing.assert_allclose(got[:3] / 1e3, [7523.174853, -10506.962176, 21999.239866],
                               atol=2e-6)  # 2 mm
    icd_v = np.array([0.95012609, 2.85568710, 1.04068137])
    np.testing.assert_allclose(got[3:] / 1e3 - icd_v, acc[0] / 1e3 * 600.0, atol=2e-8)
    back = integrate_state(got[None], acc, np.array([-600.0]))[0]
    np.testing.assert_allclose(back, state[0], atol=1e-3)  # integrates backwards too


def test_gzip_and_plain_files_give_the_same_orbits(tmp_path, mojn):
    plain = tmp_path / "MOJN.rnx"
    plain.write_bytes(gzip.decompress(shared_file(MOJN).read_bytes()))
    t = np.array(["2020-06-25T12:00"], dtype="datetime64[ns]")
    ids, a = mojn.positions_ecef(t)
    ids2, b = load_ephemeris(plain).positions_ecef(t)
    assert ids == ids2
    np.testing.assert_array_equal(a, b)


def _mojn_lines():
    return gzip.decompress(shared_file(MOJN).read_bytes()).decode().splitlines()


def _first_record(lines, sat, size):
    i = next(k for k, ln in enumerate(lines) if ln.startswith(sat + " "))
    return lines[i:i + size]


def _v4_file(tmp_path, blocks):
    head = [f"{'4.00':>9}{'':11}{'NAVIGATION DATA':20}{'MIXED':20}RINEX VERSION / TYPE",
            "".ljust(60) + "END OF HEADER"]
    body = []
    for kind, rec in blocks:
        body += [f"> {kind}"] + rec
    p = tmp_path / "v4.rnx"
    p.write_text("\n".join(head + body) + "\n")
    return p


def test_rinex4_records_read_as_their_rinex3_twins(tmp_path):
    lines = _mojn_lines()
    g, r, e = (_first_record(lines, "G01", 8), _first_record(lines, "R01", 5),
               _first_record(lines, "E01", 8))
    sto = ["    G01 2020 06 25 00 00 00 GPUT       SBAS", "    " + " 1.0e+00" * 4]
    cnav = ["G02" + g[0][3:]] + g[1:] + [g[1]]  # a CNAV record (9 lines): read past
    path = _v4_file(tmp_path, [("EPH G01 LNAV", g), ("STO G01 GPUT", sto), ("EPH R01 FDMA", r),
                               ("EPH E01 INAV", e), ("EPH G02 CNAV", cnav)])
    v4 = load_ephemeris(path)
    assert v4.ids == ["E01", "G01", "R01"] and v4.skipped["message_CNAV"] == 1
    v3 = tmp_path / "v3.rnx"
    v3.write_text("\n".join(lines[:next(k for k, ln in enumerate(lines)
                                       if "END OF HEADER" in ln) + 1] + g + r + e) + "\n")
    t = utc_from_gps_seconds(np.array([v4.parts[0].toe_gps_s[0]]))
    np.testing.assert_array_equal(v4.positions_ecef(t)[1], load_ephemeris(v3).positions_ecef(t)[1])


def test_galileo_keeps_the_inav_record_of_a_toe_and_an_fnav_one_only_alone(tmp_path):
    lines = _mojn_lines()
    header = lines[:next(k for k, ln in enumerate(lines) if "END OF HEADER" in ln) + 1]
    recs = [lines[k:k + 8] for k, ln in enumerate(lines) if ln.startswith("E01 ")]
    sources = [int(float(r[5][23:42].replace("D", "E"))) for r in recs]
    inav = next(r for r, s in zip(recs, sources, strict=True) if s & 0b101)
    fnav = next(r for r, s in zip(recs, sources, strict=True) if s & 0b10 and not s & 0b101)
    p = tmp_path / "e.rnx"
    shifted = list(fnav)  # the F/NAV record moved to the I/NAV record's toe, M0 changed
    shifted[3] = inav[3]
    shifted[1] = shifted[1][:61] + f"{1.0:19.12e}".replace("e", "D")
    p.write_text("\n".join(header + shifted + inav) + "\n")
    eph = load_ephemeris(p)
    assert len(eph.toe_gps_s) == 1 and eph.skipped["same_satellite_and_time"] == 1
    assert eph.elements[0, 5] != pytest.approx(1.0)  # M0 of the I/NAV record
    p.write_text("\n".join(header + fnav) + "\n")
    assert len(load_ephemeris(p).toe_gps_s) == 1  # an F/NAV record alone is used


def test_beidou_toe_is_bdt_converted_to_gps_time(mojn):
    kep = mojn.parts[0]
    lines = _mojn_lines()
    rec = _first_record(lines, "C06", 8)
    toe = float(rec[3][4:23].replace("D", "E"))
    week = float(rec[5][42:61].replace("D", "E"))
    sat = np.array(kep.ids)[kep.prn_index] == "C06"
    expected = (week + BDT_WEEK0_GPS_WEEK) * WEEK_S + toe + GPST_MINUS_BDT_S
    assert expected in kep.toe_gps_s[sat]
    assert BDT_WEEK0_GPS_WEEK == 1356 and GPST_MINUS_BDT_S == 14.0  # BDS-SIS-ICD-B1I §5.1.2


def test_bad_records_name_the_file_and_line(tmp_path):
    lines = _mojn_lines()
    header = lines[:next(k for k, ln in enumerate(lines) if "END OF HEADER" in ln) + 1]
    g = _first_record(lines, "G01", 8)
    p = tmp_path / "x.rnx"
    p.write_text("\n".join(header + ["X01" + g[0][3:]] + g[1:]) + "\n")
    with pytest.raises(EphemerisError, match=rf"x\.rnx: line {len(header) + 1}: record of "
                                             r"system 'X', which the reader does not know"):
        load_ephemeris(p)
    r = _first_record(lines, "R01", 5)
    r[2] = r[2][:61] + " " * 19  # BROADCAST ORBIT - 2, field 4: the frequency channel
    p.write_text("\n".join(header + r) + "\n")
    with pytest.raises(EphemerisError, match=r"x\.rnx: line \d+: GLONASS record of R01 has no "
                                             r"frequency channel"):
        load_ephemeris(p)
    p.write_text("\n".join(header + g) + "\n")
    with pytest.raises(EphemerisError, match=r"x\.rnx: no usable record of Galileo \(E\), "
                                             r"which gnss.constellations asks for \(the file has "
                                             r"G\)"):
        load_ephemeris(p, ["G", "E"])


def test_the_demo_tle_set_has_every_constellation_in_its_own_orbit_ranges():
    """126 satellites marked OK in RTKLIB's TLE_GNSS_SATNO.txt 1.19; each in its class:
    Galileo 1.70 rev/day, BeiDou MEO 1.86, GLONASS 2.13, IGSO/GEO 1.0 — which GPS's range
    (1.9–2.1) would drop."""
    eph = load_ephemeris(DEMO_TLE)
    counts = {s: sum(i[0] == s for i in eph.ids) for s in "GRECJ"}
    assert counts == {"G": 30, "R": 24, "E": 24, "C": 44, "J": 4}
    rev = {i: s.no_kozai * 1440 / (2 * np.pi) for i, s in zip(eph.ids, eph.satrecs,
                                                               strict=True)}
    assert 1.69 < rev["E11"] < 1.71 and 1.85 < rev["C23"] < 1.87 and 2.12 < rev["R07"] < 2.14
    assert 0.99 < rev["J02"] < 1.01 and 0.99 < rev["C01"] < 1.01
    gps = CONSTELLATIONS["G"]
    dropped = [i for i, s in zip(eph.ids, eph.satrecs, strict=True)
               if not gps.physical_tle(rev[i], s.ecco, np.degrees(s.inclo))]
    assert len(dropped) == 126 - 30 and not [i for i in dropped if i[0] == "G"]
    only_gps = load_ephemeris(DEMO_TLE, ["G"])
    assert only_gps.ids == [i for i in eph.ids if i[0] == "G"]
    assert only_gps.skipped_systems == {"C": 44, "E": 24, "J": 4, "R": 24}


def test_a_catalogue_without_ids_takes_them_from_a_satno_map(tmp_path):
    lines = DEMO_TLE.read_text().splitlines()
    sets = [lines[k:k + 3] for k in range(0, len(lines), 3)]
    picked = [s for s in sets if s[0].split()[1] in ("E11", "R07", "C23", "G05")]
    catalogue = tmp_path / "full.txt"  # names as CelesTrak writes them: no system letter
    catalogue.write_text("\n".join(f"SATELLITE {k}\n{s[1]}\n{s[2]}"
                                   for k, s in enumerate(picked)) + "\n")
    satno = tmp_path / "satno.txt"
    satno.write_text("# id  NORAD   designator\n#G04 10684U 78020A # retired\n" + "".join(
        f"{s[0].split()[1]}  {s[1][2:7]}U  00000A  # OK\n" for s in picked))
    eph = load_ephemeris(catalogue, satno_map=satno)
    assert eph.ids == ["C23", "E11", "G05", "R07"]
    with pytest.raises(EphemerisError, match="no usable record"):
        load_ephemeris(catalogue)
