"""The sky over the departure window: positions, az/el and usability of every satellite."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.frames import EnuFrame, azel_from_enu
from stages.sky.constellations import CONSTELLATIONS
from stages.sky.ephemeris import Ephemeris, EphemerisError
from stages.sky.timescales import utc_instant


@dataclass
class Sky:
    """Satellites over the departure window, seen from the area centre.

    ``times_utc`` datetime64[ns][T]; ``ids`` [S]; ``xyz_m`` float64[T, S, 3] (ECEF);
    ``az_deg``, ``el_deg`` float64[T, S]; ``usable`` bool[T, S] (position known, above mask).
    """

    times_utc: np.ndarray
    ids: list[str]
    xyz_m: np.ndarray
    az_deg: np.ndarray
    el_deg: np.ndarray
    usable: np.ndarray

    @property
    def systems(self) -> np.ndarray:
        """System letter of each satellite [S] ("G", "E", …)."""
        return np.array([i[0] for i in self.ids], dtype="<U1")

    @property
    def without_orbit(self) -> list[str]:
        """Satellites of the file with no valid orbit at some epoch of the window."""
        gap = ~np.isfinite(self.xyz_m[..., 0]).all(axis=0)
        return [i for i, g in zip(self.ids, gap, strict=True) if g]


MIN_SATELLITES = 4  # unknowns of a single-constellation fix (E, N, U, clock)


def sky_window(eph: Ephemeris, frame: EnuFrame, departure_utc, window_s: float,
               step_s: float, el_mask_deg: float) -> Sky:
    """Positions and az/el of every satellite at ``departure + k·step`` for k·step ≤ window.

    Parameters
    ----------
    eph : Ephemeris
        From :func:`load_ephemeris`.
    frame : EnuFrame
        Local frame whose origin is the viewpoint (the area centre).
    departure_utc : str or datetime64
        First epoch (ISO-8601 UTC).
    window_s, step_s : float
        Window length and epoch step, s.
    el_mask_deg : float
        Elevation mask, degrees.

    Returns
    -------
    Sky
        ``times_utc`` [T], ``ids`` [S], ``xyz_m`` [T, S, 3], ``az_deg``, ``el_deg``, ``usable``
        [T, S] (healthy, positioned and above the mask).

    Raises
    ------
    EphemerisError
        The window falls outside every record's validity (the message names the covered
        span), or at some epoch fewer than 4 satellites are usable while satellites of the file
        lack an orbit then (the message names the epoch and the satellites).
    """
    t0 = utc_instant(departure_utc)
    times = t0 + (np.arange(0.0, window_s + 1e-9, step_s) * 1e9).astype("timedelta64[ns]")
    eph.check_covers(times)
    ids, xyz = eph.positions_ecef(times)
    lo, hi = eph.span_utc()
    if np.isnan(xyz).all():
        raise EphemerisError(f"{eph.source}: no satellite position for {times[0]}..{times[-1]}"
                             f" UTC (records cover {lo}..{hi})")
    positioned = np.isfinite(xyz[..., 0])
    az, el = np.full(positioned.shape, np.nan), np.full(positioned.shape, np.nan)
    az[positioned], el[positioned] = azel_from_enu(frame.ecef_to_enu(xyz[positioned]))
    usable = positioned & (el >= el_mask_deg)
    short = np.flatnonzero((usable.sum(axis=1) < MIN_SATELLITES) & ~positioned.all(axis=1))
    if len(short):
        t = short[0]
        gaps = [i for i, ok in zip(ids, positioned[t], strict=True) if not ok]
        raise EphemerisError(
            f"{eph.source}: at {str(times[t])[:19]} UTC only {int(usable[t].sum())} satellites "
            f"are usable, and {len(gaps)} of the file have no valid orbit then "
            f"({', '.join(gaps[:8])}{', …' if len(gaps) > 8 else ''}); the records cover "
            f"{str(lo)[:19]}..{str(hi)[:19]} UTC as a whole")
    return Sky(times, ids, xyz, az, el, usable)


# one colour per constellation (matplotlib's tab10), so a crowded multi-GNSS sky stays legible
SYSTEM_COLOURS = {"G": "tab:blue", "E": "tab:orange", "C": "tab:red", "R": "tab:green",
                  "J": "tab:purple"}


def plot_sky(sky: Sky, path: Path, title: str = "") -> None:  # pragma: no mutate block
    """Polar sky plot of the satellite tracks (north up, azimuth clockwise), labelled by id and
    coloured by constellation.

    Parameters
    ----------
    sky : Sky
        From :func:`sky_window`.
    path : Path
        PNG to write.
    title : str
        Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(90, 0)
    ax.set_rticks([80, 60, 40, 20, 0])
    shown = {}
    for s, sat in enumerate(sky.ids):
        ok = np.isfinite(sky.el_deg[:, s]) & (sky.el_deg[:, s] >= 0)
        if not ok.any():
            continue
        colour = SYSTEM_COLOURS.get(sat[0], "black")
        th, r = np.radians(sky.az_deg[ok, s]), sky.el_deg[ok, s]
        ax.plot(th, r, lw=1.5, color=colour)
        ax.plot(th[-1:], r[-1:], "o", ms=4, color=colour)
        ax.annotate(sat, (th[-1], r[-1]), fontsize=7, xytext=(3, 3), textcoords="offset points")
        shown[sat[0]] = shown.get(sat[0], 0) + 1
    ax.set_rlim(90, 0)
    handles = [plt.Line2D([], [], color=SYSTEM_COLOURS.get(k, "black"), lw=2,
                          label=f"{CONSTELLATIONS[k].name if k in CONSTELLATIONS else k} ({n})")
               for k, n in shown.items()]
    if handles:
        ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(-0.12, -0.12), fontsize=8,
                  frameon=False)
    ax.set_title(title or f"GNSS sky {str(sky.times_utc[0])[:19]} UTC", fontsize=9)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
