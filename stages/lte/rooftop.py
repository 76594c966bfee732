"""Over-rooftop multiple diffraction in the vertical plane through transmitter and receiver.

Geometry: the roof profile along the ground track is where the track crosses building walls
(each crossing a roof edge at the wall's top) and, over terrain, the ground itself sampled
along the track (a run of ground samples on the string counts as one rounded crest). The path
is the taut string over that profile — the upper convex hull from the transmitter to the
receiver — so its delay is exact for that plane: the sum of the straight legs through the roof
edges it touches.

Loss over building edges: Vogler's multiple knife-edge attenuation of the string's edges
(:mod:`stages.lte.vogler`; L. E. Vogler, Radio Science 17(6), 1982), exact within the scalar
paraxial approximation for any number of edges, and bounded for long rows of equal roofs (it
reproduces the Walfisch–Bertoni settled field, ``bench/rooftop.py``). A string over two or more
building edges also counts the wall tops under it within its first Fresnel zone (ν ≥
:data:`NU_COMPANION` on the string segment over them: a row of equal roofs lies on its string,
and the hull alone keeps only the first and last), as far as Vogler's series takes lit edges
(:mod:`stages.lte.companions`); the geometry and delay stay the string's. A string over a single
building edge is first-order UTD's (its D, GD and DG paths), and the roofs under it attenuate
those by Vogler's ratio with and without them (:func:`single_edge_factors`). Over terrain crests (a
run of profile samples on the string counts as one rounded crest): the Bullington construction
with its empirical correction, ITU-R P.526-15 §4.5.1 (the obstacle part of the delta-Bullington
method; its smooth-Earth terms vanish on paths of a few km): one equivalent knife edge where the
steepest rays from both terminals over the profile meet, J(ν) of it, plus
(1 − e^{−J/6})(10 + 0.02 d_km) dB for the edges it stands for;
J(ν) = 6.9 + 20 log10(√((ν − 0.1)² + 1) + ν − 0.1) dB for ν > −0.78, else 0 (eq. 31);
ν = h √(2 (d1 + d2) / (λ d1 d2)) (eq. 26). Gain = free space over the string length ×
10^(−L/20) × e^{−jkL} × e^{−jπ/4} per edge (the deep-shadow phase of the knife-edge Fresnel
integral, consistent with the UTD coefficient's).

Why Vogler and not Bullington over buildings: on paraxial rows of 2, 3, 5 and 10 screens
Bullington's loss exceeds Vogler's by 7.2, 4.9 and 2.5 dB and falls 0.2 dB short at 10, and
behind two screens of a street it falls 4.7–6.5 dB short (optimistic; ``bench/rooftop.py``,
2026-12-24); summing knife edges (Deygout, Epstein–Peterson) grows without bound with the number
of roofs (34–35 dB too much at 10). Where
Vogler is weak: it is paraxial and scalar — a street receiver's last hop of 27–54° is outside
its approximation (a multiple-edge UTD with slope diffraction would hold there; not built), the
roofs' material is ignored (knife edges, the polarisation carried only as the antennas'
projection), and so are paths around building corners in the horizontal plane and raised
structures the path passes under.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from stages.frames import C_M_S
from stages.lte.companions import NU_COMPANION, companions
from stages.lte.paths import Interaction, PathGroup, free_space_gain, run_starts
from stages.lte.polarization import antenna_vector
from stages.lte.roof_index import RoofIndex
from stages.lte.settings import ChannelSettings
from stages.lte.vogler import vogler_loss_db

NU_MIN = -0.78  # J(ν) = 0 below (ITU-R P.526-15 §4.1)
SCREEN_MARGIN_DB = 20.0  # a string whose Bullington gain is this far under the floor: dropped
# whatever Vogler gives (|Bullington − Vogler| ≤ 7.2 dB on the bench geometries)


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
    d, z = np.asarray(d_m, float), np.asarray(z_m, float)
    stack = np.empty(len(d), np.int64)
    return stack[:_upper_hull(d, z, stack)].copy()


@numba.njit(cache=True, nogil=True)
def _upper_hull(d, z, stack):  # pragma: no cover (compiled)
    """The upper convex hull of points (d, z) [P] sorted by d (Andrew's monotone chain): its
    indices in ``stack[:size]``; returns size. A point on or under the chord is dropped."""
    size = 0
    for i in range(len(d)):
        while size >= 2:
            a, b = stack[size - 2], stack[size - 1]
            if (d[b] - d[a]) * (z[i] - z[a]) - (z[b] - z[a]) * (d[i] - d[a]) >= 0:
                size -= 1
            else:
                break
        stack[size] = i
        size += 1
    return size


@numba.njit(cache=True, nogil=True)
def _strings(bounds, t, top, track_m, tx_z, rx_z):  # pragma: no cover (compiled)
    """The taut string of each receiver's profile — (0, tx_z), its crossings (t · track,
    top) [bounds[r]:bounds[r + 1]], (track, rx_z) —: CSR (offsets [N + 1], the crossings on
    the string, their indices into ``t``)."""
    n = len(bounds) - 1
    offsets = np.zeros(n + 1, np.int64)
    inner = np.empty(len(t), np.int64)
    longest = 0
    for r in range(n):
        longest = max(longest, bounds[r + 1] - bounds[r])
    d, z, stack = np.empty(longest + 2), np.empty(longest + 2), np.empty(longest + 2, np.int64)
    m = 0
    for r in range(n):
        a, b = bounds[r], bounds[r + 1]
        if b > a:
            d[0], z[0] = 0.0, tx_z
            for j in range(a, b):
                d[j - a + 1], z[j - a + 1] = t[j] * track_m[r], top[j]
            d[b - a + 1], z[b - a + 1] = track_m[r], rx_z[r]
            size = _upper_hull(d[:b - a + 2], z[:b - a + 2], stack)
            for j in range(1, size - 1):
                inner[m] = a + stack[j] - 1
                m += 1
        offsets[r + 1] = m
    return offsets, inner[:m].copy()


def bullington_loss_db(d_m: np.ndarray, z_m: np.ndarray, wavelength_m: float) -> np.ndarray:
    """Multiple-edge diffraction loss of profiles (ITU-R P.526-15 §4.5.1 eqs. 47–54).

    The Bullington construction with its empirical correction, without the Earth curvature terms
    (paths of a few km): the equivalent edge is where the steepest ray from each terminal over
    the profile meet; L = L_uc + (1 − e^{−L_uc/6}) (10 + 0.02 d_km). Only the steepest points
    count, so a taut string's vertices give the loss of the whole profile under it.

    Parameters
    ----------
    d_m : ndarray [..., P]
        Distances from the transmitter, m.
    z_m : ndarray [..., P]
        Heights, m; the terminals first and last.
    wavelength_m : float
        λ, m.

    Returns
    -------
    ndarray [...]
        dB.
    """
    d_m, z_m = np.asarray(d_m, float), np.asarray(z_m, float)
    d, h_ts, h_rs = d_m[..., -1], z_m[..., 0], z_m[..., -1]
    di, hi = d_m[..., 1:-1], z_m[..., 1:-1]
    s_tim = np.max((hi - h_ts[..., None]) / di, axis=-1)
    s_tr = (h_rs - h_ts) / d
    # line of sight: the edge of largest ν
    nu_los = np.max(fresnel_parameter(hi - (h_ts[..., None] * (d[..., None] - di)
                                            + h_rs[..., None] * di) / d[..., None],
                                      di, d[..., None] - di, wavelength_m), axis=-1)
    s_rim = np.max((hi - h_rs[..., None]) / (d[..., None] - di), axis=-1)
    d_b = (h_rs - h_ts + s_rim * d) / (s_tim + s_rim)
    nu = np.where(s_tim < s_tr, nu_los,
                  fresnel_parameter(h_ts + s_tim * d_b - (h_ts * (d - d_b) + h_rs * d_b) / d,
                                    d_b, d - d_b, wavelength_m))
    l_uc = knife_edge_loss_db(nu)
    return l_uc + (1 - np.exp(-l_uc / 6)) * (10 + 0.02 * d / 1000)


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


@dataclass
class _StringSet:
    """The taut strings of a transmitter's receivers and their companions (the arrays of
    :func:`rooftop_groups`): profile crossings ``t``, ``top``, ``is_terrain`` sorted by
    receiver (``bounds``) and along the track; string vertices CSR ``offsets``/``on`` with
    ``kind`` per vertex; ``keep`` the strings made paths,
    ``single`` those over one building edge; companions CSR ``c_off``/``comp``."""

    t: np.ndarray
    top: np.ndarray
    track_m: np.ndarray
    offsets: np.ndarray
    on: np.ndarray
    kind: np.ndarray
    keep: np.ndarray
    single: np.ndarray
    c_off: np.ndarray
    comp: np.ndarray


def _string_set(roofs: RoofIndex, tx: np.ndarray, rx: np.ndarray, max_diffractions: int,
                first_order: bool, wavelength_m: float | None,
                max_fresnel_edges: int) -> _StringSet:
    """The strings and companions of :func:`rooftop_groups` (its parameters); the single
    building-edge strings get companions too (:func:`single_edge_factors`)."""
    track_m = np.hypot(*(rx[:, :2] - tx[:2]).T)
    walls, terrain = roofs.crossings(tx[:2], rx[:, :2]), roofs.terrain_profile(tx[:2], rx[:, :2])
    k, t, top = (np.concatenate(a) for a in zip(walls, terrain, strict=True))
    is_terrain = np.arange(len(k)) >= len(walls[0])
    order = np.lexsort((t, k))
    k, t, top, is_terrain = k[order], t[order], top[order], is_terrain[order]
    bounds = np.searchsorted(k, np.arange(len(rx) + 1))
    offsets, on = _strings(bounds, t, top, track_m, float(tx[2]), rx[:, 2].copy())
    size = np.diff(offsets)
    node_of = np.repeat(np.arange(len(rx)), size)
    kind = np.where(is_terrain[on], Interaction.CREST, Interaction.ROOF).astype(np.int8)
    # a vertex begins an interaction but a CREST after a CREST (run_starts), per string
    after_crest = np.zeros(len(on), bool)
    after_crest[1:] = (kind[1:] == Interaction.CREST) & (kind[:-1] == Interaction.CREST) \
        & (node_of[1:] == node_of[:-1])
    starts = np.bincount(node_of[~after_crest], minlength=len(rx))
    first_kind = np.full(len(rx), Interaction.NONE, np.int8)
    first_kind[size > 0] = kind[offsets[:-1][size > 0]]
    single_wedge = (starts == 1) & (first_kind == Interaction.ROOF)  # first-order UTD's case
    keep = (starts > 0) & ~(first_order & single_wedge) & (starts <= max_diffractions)
    crest = np.zeros(len(rx), bool)
    crest[node_of[kind == Interaction.CREST]] = True
    room = np.where(((keep & (starts >= 2)) | single_wedge) & ~crest, max_fresnel_edges, 0)
    if wavelength_m is None:
        room[:] = 0
    c_off, comp = companions(bounds, t, top, is_terrain, track_m, float(tx[2]),
                             rx[:, 2].copy(), offsets, on, room.astype(np.int64),
                             float(wavelength_m or 1.0), NU_COMPANION)
    return _StringSet(t, top, track_m, offsets, on, kind, keep, single_wedge, c_off, comp)


def rooftop_groups(roofs: RoofIndex, tx_m: np.ndarray, rx_m: np.ndarray,
                   max_diffractions: int = 8, first_order: bool = True,
                   wavelength_m: float | None = None,
                   max_fresnel_edges: int = ChannelSettings.max_fresnel_edges
                   ) -> list[PathGroup]:
    """The over-rooftop path of each receiver whose vertical plane to the transmitter is
    blocked by roofs: the taut string over the plane's profile, one :class:`PathGroup` per
    number of string vertices (ROOF at a wall top, CREST at a terrain sample; ``profile_m``
    their exact (distance, height) in the plane).

    None where the plane is clear (line of sight over the roofs), where the string touches more
    than ``max_diffractions`` edges (a run of terrain samples on it is one rounded crest), or,
    with ``first_order`` (first-order UTD diffraction computed elsewhere), where it touches a
    single building edge (a single terrain crest is kept: terrain has no UTD wedges).

    Parameters
    ----------
    roofs : RoofIndex
        Wall tops of the scene (and its terrain profile).
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    max_diffractions : int
        Most roof edges on a path.
    first_order : bool
        Skip single building-edge strings.
    wavelength_m : float, optional
        λ of the carrier: with it and ``max_fresnel_edges``, each string over two or more
        building edges (and no terrain crest) also carries up to ``max_fresnel_edges`` wall
        tops under it within its first Fresnel zone (ν ≥ :data:`NU_COMPANION` on the string
        segment over them; ``fresnel_m``), those nearest the string first and of equals those
        nearest either end: its loss counts them (:func:`string_loss_db`), its geometry does
        not pass them.
    max_fresnel_edges : int
        At most this many such edges per string (0: none).

    Returns
    -------
    list of PathGroup
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    st = _string_set(roofs, tx, rx, max_diffractions, first_order, wavelength_m,
                     max_fresnel_edges)
    keep, offsets, on, t, top, kind = st.keep, st.offsets, st.on, st.t, st.top, st.kind
    size = np.diff(offsets)
    track_m, c_off, comp = st.track_m, st.c_off, st.comp
    n_comp = np.diff(c_off)
    groups = []
    for n_inner, n_c in sorted(set(zip(size[keep].tolist(), n_comp[keep].tolist(),
                                       strict=True))):
        node = np.flatnonzero(keep & (size == n_inner) & (n_comp == n_c))
        at = offsets[node][:, None] + np.arange(n_inner)  # [M, n_inner] positions in ``on``
        idx = on[at]
        track = track_m[node][:, None]
        profile = np.stack([np.concatenate([np.zeros_like(track), t[idx] * track, track], 1),
                            np.concatenate([np.full_like(track, tx[2]), top[idx],
                                            rx[node, 2:3]], 1)], 2)
        cidx = comp[c_off[node][:, None] + np.arange(n_c)]  # [M, n_c]
        fresnel = np.stack([t[cidx] * track, top[cidx]], 2) if n_c else None
        frac = profile[:, 1:-1, 0] / track_m[node][:, None]
        inner = np.concatenate([tx[:2] + frac[..., None] * (rx[node, None, :2] - tx[:2]),
                                profile[:, 1:-1, 1:]], 2)
        points = np.concatenate([np.broadcast_to(tx, (len(node), 1, 3)), inner,
                                 rx[node][:, None]], 1)
        groups.append(PathGroup(node, points, kind[at],
                                np.full((len(node), n_inner, 3), np.nan),
                                np.full((len(node), n_inner), -1, np.int64), profile, fresnel))
    return groups


