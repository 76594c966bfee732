import numpy as np
import pytest

from stages.frames import EnuFrame, ecef_to_geodetic
from stages.sky import (
    EphemerisError,
    gmst_rad,
    gps_seconds,
    load_ephemeris,
    sky_window,
    utc_from_gps_seconds,
)
from tests.conftest import ROOT, shared_file
from tests.sp3 import read_sp3

DEMO_TLE = ROOT / "data/ephemeris/gnss_tle_20201201.txt"


def _orbit_errors_m(nav: str, sp3: str) -> np.ndarray:
    eph = load_ephemeris(shared_file(nav))
    t_gps, truth = read_sp3(shared_file(sp3))
    ids, xyz = eph.positions_ecef(utc_from_gps_seconds(t_gps))
    err = [np.linalg.norm(xyz[:, j] - truth[p], axis=1) for j, p in enumerate(ids) if p in truth]
    err = np.concatenate(err)
    return err[np.isfinite(err)]


def test_rinex2_broadcast_against_precise_orbits():
    err = _orbit_errors_m("gnss/brdc1180.21n", "gnss/COD0MGXFIN_20211180000_01D_05M_ORB.SP3")
    assert len(err) > 2000  # 32 PRNs × 6 h at 5 min, wherever a record is valid
    assert np.median(err) < 3.0 and np.percentile(err, 99) < 6.0
    print(f"RINEX 2 vs SP3: n={len(err)} median {np.median(err):.2f} m, "
          f"p99 {np.percentile(err, 99):.2f} m")


def test_rinex3_mixed_file_against_precise_orbits():
    eph = load_ephemeris(shared_file("gnss/BRDC00IGS_R_20201360000_01D_MN.rnx"), "G")
    assert eph.skipped_systems["R"] > 0 and len(eph.toe_gps_s) == 26
    err = _orbit_errors_m("gnss/BRDC00IGS_R_20201360000_01D_MN.rnx",
                          "gnss/COD0MGXFIN_20201360000_01D_05M_ORB.SP3")
    assert len(err) > 20
    assert np.median(err) < 3.0 and np.percentile(err, 99) < 6.0


def test_time_scales():
    t = np.array(["2017-01-01T00:00:00", "2016-12-31T23:59:59", "1980-01-06T00:00:00"],
                 dtype="datetime64[ns]")
    g = gps_seconds(t)
    # 2017-01-01 is GPS week 1930 day 0, with 18 leap seconds; a second earlier only 17 applied
    assert g[0] == 1930 * 604800 + 18 and g[1] == 1930 * 604800 - 1 + 17 and g[2] == 0
    np.testing.assert_array_equal(utc_from_gps_seconds(g), t)


def test_gmst_published_values():
    # Meeus, Astronomical Algorithms, ex. 12.a: 1987-04-10 0h UT → 13h10m46.3668s
    jd = np.array([2446895.5])
    assert np.degrees(gmst_rad(jd, np.zeros(1)))[0] == pytest.approx(197.693195, abs=1e-5)
    assert np.degrees(gmst_rad(np.array([2451545.0]), np.zeros(1)))[0] == pytest.approx(
        280.46061837, abs=1e-6)


def test_demo_tle_orbits():
    eph = load_ephemeris(DEMO_TLE, ["G"])
    assert len(eph.ids) >= 24 and all(i.startswith("G") for i in eph.ids)
    period_min = np.array([2 * np.pi / s.no_kozai for s in eph.satrecs])  # rad/min
    assert np.all((period_min > 717) & (period_min < 719))
    times = np.datetime64("2020-12-01T00:00", "ns") + np.arange(0, 720 * 60, 300) * np.int64(
        10**9)
    _, xyz = eph.positions_ecef(times)
    _, _, h = ecef_to_geodetic(xyz)
    mean_alt_km = np.nanmean(h, axis=0) / 1e3  # over one orbit
    assert np.all((mean_alt_km > 20000) & (mean_alt_km < 20400))


