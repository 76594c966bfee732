"""Geodetic, ECEF and local East-North-Up frames, and the physical constants they share.

All functions are vectorised over leading array dimensions; angles in degrees at the edges
(``_deg``), metres everywhere (``_m``). WGS-84 constants from NIMA TR8350.2 Table 3.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# WGS-84 (NIMA TR8350.2 Table 3.1) and IS-GPS-200 constants
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
GM_M3_S2 = 3.986005e14  # IS-GPS-200 Table 20-IV, mu
OMEGA_E_RAD_S = 7.2921151467e-5  # IS-GPS-200 Table 20-IV, Earth rotation rate
C_M_S = 299792458.0  # speed of light
F_L1_HZ = 1575.42e6


def geodetic_to_ecef(lat_deg, lon_deg, h_m=0.0) -> np.ndarray:
    """ECEF position of geodetic coordinates (NIMA TR8350.2 eq. 4-14).

    Parameters
    ----------
    lat_deg, lon_deg : array_like
        WGS-84 geodetic latitude and longitude, degrees.
    h_m : array_like
        Ellipsoidal height, m.

    Returns
    -------
    ndarray [..., 3]
        ECEF x, y, z (m), the broadcast shape of the inputs.
    """
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    h = np.asarray(h_m, dtype=float)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geodetic coordinates of ECEF points, by Bowring's iteration (< 1 mm).

    Parameters
    ----------
    xyz_m : array_like [..., 3]
        ECEF positions, m.

    Returns
    -------
    (lat_deg, lon_deg, h_m) : tuple of ndarray [...]
        WGS-84 latitude, longitude (degrees) and ellipsoidal height (m).
    """
    xyz = np.asarray(xyz_m, dtype=float)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(5):
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    h = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), h


def enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rotation from ECEF to the local East-North-Up frame at a point.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude and longitude of the frame origin, degrees.

    Returns
    -------
    ndarray [3, 3]
        Rows are the E, N, U unit vectors in ECEF (``enu = R @ (xyz − origin)``).
    """
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


@dataclass(frozen=True)
class EnuFrame:
    """A local East-North-Up frame with its origin on the WGS-84 ellipsoid."""

    lat0_deg: float
    lon0_deg: float
    h0_m: float = 0.0

    @property
    def origin_ecef_m(self) -> np.ndarray:
        """ECEF position [3] (m) of the frame origin."""
        return geodetic_to_ecef(self.lat0_deg, self.lon0_deg, self.h0_m)

    def ecef_to_enu(self, xyz_m) -> np.ndarray:
        """ENU coordinates [..., 3] of ECEF points [..., 3]."""
        d = np.asarray(xyz_m, dtype=float) - self.origin_ecef_m
        return d @ enu_rotation(self.lat0_deg, self.lon0_deg).T

    def enu_to_ecef(self, enu_m) -> np.ndarray:
        """ECEF coordinates [..., 3] of ENU points [..., 3]."""
        r = enu_rotation(self.lat0_deg, self.lon0_deg)
        return np.asarray(enu_m, dtype=float) @ r + self.origin_ecef_m

    def geodetic_to_enu(self, lat_deg, lon_deg, h_m=0.0) -> np.ndarray:
        """ENU coordinates [..., 3] (m) of geodetic points (degrees, ellipsoidal m)."""
        return self.ecef_to_enu(geodetic_to_ecef(lat_deg, lon_deg, h_m))

    def enu_to_geodetic(self, enu_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lat_deg, lon_deg, h_m) of ENU points [..., 3] (m)."""
        return ecef_to_geodetic(self.enu_to_ecef(enu_m))

    def map_en(self, lon_deg, lat_deg) -> tuple[np.ndarray, np.ndarray]:
        """Map coordinates (east_m, north_m) of ground points; a shapely ``transform`` callable.

        The map is the ENU east/north of the point on the ellipsoid (h = 0); the dropped up
        component is the Earth's curvature, d²/2R (0.08 m at 1 km).
        """
        enu = self.geodetic_to_enu(lat_deg, lon_deg, 0.0)
        return enu[..., 0], enu[..., 1]

    def map_lonlat(self, east_m, north_m) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`map_en`: (lon_deg, lat_deg) of map coordinates, on the ellipsoid."""
        e = np.asarray(east_m, dtype=float)
        n = np.asarray(north_m, dtype=float)
        # the map point is the ENU point lying on the ellipsoid: iterate on its up component
        u = np.zeros_like(e)
        for _ in range(3):
            lat, lon, h = self.enu_to_geodetic(np.stack([e, n, u], axis=-1))
            u = u - h
        return lon, lat


def azel_from_enu(enu_m) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth and elevation of ENU direction vectors.

    Parameters
    ----------
    enu_m : array_like [..., 3]
        Vectors in the local frame (any length; m for positions).

    Returns
    -------
    (az_deg, el_deg) : tuple of ndarray [...]
        Azimuth clockwise from north in [0, 360), elevation above the horizontal, degrees.
    """
    v = np.asarray(enu_m, dtype=float)
    az = np.degrees(np.arctan2(v[..., 0], v[..., 1])) % 360.0
    el = np.degrees(np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1])))
    return az, el


def unit_from_azel(az_deg, el_deg) -> np.ndarray:
    """ENU unit vectors toward azimuth/elevation directions (inverse of :func:`azel_from_enu`).

    Parameters
    ----------
    az_deg, el_deg : array_like
        Azimuth clockwise from north and elevation, degrees; broadcast together.

    Returns
    -------
    ndarray [..., 3]
        (E, N, U) = (cos el sin az, cos el cos az, sin el).
    """
    az, el = np.radians(az_deg), np.radians(el_deg)
    az, el = np.broadcast_arrays(az, el)
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
