"""The edges under an over-rooftop string that attenuate it too: wall tops within the first
Fresnel zone of the string segment over them (a row of equal roofs lies on its string, and the
taut string's hull keeps only its first and last edge), as far as Vogler's series takes lit
edges (:data:`stages.lte.vogler.LIT_BETA_MAX`). Used by :mod:`stages.lte.rooftop`."""

from __future__ import annotations

import numba
import numpy as np

from stages.lte.vogler import LIT_BETA_MAX

# an edge under a string, within its first Fresnel zone, attenuates it too (a row of equal roofs
# at grazing incidence: the Walfisch–Bertoni settled field); Vogler's series takes a lit edge up
# to |β| = LIT_BETA_MAX = 0.5, i.e. ν ≥ −0.5/√(π/2) = −0.399 (|β| = √(π/2)|ν| on the segment)
NU_COMPANION = -0.399


@numba.njit(cache=True, nogil=True)
def companions(bounds, t, top, is_terrain, track_m, tx_z, rx_z, offsets, on, room,
               wavelength, nu_min):  # pragma: no cover (compiled)
    """The wall-top crossings under each receiver's string (``offsets``/``on``: the taut
    strings of :func:`stages.lte.rooftop.rooftop_groups`) with ν ≥ ``nu_min`` relative to the
    string segment over them, ν = −h √(2 (d1 + d2) / (λ d1 d2)) (ITU-R P.526-15 eq. 26), at
    most ``room[r]`` of them, those nearest the string first: CSR (offsets [N + 1], their
    indices into ``t``, in order along the track)."""
    n = len(bounds) - 1
    out_off = np.zeros(n + 1, np.int64)
    out = np.empty(len(t), np.int64)
    on_string = np.zeros(len(t), np.bool_)
    for i in range(len(on)):
        on_string[on[i]] = True
    m = 0
    for r in range(n):
        a, b, s0, s1 = bounds[r], bounds[r + 1], offsets[r], offsets[r + 1]
        if room[r] > 0 and s1 > s0:
            length = track_m[r]
            vd = np.empty(s1 - s0 + 2)
            vz = np.empty(s1 - s0 + 2)
            vd[0], vz[0], vd[-1], vz[-1] = 0.0, tx_z, length, rx_z[r]
            for i in range(s0, s1):
                vd[i - s0 + 1], vz[i - s0 + 1] = t[on[i]] * length, top[on[i]]
            idx = np.empty(b - a, np.int64)
            nu = np.empty(b - a)
            c, seg = 0, 0
            for j in range(a, b):
                if on_string[j] or is_terrain[j] or (j > a and t[j] == t[j - 1]
                                                     and top[j] == top[j - 1]):
                    continue  # a screen's two faces cross the track at one point
                dj = t[j] * length
                while seg < len(vd) - 2 and vd[seg + 1] <= dj:
                    seg += 1
                d1, d2 = dj - vd[seg], vd[seg + 1] - dj
                if d1 <= 0.0 or d2 <= 0.0:  # at a vertex: the vertex's own wall
                    continue
                h = vz[seg] + (vz[seg + 1] - vz[seg]) * d1 / (d1 + d2) - top[j]
                v = -max(h, 0.0) * np.sqrt(2.0 * (d1 + d2) / (wavelength * d1 * d2))
                if v >= nu_min:
                    idx[c], nu[c] = j, v
                    c += 1
            if c > room[r]:  # the nearest the string; of equals, the nearest either end
                end = np.empty(c)
                for i in range(c):
                    dj = t[idx[i]] * length
                    end[i] = min(dj, length - dj)
                rank = np.argsort(np.round(-nu[:c], 6) * 1e7 + end / (length + 1.0))
                keep = np.sort(idx[rank[:room[r]]])
            else:
                keep = idx[:c]
            keep = _within_series_reach(keep, t, top, vd, vz, length, wavelength)
            for i in range(len(keep)):
                out[m] = keep[i]
                m += 1
        out_off[r + 1] = m
    return out_off, out[:m].copy()


@numba.njit(cache=True, nogil=True)
def _within_series_reach(keep, t, top, vd, vz, length, wavelength):  # pragma: no cover
    """``keep`` (companion indices, in track order) less, one at a time, the lit one with the
    largest |β| = |θ| √(k r1 r2 / (2 (r1 + r2))) among its neighbours on the merged profile
    (string vertices ``vd``, ``vz`` and companions), until none exceeds Vogler's
    :data:`~stages.lte.vogler.LIT_BETA_MAX` (and any at the distance of a neighbour)."""
    k = 2.0 * np.pi / wavelength
    keep = keep.copy()
    while len(keep) > 0:
        nd = len(vd) + len(keep)
        d, z = np.empty(nd), np.empty(nd)
        comp = np.full(nd, -1, np.int64)
        i = j = 0
        for x in range(nd):  # merge by distance
            if j < len(keep) and (i >= len(vd) or t[keep[j]] * length < vd[i]):
                d[x], z[x], comp[x] = t[keep[j]] * length, top[keep[j]], j
                j += 1
            else:
                d[x], z[x] = vd[i], vz[i]
                i += 1
        worst, at = LIT_BETA_MAX, -1
        for x in range(1, nd - 1):
            if comp[x] < 0:
                continue
            r1, r2 = d[x] - d[x - 1], d[x + 1] - d[x]
            if r1 <= 0.0 or r2 <= 0.0:  # two walls crossed at one point: one is enough
                worst, at = np.inf, comp[x]
                break
            theta = np.arctan((z[x] - z[x - 1]) / r1) - np.arctan((z[x + 1] - z[x]) / r2)
            beta = abs(theta) * np.sqrt(k * r1 * r2 / (2.0 * (r1 + r2)))
            if theta < 0.0 and beta > worst:
                worst, at = beta, comp[x]
        if at < 0:
            break
        keep = np.concatenate((keep[:at], keep[at + 1:]))
    return keep