def single_edge_factors(roofs: RoofIndex, tx_m: np.ndarray, rx_m: np.ndarray,
                        wavelength_m: float,
                        max_fresnel_edges: int = ChannelSettings.max_fresnel_edges
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the roofs under a single building-edge string take from its edge's field.

    A string over one building edge is left to first-order UTD (the D path over that edge);
    the wall tops under it within its first Fresnel zone (:mod:`stages.lte.companions`)
    attenuate that path as they would the string: by Vogler's |A(edge + roofs)| / |A(edge)|,
    at most 1 (a lit roof's ripple is not counted as gain, so the UTD candidates' gain bound
    stays a bound).

    Parameters
    ----------
    roofs, tx_m, rx_m, wavelength_m, max_fresnel_edges : as :func:`rooftop_groups`.

    Returns
    -------
    (node [M], point_m [M, 3], factor [M])
        The receivers with such roofs, the edge's point on the string (ENU m: where the D path
        over that edge is matched), and the amplitude factor.
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    st = _string_set(roofs, tx, rx, 1, True, wavelength_m, max_fresnel_edges)
    n_comp = np.diff(st.c_off)
    node = np.flatnonzero(st.single & (n_comp > 0))
    factor = np.ones(len(node))
    vertex = st.on[st.offsets[node]]
    track = st.track_m[node]
    d_v, z_v = st.t[vertex] * track, st.top[vertex]
    for n_c in np.unique(n_comp[node]):
        sel = np.flatnonzero(n_comp[node] == n_c)
        comp = st.comp[st.c_off[node[sel]][:, None] + np.arange(n_c)]
        ends_d = np.column_stack([np.zeros(len(sel)), track[sel]])
        ends_z = np.column_stack([np.full(len(sel), tx[2]), rx[node[sel], 2]])
        d = np.column_stack([ends_d[:, :1], d_v[sel], st.t[comp] * track[sel, None],
                             ends_d[:, 1:]])
        z = np.column_stack([ends_z[:, :1], z_v[sel], st.top[comp], ends_z[:, 1:]])
        order = np.argsort(d, axis=1, kind="stable")
        d, z = np.take_along_axis(d, order, 1), np.take_along_axis(z, order, 1)
        alone = vogler_loss_db(np.column_stack([ends_d[:, :1], d_v[sel], ends_d[:, 1:]]),
                               np.column_stack([ends_z[:, :1], z_v[sel], ends_z[:, 1:]]),
                               wavelength_m)
        factor[sel] = np.minimum(1.0, 10 ** (-(vogler_loss_db(d, z, wavelength_m) - alone) / 20))
    point = np.column_stack([tx[:2] + (d_v / np.maximum(track, 1e-12))[:, None]
                             * (rx[node, :2] - tx[:2]), z_v])
    return node, point, factor


