"""Building walls as ground-track crossings for the over-rooftop strings
(:mod:`stages.lte.rooftop`): the walls binned by azimuth from each transmitter, where tracks
cross them, and over terrain the ground profile along each track."""

from __future__ import annotations

import numba
import numpy as np

from stages.lte.walls import WallQuads

AZIMUTH_BINS = 4096  # a transmitter's walls binned by azimuth for the track crossings (a 15 m
# wall 1.5 km away spans 0.6 of a bin)
TERRAIN_PROFILE_STEP_M = 30.0  # SRTM1 post spacing: the profile misses no facet of SRTM3/GLO-30


class RoofIndex:
    """Building walls as 2D segments with their top heights for profile queries, binned by
    azimuth from each transmitter asked about (:data:`AZIMUTH_BINS`, built once per
    transmitter; walls raised off the ground are left out: a path may pass under them), and
    over terrain the ground profile along each track, sampled every
    :data:`TERRAIN_PROFILE_STEP_M`.

    Parameters
    ----------
    quads : WallQuads
    ground : stages.lte.ground.Ground, optional
        The terrain (None: flat ground z = 0, no terrain profile).
    """

    def __init__(self, quads: WallQuads, ground=None):
        mid = 0.5 * (quads.p + quads.q)
        base = np.zeros(len(quads)) if ground is None else ground.height_m(mid)
        on_ground = quads.z0 - base < 1e-6
        self.p = np.ascontiguousarray(quads.p[on_ground], dtype=float)
        self.q = np.ascontiguousarray(quads.q[on_ground], dtype=float)
        self.top_m = quads.z1[on_ground]
        self.ground = ground
        self._fans: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def terrain_profile(self, tx_xy: np.ndarray, rx_xy: np.ndarray):
        """Ground samples strictly between the ends of each track, as (track, fraction,
        height_m) like :meth:`crossings`; empty on flat ground."""
        if self.ground is None:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
        length = np.hypot(*(rx_xy - tx_xy).T)
        n = np.maximum(np.ceil(length / TERRAIN_PROFILE_STEP_M).astype(np.int64) - 1, 0)
        k = np.repeat(np.arange(len(rx_xy)), n)
        start = np.repeat(np.cumsum(n) - n, n)
        t = (np.arange(n.sum()) - start + 1) / np.repeat(n + 1, n)
        xy = tx_xy + t[:, None] * (rx_xy[k] - tx_xy)
        z = self.ground.height_m(xy)
        keep = np.isfinite(z)
        return k[keep], t[keep], z[keep]

    def crossings(self, tx_xy: np.ndarray, rx_xy: np.ndarray):
        """Where ground tracks cross walls.

        Parameters
        ----------
        tx_xy : ndarray [2]
            Transmitter, map m.
        rx_xy : ndarray [N, 2]
            Receivers.

        Returns
        -------
        (track, fraction, top_m) : tuple of ndarray [C]
            Track index, fraction along it from the transmitter, wall top height (m).
        """
        tx = np.asarray(tx_xy, dtype=float).reshape(2)
        key = tuple(tx)
        if key not in self._fans:  # the walls by azimuth from this transmitter, once
            self._fans[key] = _azimuth_bins(tx, self.p, self.q, AZIMUTH_BINS)
        k, w, t = _track_crossings(tx, np.ascontiguousarray(rx_xy, dtype=float), self.p, self.q,
                                   *self._fans[key])
        return k, t, self.top_m[w]


@numba.njit(cache=True, nogil=True)
def _azimuth_bins(tx, p, q, n_bins):  # pragma: no cover (compiled)
    """Walls (segments ``p`` → ``q`` [W, 2]) by the azimuth bins (of ``n_bins``) their arc from
    ``tx`` [2] covers, widened by 1e-9 rad either side (a wall through ``tx``: every bin):
    CSR (offsets [n_bins + 1], wall ids, ascending per bin)."""
    width = 2 * np.pi / n_bins
    first = np.empty(len(p), np.int64)
    count = np.empty(len(p), np.int64)
    for i in range(len(p)):
        ax, ay, bx, by = p[i, 0] - tx[0], p[i, 1] - tx[1], q[i, 0] - tx[0], q[i, 1] - tx[1]
        ex, ey = bx - ax, by - ay
        seg2 = ex * ex + ey * ey
        f = min(max(-(ax * ex + ay * ey) / seg2, 0.0), 1.0) if seg2 > 0 else 0.0
        if (ax + f * ex) ** 2 + (ay + f * ey) ** 2 < 1e-18:
            first[i], count[i] = 0, n_bins
            continue
        a0 = np.arctan2(ay, ax)
        span = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)  # signed, |span| < π
        lo, hi = min(a0, a0 + span) - 1e-9, max(a0, a0 + span) + 1e-9
        b0, b1 = int(np.floor(lo / width)), int(np.floor(hi / width))
        first[i], count[i] = b0 % n_bins, min(b1 - b0 + 1, n_bins)
    offsets = np.zeros(n_bins + 1, np.int64)
    for i in range(len(p)):
        for j in range(count[i]):
            offsets[(first[i] + j) % n_bins + 1] += 1
    for b in range(n_bins):
        offsets[b + 1] += offsets[b]
    fill = offsets[:-1].copy()
    ids = np.empty(offsets[-1], np.int64)
    for i in range(len(p)):
        for j in range(count[i]):
            b = (first[i] + j) % n_bins
            ids[fill[b]] = i
            fill[b] += 1
    return offsets, ids


@numba.njit(cache=True, nogil=True)
def _track_crossings(tx, rx, p, q, offsets, ids):  # pragma: no cover (compiled)
    """Where the ground tracks ``tx`` → ``rx`` [N, 2] cross walls ``p`` → ``q`` [W, 2],
    trying the walls of each track's azimuth bin (:func:`_azimuth_bins`): (track, wall,
    fraction from tx), track by track and wall by wall; a crossing strictly inside the track,
    anywhere on the wall (its ends included, to 1e-12), a parallel overlap none."""
    n_bins = len(offsets) - 1
    width = 2 * np.pi / n_bins
    out_k, out_w, out_t = [], [], []
    for k in range(len(rx)):
        ux, uy = rx[k, 0] - tx[0], rx[k, 1] - tx[1]
        b = int(np.floor(np.arctan2(uy, ux) / width)) % n_bins
        for j in range(offsets[b], offsets[b + 1]):
            w = ids[j]
            vx, vy = q[w, 0] - p[w, 0], q[w, 1] - p[w, 1]
            den = ux * vy - uy * vx
            if abs(den) <= 1e-12:
                continue
            rx_, ry_ = p[w, 0] - tx[0], p[w, 1] - tx[1]
            t = (rx_ * vy - ry_ * vx) / den
            s = (rx_ * uy - ry_ * ux) / den
            if 0.0 < t < 1.0 and -1e-12 <= s <= 1.0 + 1e-12:
                out_k.append(k)
                out_w.append(w)
                out_t.append(t)
    return (np.array(out_k, np.int64), np.array(out_w, np.int64),
            np.array(out_t, np.float64))
