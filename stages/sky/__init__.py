"""GNSS satellite positions: GPS, Galileo, BeiDou, GLONASS and QZSS from RINEX 2/3/4
navigation files, TLE sets and YUMA almanacs, and the sky they make over a departure window.

- :mod:`~stages.sky.constellations` the constellations as data (ICD constants, validity,
  orbit ranges);
- :mod:`~stages.sky.timescales` UTC, GPS time, BDT and GLONASS time;
- :mod:`~stages.sky.ephemeris` the :class:`Ephemeris` interface and broadcast Kepler records;
- :mod:`~stages.sky.glonass` GLONASS state vectors integrated by RK4;
- :mod:`~stages.sky.rinex`, :mod:`~stages.sky.tle`, :mod:`~stages.sky.yuma` the readers,
  :func:`load_ephemeris` the entry point;
- :mod:`~stages.sky.window` the :class:`Sky` over the window and its plot.
"""

from stages.sky.constellations import CONSTELLATIONS, SYSTEMS, Constellation, check_systems
from stages.sky.ephemeris import (
    KEPLER_FIELDS,
    Ephemeris,
    EphemerisError,
    KeplerEphemeris,
    MultiEphemeris,
    kepler_position_ecef,
)
from stages.sky.glonass import GlonassEphemeris, integrate_state, l1of_carrier_hz
from stages.sky.load import load_ephemeris
from stages.sky.timescales import (
    GPS_EPOCH,
    WEEK_S,
    civil_gps_seconds,
    gps_minus_utc_s,
    gps_seconds,
    utc_from_gps_seconds,
    utc_instant,
)
from stages.sky.tle import TLE_VALID_DAYS, TleEphemeris, gmst_rad
from stages.sky.window import MIN_SATELLITES, Sky, plot_sky, sky_window

DEFAULT_FIT_INTERVAL_H = CONSTELLATIONS["G"].fit_interval_h  # IS-GPS-200 20.3.4.4

__all__ = [
    "CONSTELLATIONS", "DEFAULT_FIT_INTERVAL_H", "GPS_EPOCH", "KEPLER_FIELDS", "MIN_SATELLITES",
    "SYSTEMS", "TLE_VALID_DAYS", "WEEK_S", "Constellation", "Ephemeris", "EphemerisError",
    "GlonassEphemeris", "KeplerEphemeris", "MultiEphemeris", "Sky", "TleEphemeris",
    "check_systems", "civil_gps_seconds", "gmst_rad", "gps_minus_utc_s", "gps_seconds",
    "integrate_state", "kepler_position_ecef", "l1of_carrier_hz", "load_ephemeris",
    "plot_sky", "sky_window", "utc_from_gps_seconds", "utc_instant",
]
