import numpy as np
import pyproj

from stages.city import map_proj_string
from stages.frames import (
    EnuFrame,
    azel_from_enu,
    ecef_to_geodetic,
    geodetic_to_ecef,
    unit_from_azel,
)


def test_geodetic_roundtrip():
    rng = np.random.default_rng(1)
    lat, lon = rng.uniform(-89, 89, 200), rng.uniform(-180, 180, 200)
    h = rng.uniform(-100, 2e7, 200)
    la, lo, hh = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h))
    np.testing.assert_allclose(la, lat, atol=1e-9)
    np.testing.assert_allclose(lo, lon, atol=1e-9)
    np.testing.assert_allclose(hh, h, atol=1e-4)


def test_ecef_matches_pyproj():
    t = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    x, y, z = t.transform(24.94, 60.17, 35.0)
    np.testing.assert_allclose(geodetic_to_ecef(60.17, 24.94, 35.0), [x, y, z], atol=1e-6)


def test_map_equals_proj_orthographic():
    """The ENU map of ground points is PROJ's ellipsoidal orthographic projection."""
    frame = EnuFrame(60.1716, 24.9443)
    rng = np.random.default_rng(2)
    lon, lat = 24.9443 + rng.uniform(-0.05, 0.05, 100), 60.1716 + rng.uniform(-0.03, 0.03, 100)
    t = pyproj.Transformer.from_crs("EPSG:4326", map_proj_string(frame), always_xy=True)
    e_ref, n_ref = t.transform(lon, lat)
    e, n = frame.map_en(lon, lat)
    np.testing.assert_allclose(e, e_ref, atol=1e-6)  # both exact: they agree to nm
    np.testing.assert_allclose(n, n_ref, atol=1e-6)
    lo2, la2 = frame.map_lonlat(e, n)
    np.testing.assert_allclose(lo2, lon, atol=1e-12)  # 0.1 µm
    np.testing.assert_allclose(la2, lat, atol=1e-12)


def test_azel_unit_roundtrip():
    az, el = np.array([0.0, 90.0, 225.0, 359.0]), np.array([5.0, 45.0, 89.0, 30.0])
    a2, e2 = azel_from_enu(unit_from_azel(az, el))
    np.testing.assert_allclose(a2, az, atol=1e-9)
    np.testing.assert_allclose(e2, el, atol=1e-9)
    # due east at the horizon
    np.testing.assert_allclose(unit_from_azel(90.0, 0.0), [1, 0, 0], atol=1e-12)


def test_defaults_are_the_ellipsoid_and_heights_move_up():
    """h = 0 is the ellipsoid: (0°, 0°) is (a, 0, 0) and the pole is at b = a √(1 − e²)
    (NIMA TR8350.2); a point h above the origin is h up in the ENU frame."""
    from stages.frames import WGS84_A_M, WGS84_E2

    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0), [WGS84_A_M, 0, 0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0)[2], WGS84_A_M * np.sqrt(1 - WGS84_E2),
                               rtol=1e-15)
    frame = EnuFrame(60.1716, 24.9443, 12.0)
    np.testing.assert_allclose(frame.geodetic_to_enu(60.1716, 24.9443), [0, 0, -12.0],
                               atol=1e-8)
    np.testing.assert_allclose(frame.geodetic_to_enu(60.1716, 24.9443, 112.0), [0, 0, 100.0],
                               atol=1e-8)


def test_map_on_the_equator_by_hand():
    """From (0°, 0°), the ground point Δ east on the equator is at ECEF (a cos Δ, a sin Δ, 0):
    map east = a sin Δ, north 0; and back."""
    from stages.frames import WGS84_A_M

    frame = EnuFrame(0.0, 0.0)
    d = np.array([0.01, 0.1, 0.5])
    e, n = frame.map_en(d, np.zeros(3))
    np.testing.assert_allclose(e, WGS84_A_M * np.sin(np.radians(d)), rtol=1e-14)
    np.testing.assert_allclose(n, 0.0, atol=1e-9)
    lon, lat = frame.map_lonlat(e, n)
    np.testing.assert_allclose(lon, d, atol=1e-12)
    np.testing.assert_allclose(lat, 0.0, atol=1e-12)