def string_loss_db(group: PathGroup, frequency_hz: float, floor_db: float | None = None
                   ) -> np.ndarray:
    """Diffraction loss [M] (dB) of over-rooftop strings: over building edges Vogler's multiple
    knife-edge attenuation of the string's edges (:func:`stages.lte.vogler.vogler_loss_db`,
    exact in the scalar paraxial approximation), over terrain crests the corrected Bullington
    construction (:func:`bullington_loss_db`: a crest is a run of closely spaced samples, where
    Vogler's series converges slowly).

    ``floor_db``: the gain under which a path is dropped. A building string whose Bullington
    gain lies :data:`SCREEN_MARGIN_DB` under it keeps its Bullington loss — it is dropped
    either way: Bullington stays within 7.2 dB of Vogler on every bench geometry
    (``bench/rooftop.py``) — and Vogler's series is summed for the others only."""
    wavelength = C_M_S / frequency_hz
    d, z = group.profile_m[..., 0], group.profile_m[..., 1]
    loss = bullington_loss_db(d, z, wavelength)
    vogler = ~(group.interaction == Interaction.CREST).any(axis=1)
    if floor_db is not None:
        free = 20 * np.log10(free_space_gain(group.length_m, frequency_hz))
        vogler &= free - loss >= floor_db - SCREEN_MARGIN_DB
    if vogler.any():  # one batch: a group's strings have the same number of edges
        if group.fresnel_m is not None:  # the edges under the string, in order along it
            d = np.concatenate([d, group.fresnel_m[..., 0]], 1)
            z = np.concatenate([z, group.fresnel_m[..., 1]], 1)
            order = np.argsort(d, axis=1, kind="stable")
            d, z = np.take_along_axis(d, order, 1), np.take_along_axis(z, order, 1)
        loss[vogler] = vogler_loss_db(d[vogler], z[vogler], wavelength)
    return loss


