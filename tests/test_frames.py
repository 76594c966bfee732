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
    np.testing.assert_allclose(e, e_ref, atol=1e-3)
    np.testing.assert_allclose(n, n_ref, atol=1e-3)
    lo2, la2 = frame.map_lonlat(e, n)
    np.testing.assert_allclose(lo2, lon, atol=1e-9)
    np.testing.assert_allclose(la2, lat, atol=1e-9)


def test_azel_unit_roundtrip():
    az, el = np.array([0.0, 90.0, 225.0, 359.0]), np.array([5.0, 45.0, 89.0, 30.0])
    a2, e2 = azel_from_enu(unit_from_azel(az, el))
    np.testing.assert_allclose(a2, az, atol=1e-9)
    np.testing.assert_allclose(e2, el, atol=1e-9)
    # due east at the horizon
    np.testing.assert_allclose(unit_from_azel(90.0, 0.0), [1, 0, 0], atol=1e-12)