def test_tle_has_no_common_epoch_with_the_shared_rinex_files():
    """The demo TLE (2020-12-01) and the shared RINEX files (2020-05-15, 2021-04-28) are months
    apart, so no like-for-like TLE vs broadcast comparison exists: the request is refused."""
    eph = load_ephemeris(DEMO_TLE)
    with pytest.raises(EphemerisError, match=r"covers 2020-11-\d\dT.*\.\.2020-12-\d\dT"):
        eph.check_covers(np.array(["2021-04-28T20:00"], dtype="datetime64[ns]"))


def test_yuma_almanac_agrees_with_broadcast(tmp_path):
    """A YUMA almanac written from one broadcast record propagates to within 5 km of it."""
    eph = load_ephemeris(shared_file("gnss/brdc1180.21n"))
    r = 0
    el = dict(zip(("sqrt_a", "e", "i0", "omega0", "omega", "m0"), eph.elements[r, :6],
                  strict=True))
    week = int(eph.toe_gps_s[r] // 604800)
    prn = eph.ids[eph.prn_index[r]]
    text = (f"******** Week {week % 1024} almanac for PRN-{prn[1:]} ********\n"
            f"ID:                         {prn[1:]}\nHealth:                     000\n"
            f"Eccentricity:               {el['e']:.10E}\n"
            f"Time of Applicability(s):  {eph.elements[r, 15]:.4f}\n"
            f"Orbital Inclination(rad):   {el['i0']:.10f}\n"
            f"Rate of Right Ascen(r/s):  {eph.elements[r, 7]:.10E}\n"
            f"SQRT(A)  (m 1/2):           {el['sqrt_a']:.6f}\n"
            f"Right Ascen at Week(rad):  {el['omega0']:.10E}\n"
            f"Argument of Perigee(rad):   {el['omega']:.10f}\n"
            f"Mean Anom(rad):             {el['m0']:.10E}\n"
            "Af0(s):                     0.0\nAf1(s/s):                   0.0\n"
            f"week:                        {week % 1024}\n\n")
    p = tmp_path / "almanac.alm"
    p.write_text(text)
    alm = load_ephemeris(p)
    assert alm.ids == [prn]
    times = utc_from_gps_seconds(eph.toe_gps_s[r] + np.arange(-3600, 3601, 600.0))
    _, ref = eph.positions_ecef(times)
    _, got = alm.positions_ecef(times)
    j = eph.ids.index(prn)
    d = np.linalg.norm(got[:, 0] - ref[:, j], axis=1)
    assert np.all(d < 5e3), d


def test_corrupt_record_is_skipped_and_counted(tmp_path):
    lines = shared_file("gnss/brdc1180.21n").read_text().splitlines()
    body = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    lines[body + 3] = lines[body + 3][:3] + "garbage" + lines[body + 3][10:]
    p = tmp_path / "bad.21n"
    p.write_text("\n".join(lines) + "\n")
    eph = load_ephemeris(p)
    assert eph.skipped["corrupt"] == 1 and len(eph.toe_gps_s) == 104


def test_not_an_ephemeris(tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("hello\nworld\n")
    with pytest.raises(EphemerisError, match=r"notes.txt: not a GNSS ephemeris \(expected a "
                                             r"RINEX 2/3/4 navigation file \(plain or \.gz\), "
                                             r"a TLE set or a YUMA almanac\)"):
        load_ephemeris(p)


def test_sky_window_and_departure_outside():
    eph = load_ephemeris(DEMO_TLE)
    frame = EnuFrame(60.1716, 24.9443)
    sky = sky_window(eph, frame, "2020-12-01T16:23:00Z", 1800, 30, 5.0)
    assert sky.xyz_m.shape == (61, len(eph.ids), 3)
    assert np.all(sky.usable.sum(axis=1) >= 6)
    assert np.all(sky.el_deg[sky.usable] >= 5.0)
    with pytest.raises(EphemerisError, match="outside the ephemeris, which covers"):
        sky_window(eph, frame, "2021-06-01T00:00:00Z", 1800, 30, 5.0)