def string_gain(group: PathGroup, frequency_hz: float, tx_polarization: str = "V",
                rx_polarization: str = "V", floor_db: float | None = None) -> np.ndarray:
    """Received co-polar complex amplitude [M] of over-rooftop strings: free space over the
    string length × 10^(−L/20) × e^{−jkL} × e^{−jπ/4} per edge, the antennas' vectors projected
    along the first and last legs (``"V"`` or ``"H"``); ``floor_db`` as
    :func:`string_loss_db`'s."""
    wavelength = C_M_S / frequency_hz
    length = group.length_m
    edges = run_starts(group.interaction).sum(1)
    first = group.points_m[:, 1] - group.points_m[:, 0]
    last = group.points_m[:, -1] - group.points_m[:, -2]
    k_first = first / np.linalg.norm(first, axis=1, keepdims=True)
    k_last = last / np.linalg.norm(last, axis=1, keepdims=True)
    pol = np.einsum("ij,ij->i", antenna_vector(k_first, tx_polarization),
                    antenna_vector(-k_last, rx_polarization))
    loss = string_loss_db(group, frequency_hz, floor_db)
    return (free_space_gain(length, frequency_hz) * 10 ** (-loss / 20) * pol
            * np.exp(-2j * np.pi * length / wavelength - 1j * np.pi / 4 * edges))


