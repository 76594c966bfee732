"""Over-rooftop multiple diffraction in the vertical plane through transmitter and receiver.

Geometry: the roof profile along the ground track is where the track crosses building walls
(each crossing a roof edge at the wall's top) and, over terrain, the ground itself sampled
along the track (a run of ground samples on the string counts as one rounded crest). The path
is the taut string over that profile — the upper convex hull from the transmitter to the
receiver — so its delay is exact for that plane: the sum of the straight legs through the roof
edges it touches.

Loss: the Bullington construction with its empirical correction, ITU-R P.526-15 §4.5.1 (the
obstacle part of the delta-Bullington method; its smooth-Earth terms vanish on paths of a few
km): one equivalent knife edge where the steepest rays from both terminals over the profile
meet, J(ν) of it, plus (1 − e^{−J/6})(10 + 0.02 d_km) dB for the edges it stands for.
J(ν) = 6.9 + 20 log10(√((ν − 0.1)² + 1) + ν − 0.1) dB for ν > −0.78, else 0 (eq. 31);
ν = h √(2 (d1 + d2) / (λ d1 d2)) (eq. 26). Gain = free space over the string length ×
10^(−L/20) × e^{−jkL} × e^{−jπ/4} per edge (the deep-shadow phase of the knife-edge Fresnel
integral, consistent with the UTD coefficient's).

Why Bullington and not Deygout or Epstein–Peterson: a rooftop site sees the roofs of a
street block at grazing incidence, where each edge sits at ν ≈ 0; summing J(ν) per edge (6 dB
each, Deygout or Epstein–Peterson) grows without bound with the number of roofs, while the
field behind a row of equal screens settles (Walfisch & Bertoni 1988); the corrected
Bullington loss is bounded and is what ITU-R P.526 recommends for a general path. Where it is
weak: it is empirical in the correction term (calibrated on terrain, not street blocks), it
ignores the roofs' material (knife edges, scalar field; polarisation carried only as the
antennas' projection), paths around building corners in the horizontal plane, and raised
structures the path passes under.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from stages.frames import C_M_S
from stages.lte.paths import free_space_gain
from stages.lte.polarization import antenna_vector
from stages.lte.walls import WallQuads

NU_MIN = -0.78  # J(ν) = 0 below (ITU-R P.526-15 §4.1)
TERRAIN_PROFILE_STEP_M = 30.0  # SRTM1 post spacing: the profile misses no facet of SRTM3/GLO-30


def knife_edge_loss_db(nu) -> np.ndarray:
    """Single knife-edge diffraction loss J(ν), ITU-R P.526-15 eq. 31.

    Parameters
    ----------
    nu : array_like
        Fresnel–Kirchhoff parameter ν (:func:`fresnel_parameter`).

    Returns
    -------
    ndarray
        dB (0 for ν ≤ −0.78).
    """
    nu = np.asarray(nu, dtype=float)
    j = 6.9 + 20 * np.log10(np.sqrt((nu - 0.1) ** 2 + 1) + nu - 0.1)
    return np.where(nu > NU_MIN, j, 0.0)


def fresnel_parameter(h_m, d1_m, d2_m, wavelength_m: float) -> np.ndarray:
    """ν = h √(2 (d1 + d2) / (λ d1 d2)) of an edge (ITU-R P.526-15 eq. 26).

    Parameters
    ----------
    h_m : array_like
        Edge height above the line joining the end points, m.
    d1_m, d2_m : array_like
        Distances of the end points from the edge, m.
    wavelength_m : float
        λ, m.

    Returns
    -------
    ndarray
    """
    return np.asarray(h_m) * np.sqrt(2 * (np.asarray(d1_m) + d2_m)
                                     / (wavelength_m * np.asarray(d1_m) * d2_m))


def taut_string(d_m: np.ndarray, z_m: np.ndarray) -> np.ndarray:
    """The taut string over a profile: its upper convex hull.

    Parameters
    ----------
    d_m : ndarray [P]
        Distances from the transmitter, sorted.
    z_m : ndarray [P]
        Heights; the terminals first and last.

    Returns
    -------
    ndarray of int
        Indices of the hull points, both terminals included.
    """
    hull: list[int] = []
    for i in range(len(d_m)):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = (d_m[b] - d_m[a]) * (z_m[i] - z_m[a]) - (z_m[b] - z_m[a]) * (d_m[i] - d_m[a])
            if cross >= 0:  # b lies on or under the chord a → i
                hull.pop()
            else:
                break
        hull.append(i)
    return np.array(hull, dtype=np.int64)


def bullington_loss_db(d_m: np.ndarray, z_m: np.ndarray, wavelength_m: float) -> float:
    """Multiple-edge diffraction loss of a profile (ITU-R P.526-15 §4.5.1 eqs. 47–54).

    The Bullington construction with its empirical correction, without the Earth curvature terms
    (paths of a few km): the equivalent edge is where the steepest ray from each terminal over
    the profile meet; L = L_uc + (1 − e^{−L_uc/6}) (10 + 0.02 d_km).

    Parameters
    ----------
    d_m : ndarray [P]
        Distances from the transmitter, m.
    z_m : ndarray [P]
        Heights, m; the terminals first and last.
    wavelength_m : float
        λ, m.

    Returns
    -------
    float
        dB.
    """
    d, h_ts, h_rs = d_m[-1], z_m[0], z_m[-1]
    di, hi = d_m[1:-1], z_m[1:-1]
    s_tim = np.max((hi - h_ts) / di)
    s_tr = (h_rs - h_ts) / d
    if s_tim < s_tr:  # line of sight: the edge of largest ν
        nu = np.max(fresnel_parameter(hi - (h_ts * (d - di) + h_rs * di) / d, di, d - di,
                                      wavelength_m))
    else:
        s_rim = np.max((hi - h_rs) / (d - di))
        d_b = (h_rs - h_ts + s_rim * d) / (s_tim + s_rim)
        nu = fresnel_parameter(h_ts + s_tim * d_b - (h_ts * (d - d_b) + h_rs * d_b) / d,
                               d_b, d - d_b, wavelength_m)
    l_uc = float(knife_edge_loss_db(nu))
    return l_uc + (1 - np.exp(-l_uc / 6)) * (10 + 0.02 * d / 1000)


class RoofIndex:
    """Building walls as 2D segments with their top heights, in an STRtree for profile queries
    (walls raised off the ground are left out: a path may pass under them), and over terrain
    the ground profile along each track, sampled every :data:`TERRAIN_PROFILE_STEP_M`.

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
        self.p, self.q, self.top_m = quads.p[on_ground], quads.q[on_ground], quads.z1[on_ground]
        self.tree = shapely.STRtree(shapely.linestrings(np.stack([self.p, self.q], 1)))
        self.ground = ground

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
        tracks = shapely.linestrings(np.stack([np.broadcast_to(tx_xy, rx_xy.shape), rx_xy], 1))
        k, w = self.tree.query(tracks, predicate="intersects")
        a = np.broadcast_to(tx_xy, rx_xy.shape)[k]
        u = rx_xy[k] - a
        v = self.q[w] - self.p[w]
        den = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        ok = np.abs(den) > 1e-12  # parallel overlaps carry no crossing edge
        r = self.p[w] - a
        t = np.where(ok, (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) / np.where(ok, den, 1.0), -1)
        inside = ok & (t > 0) & (t < 1)
        return k[inside], t[inside], self.top_m[w][inside]