def rooftop_paths(roofs: RoofIndex, tx_m: np.ndarray, rx_m: np.ndarray, frequency_hz: float,
                  max_diffractions: int = 8, first_order: bool = True,
                  tx_polarization: str = "V", rx_polarization: str = "V",
                  max_fresnel_edges: int = ChannelSettings.max_fresnel_edges) -> RooftopPaths:
    """:func:`rooftop_groups` with their gains (:func:`string_gain`) and losses, by receiver.

    Parameters
    ----------
    roofs, tx_m, rx_m, max_diffractions, first_order, max_fresnel_edges : as
        :func:`rooftop_groups`.
    frequency_hz : float
        Carrier, Hz.
    tx_polarization, rx_polarization : str
        ``"V"`` or ``"H"``.

    Returns
    -------
    RooftopPaths
    """
    groups = rooftop_groups(roofs, tx_m, rx_m, max_diffractions, first_order,
                            C_M_S / frequency_hz, max_fresnel_edges)
    n_max = max((g.interaction.shape[1] for g in groups), default=0)
    node = np.concatenate([np.zeros(0, np.int64)] + [g.node for g in groups])
    order = np.argsort(node, kind="stable")
    pad = [np.concatenate([g.points_m[:, 1:-1], np.full((len(g), n_max - g.interaction.shape[1],
                                                         3), np.nan)], 1) for g in groups]

    def joined(parts, empty):
        return np.concatenate([empty] + parts)[order]

    return RooftopPaths(
        node[order],
        joined([g.length_m for g in groups], np.zeros(0)),
        joined([string_gain(g, frequency_hz, tx_polarization, rx_polarization)
                for g in groups], np.zeros(0, complex)),
        joined([g.label for g in groups], np.zeros(0, "<U16")),
        joined(pad, np.zeros((0, n_max, 3))),
        joined([string_loss_db(g, frequency_hz) for g in groups], np.zeros(0)))