@dataclass
class RooftopPaths:
    """Over-rooftop paths, at most one per receiver: ``node`` [M], ``length_m`` [M], complex
    ``gain`` [M], ``label`` [M] (``"D"`` × edges), ``points_m`` [M, K, 3] the roof edges (NaN
    padded), ``loss_db`` [M] the diffraction loss (dB)."""

    node: np.ndarray
    length_m: np.ndarray
    gain: np.ndarray
    label: np.ndarray
    points_m: np.ndarray
    loss_db: np.ndarray


def rooftop_paths(roofs: RoofIndex, tx_m: np.ndarray, rx_m: np.ndarray, frequency_hz: float,
                  max_diffractions: int = 8, first_order: bool = True,
                  tx_polarization: str = "V", rx_polarization: str = "V") -> RooftopPaths:
    """The over-rooftop path of each receiver whose vertical plane to the transmitter is
    blocked by roofs.

    None where the plane is clear (line of sight over the roofs), where the string touches more
    than ``max_diffractions`` edges, or, with ``first_order`` (first-order UTD diffraction
    computed elsewhere), where it touches a single building edge (a single terrain crest is
    kept: terrain has no UTD wedges).

    Parameters
    ----------
    roofs : RoofIndex
        Wall tops of the scene (and its terrain profile).
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    frequency_hz : float
        Carrier, Hz.
    max_diffractions : int
        Most roof edges on a path.
    first_order : bool
        Skip single building-edge strings.
    tx_polarization, rx_polarization : str
        ``"V"`` or ``"H"``; the co-polar projection of the antennas' vectors.

    Returns
    -------
    RooftopPaths
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    wavelength = C_M_S / frequency_hz
    track_m = np.hypot(*(rx[:, :2] - tx[:2]).T)
    walls, terrain = roofs.crossings(tx[:2], rx[:, :2]), roofs.terrain_profile(tx[:2], rx[:, :2])
    k, t, top = (np.concatenate(a) for a in zip(walls, terrain, strict=True))
    is_terrain = np.arange(len(k)) >= len(walls[0])
    order = np.lexsort((t, k))
    k, t, top, is_terrain = k[order], t[order], top[order], is_terrain[order]
    bounds = np.searchsorted(k, np.arange(len(rx) + 1))
    out = {"node": [], "length_m": [], "loss_db": [], "points": [], "edges": []}
    for r in range(len(rx)):
        a, b = bounds[r], bounds[r + 1]
        if a == b:
            continue
        d = np.concatenate([[0.0], t[a:b] * track_m[r], [track_m[r]]])
        z = np.concatenate([[tx[2]], top[a:b], [rx[r, 2]]])
        hull = taut_string(d, z)
        on_terrain = is_terrain[a:b][hull[1:-1] - 1]
        # a run of terrain samples on the string is one rounded crest: one edge
        m = int((~on_terrain).sum() + (on_terrain & ~np.r_[False, on_terrain[:-1]]).sum())
        single_wedge = m == 1 and not on_terrain.any()  # first-order UTD's case
        if m == 0 or (first_order and single_wedge) or m > max_diffractions:
            continue
        dh, zh = d[hull], z[hull]
        out["node"].append(r)
        out["length_m"].append(float(np.hypot(np.diff(dh), np.diff(zh)).sum()))
        out["loss_db"].append(bullington_loss_db(d, z, wavelength))
        frac = dh[1:-1] / track_m[r]
        out["points"].append(np.column_stack([tx[:2] + frac[:, None] * (rx[r, :2] - tx[:2]),
                                              zh[1:-1]]))
        out["edges"].append(m)
    n_max = max((len(p) for p in out["points"]), default=0)
    node = np.array(out["node"], np.int64)
    length = np.array(out["length_m"], float)
    loss = np.array(out["loss_db"], float)
    edges = np.array(out["edges"], np.int64)
    pts = np.full((len(node), n_max, 3), np.nan)
    for i, p in enumerate(out["points"]):
        pts[i, :len(p)] = p
    if len(node):
        first = pts[:, 0] - tx
        n_pts = np.array([len(p) for p in out["points"]])
        last = rx[node] - pts[np.arange(len(node)), n_pts - 1]
        k_first = first / np.linalg.norm(first, axis=1, keepdims=True)
        k_last = last / np.linalg.norm(last, axis=1, keepdims=True)
        pol = np.einsum("ij,ij->i", antenna_vector(k_first, tx_polarization),
                        antenna_vector(-k_last, rx_polarization))
    else:
        pol = np.zeros(0)
    gain = (free_space_gain(length, frequency_hz) * 10 ** (-loss / 20) * pol
            * np.exp(-2j * np.pi * length / wavelength - 1j * np.pi / 4 * edges))
    return RooftopPaths(node, length, gain, np.array(["D" * m for m in edges], dtype="<U16"),
                        pts, loss)
