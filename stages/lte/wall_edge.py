"""Paths of one wall bounce and one edge diffraction: WD (tx → wall → edge → rx) and DW
(tx → edge → wall → rx), and the (wall, edge) pairs tried beyond the seen-and-lit rule: those
close in plan (``lte.wall_edge_radius_m``) and those in sight of each other
(``lte.wall_edge_view_rays``). The bounce is solved by imaging the transmitter (WD) or the
receiver (DW) in the wall, so the diffraction point (Fermat's principle on the edge) is exact
for the unfolded path; the bounce must land on the finite wall.
"""

from __future__ import annotations

import numba
import numpy as np

from stages.lte.paths import Interaction, PathGroup, diffracted_group
from stages.lte.settings import ChannelSettings
from stages.lte.specular import Planes, _on_plane_patch, _side
from stages.lte.utd import bound_floor, gain_clears
from stages.lte.walls import (
    WallQuads,
    empty_rows,
    fan_rays,
    fibonacci_sphere,
    first_hit_quads,
)
from stages.lte.wedges import Wedges, edge_point, lit_wedges_of
from stages.scene import Scene

WALL_EDGE_VIEW_SPACING_M = 10.0  # points along an edge that look for walls (median edge 10.5 m;
# 20 m loses 0.3 % of Sionna RT's paths on the Helsinki patches, bench/lte_vs_sionna.py)
_VIEW_BATCH_RAYS = 2_000_000  # rays per Open3D cast (≈ 48 MB of float32 rays)


@numba.njit(cache=True, nogil=True, inline="always")
def _wall_terms(i, nrm, off, p, q, z0, z1):  # pragma: no cover (compiled)
    """What :func:`_may_cross_wall` reads of wall i, once: its plane (normal, offset), base
    start, base direction and its inverse squared length, height range."""
    ux, uy = q[i, 0] - p[i, 0], q[i, 1] - p[i, 1]
    return (nrm[i, 0], nrm[i, 1], nrm[i, 2], off[i], p[i, 0], p[i, 1], ux, uy,
            1.0 / (ux * ux + uy * uy), z0[i], z1[i])


@numba.njit(cache=True, nogil=True, inline="always")
def _may_cross_wall(gx, gy, gz, d_m, wall, w, a, b):  # pragma: no cover (compiled)
    """False when no line from (gx, gy, gz) (an image d_m behind the wall, ``wall`` its
    :func:`_wall_terms`) to a point of edge w can cross the finite wall: the edge lies behind
    the wall, or, with both ends in front, the crossings of the lines to its two ends (between
    which every other crossing lies) fall to one side of the wall's base segment or above or
    below its height range (with 1e-9 to spare: the exact test follows). Branch-free: it runs
    on every candidate pair."""
    n0, n1, n2, offset, px, py, ux, uy, inv, lo, hi = wall
    d_a = n0 * a[w, 0] + n1 * a[w, 1] + n2 * a[w, 2] - offset
    d_b = n0 * b[w, 0] + n1 * b[w, 1] + n2 * b[w, 2] - offset
    # the image → each end meets the wall plane (used only when both ends are in front)
    t_a, t_b = d_m / (d_m + max(d_a, 1e-6)), d_m / (d_m + max(d_b, 1e-6))
    s_a = ((gx + t_a * (a[w, 0] - gx) - px) * ux + (gy + t_a * (a[w, 1] - gy) - py) * uy) * inv
    s_b = ((gx + t_b * (b[w, 0] - gx) - px) * ux + (gy + t_b * (b[w, 1] - gy) - py) * uy) * inv
    z_a, z_b = gz + t_a * (a[w, 2] - gz), gz + t_b * (b[w, 2] - gz)
    bounded = ((max(s_a, s_b) >= -1e-9) & (min(s_a, s_b) <= 1.0 + 1e-9)
               & (max(z_a, z_b) >= lo - 1e-9) & (min(z_a, z_b) <= hi + 1e-9))
    # one end behind the wall: no bound from the ends
    return (max(d_a, d_b) > 1e-6) & ((min(d_a, d_b) <= 1e-6) | bounded)


@numba.njit(cache=True, nogil=True, inline="always")
def _wall_edge_solve(i, w, wall_first, src_k, rx_k, img, d_m, nrm, off, p, q, z0, z1, a, b, e,
                     length, n0, nn, t0, n, wavenumber, floor):  # pragma: no cover (compiled)
    """The WD (``wall_first``: ``img`` the transmitter's image in wall i) or DW (``img`` the
    receiver's) path through wedge w, a pair :func:`_may_cross_wall` kept: (kept, Q [3] on the
    wall, D [3] on the edge); not kept where its :func:`~stages.lte.utd.gain_bound` at
    ``wavenumber`` lies under ``floor`` (amplitude; 0: none)."""
    none = (0.0, 0.0, 0.0)
    start, end = (img, rx_k) if wall_first else (src_k, img)
    kept, dx, dy, dz = edge_point(start, end, w, a, e, length, n0, nn)
    if kept and floor > 0.0:
        kept = gain_clears(start, end, dx, dy, dz, w, e, t0, n0, n, wavenumber, floor)
    if not kept:
        return False, none, none
    d_d = nrm[i, 0] * dx + nrm[i, 1] * dy + nrm[i, 2] * dz - off[i]
    if d_d <= 1e-6:
        return False, none, none
    t = d_d / (d_d + d_m)  # D → the image crosses wall i
    qx, qy, qz = dx + t * (img[0] - dx), dy + t * (img[1] - dy), dz + t * (img[2] - dz)
    return _on_plane_patch(qx, qy, qz, i, -1, p, q, z0, z1), (qx, qy, qz), (dx, dy, dz)


@numba.njit(cache=True, nogil=True, inline="always")
def _push(x, stamp, tag, cand, m):  # pragma: no cover (compiled)
    """Append ``x`` to ``cand[:m]`` unless already stamped with ``tag``; the new length."""
    if stamp[x] == tag:
        return m
    stamp[x] = tag
    cand[m] = x
    return m + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _emit(out, wall_first, k, i, w, qp, dp):  # pragma: no cover (compiled)
    """One WD/DW path onto the kernel's output lists."""
    out[0].append(wall_first)
    out[1].append(k)
    out[2].append(i)
    out[3].append(w)
    out[4].append(qp)
    out[5].append(dp)


@numba.njit(cache=True, nogil=True)
def _wall_edge_kernel(tx, rx, offsets, seen, sight_off, sight, lit, lit_wedge, near_off,
                      near_wedges, near_walls_off, near_walls, dw_off, dw_wedges, wd_off,
                      wd_walls, nrm, off, p, q, z0, z1, q_off, q_wedges, a, b, e, length, n0,
                      nn, t0, n, wavenumber, floor):  # pragma: no cover (compiled)
    """One wall bounce and one diffraction: WD (tx → wall → edge → rx, tx imaged in the wall)
    and DW (tx → edge → wall → rx, rx imaged in the wall). The edges receiver k sees: those on
    the walls it sees (``seen`` CSR) and those in its sight (``sight`` CSR); seen and lit, those
    on its seen walls that the transmitter lights (``lit``) and those in its sight that the
    transmitter lights (``lit_wedge``: in sight, on a lit wall or a lit roof). Candidate (wall,
    edge) pairs of receiver k: the wall seen and lit, the edge seen and lit; or, for pairs in
    the near relation (``near_*`` CSRs, wall → wedges and wedge → walls), the physical need of
    each order: DW's edge lit and its wall seen, WD's wall lit and its edge seen; and the same
    needs for the pairs seen in mirrors (``dw_*``: per position of ``seen``, the edges in that
    wall's mirror from the receiver; ``wd_*``: per wedge, the walls in whose mirror the
    transmitter sees it). Paths certainly under ``floor`` are left out
    (:func:`_wall_edge_solve`). Returns (wall first, node, wall, wedge, Q [3] on the wall,
    D [3] on the edge)."""
    n_walls = len(q_off) - 1
    wedge_stamp = np.full(len(length), -1, np.int64)
    wall_stamp = np.full(n_walls, -1, np.int64)
    tx_side = np.empty(n_walls)
    tx_img = np.empty((n_walls, 3))
    for i in range(n_walls):
        tx_side[i] = _side(nrm, off, i, tx)
        for c in range(3):
            tx_img[i, c] = tx[c] - 2.0 * tx_side[i] * nrm[i, c]
    cand = np.empty(len(length) + n_walls, np.int64)  # one wall's or one edge's partners
    hit = np.empty(len(length) + n_walls, np.bool_)  # ... that pass _may_cross_wall
    seen_edges = np.empty(len(length), np.int64)  # receiver k's: seen and lit ones first
    seen_lit_walls = np.empty(n_walls, np.int64)  # ... its seen, lit walls in front of tx
    out = ([True], [0], [0], [0], [(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)])  # typed, then emptied
    out[0].pop()
    out[1].pop()
    out[2].pop()
    out[3].pop()
    out[4].pop()
    out[5].pop()
    img = np.empty(3)
    tag = -1
    for k in range(rx.shape[0]):
        lo, hi = offsets[k], offsets[k + 1]
        tag += 1
        n_sl_walls = n_sl_wedges = n_seen = 0
        for lit_pass in (True, False):  # the edges receiver k sees, seen-and-lit ones first
            for jdx in range(lo, hi):
                quad = seen[jdx]
                if lit[quad] != lit_pass:
                    continue
                if lit_pass and tx_side[quad] > 0.0:
                    seen_lit_walls[n_sl_walls] = quad
                    n_sl_walls += 1
                for ldx in range(q_off[quad], q_off[quad + 1]):
                    n_seen = _push(q_wedges[ldx], wedge_stamp, tag, seen_edges, n_seen)
            for jdx in range(sight_off[k], sight_off[k + 1]):
                if lit_wedge[sight[jdx]] == lit_pass:
                    n_seen = _push(sight[jdx], wedge_stamp, tag, seen_edges, n_seen)
            if lit_pass:
                n_sl_wedges = n_seen
        for idx in range(lo, hi):  # DW: wall i seen; edges lit near it, or seen-and-lit
            i = seen[idx]
            d_m = _side(nrm, off, i, rx[k])
            if d_m <= 0.0:
                continue
            for c in range(3):
                img[c] = rx[k, c] - 2.0 * d_m * nrm[i, c]
            tag += 1
            m = 0
            for ndx in range(near_off[i], near_off[i + 1]):
                if lit_wedge[near_wedges[ndx]]:
                    m = _push(near_wedges[ndx], wedge_stamp, tag, cand, m)
            for ndx in range(dw_off[idx], dw_off[idx + 1]):
                if lit_wedge[dw_wedges[ndx]]:
                    m = _push(dw_wedges[ndx], wedge_stamp, tag, cand, m)
            for ldx in range(n_sl_wedges if lit[i] else 0):
                m = _push(seen_edges[ldx], wedge_stamp, tag, cand, m)
            wall = _wall_terms(i, nrm, off, p, q, z0, z1)
            for c in range(m):  # the cheap bound first, then the exact solution
                hit[c] = _may_cross_wall(img[0], img[1], img[2], d_m, wall, cand[c], a, b)
            for c in range(m):
                if not hit[c]:
                    continue
                kept, qp, dp = _wall_edge_solve(i, cand[c], False, tx, rx[k], img, d_m, nrm,
                                                off, p, q, z0, z1, a, b, e, length, n0, nn,
                                                t0, n, wavenumber, floor)
                if kept:
                    _emit(out, False, k, i, cand[c], qp, dp)
        for edx in range(n_seen):  # WD: edge w seen; lit walls near it, or seen and lit
            w = seen_edges[edx]
            tag += 1
            m = 0
            for ndx in range(near_walls_off[w], near_walls_off[w + 1]):
                m = _push(near_walls[ndx], wall_stamp, tag, cand, m)
            for ndx in range(wd_off[w], wd_off[w + 1]):
                m = _push(wd_walls[ndx], wall_stamp, tag, cand, m)
            for jdx in range(n_sl_walls if edx < n_sl_wedges else 0):
                m = _push(seen_lit_walls[jdx], wall_stamp, tag, cand, m)
            for c in range(m):
                i = cand[c]
                # short-circuit: behind the wall, the bound's divisions may meet a zero
                hit[c] = lit[i] and tx_side[i] > 0.0 and _may_cross_wall(
                    tx_img[i, 0], tx_img[i, 1], tx_img[i, 2], tx_side[i],
                    _wall_terms(i, nrm, off, p, q, z0, z1), w, a, b)
            for c in range(m):
                if not hit[c]:
                    continue
                i = cand[c]
                kept, qp, dp = _wall_edge_solve(i, w, True, tx, rx[k], tx_img[i], tx_side[i],
                                                nrm, off, p, q, z0, z1, a, b, e, length, n0,
                                                nn, t0, n, wavenumber, floor)
                if kept:
                    _emit(out, True, k, i, w, qp, dp)
    return out



@numba.njit(cache=True, nogil=True)
def _csr_subset(offsets: np.ndarray, ids: np.ndarray, keep: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover (compiled)
    """The CSR rows (``offsets`` [R+1], ``ids``) with only the ids where ``keep[id]``."""
    out_offsets = np.zeros(len(offsets), np.int64)
    out_ids = np.empty(len(ids), np.int64)
    m = 0
    for r in range(len(offsets) - 1):
        for j in range(offsets[r], offsets[r + 1]):
            if keep[ids[j]]:
                out_ids[m] = ids[j]
                m += 1
        out_offsets[r + 1] = m
    return out_offsets, out_ids[:m].copy()


def walls_seen_from_wedges(scene: Scene, quads: WallQuads, wedges: Wedges,
                           n_rays: int = ChannelSettings.wall_edge_view_rays,
                           spacing_m: float = WALL_EDGE_VIEW_SPACING_M
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Walls each edge sees: first hits of rays over the exterior of the wedge (in front of
    either face) from points every ``spacing_m`` along it (at least its midpoint),
    :data:`~stages.lte.wedges.VALIDATION_OFFSET_M` off the edge along the bisector.

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    wedges : Wedges
        Its wedges.
    n_rays : int
        Rays over the whole sphere per point (:func:`stages.lte.walls.fibonacci_sphere`);
        0: none.
    spacing_m : float
        Distance between the points along an edge, m.

    Returns
    -------
    (walls, wedges) : tuple of ndarray of int [P]
        The distinct (wall, wedge) pairs.
    """
    if n_rays <= 0 or len(wedges) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    points, edge = wedges.points_along(spacing_m)
    fan = fibonacci_sphere(n_rays)
    stamp = np.full(len(quads), -1, np.int64)
    found = []
    step = max(1, _VIEW_BATCH_RAYS // n_rays)
    for lo in range(0, len(edge), step):
        w = edge[lo:lo + step]
        front = _in_front_of_a_face(wedges.n0, wedges.nn, w, fan)  # [points, rays]
        rays, row = fan_rays(np.ascontiguousarray(points[lo:lo + step]), fan, front,
                             scene.origin_m)
        quad = first_hit_quads(scene, quads, rays)
        found.append(_distinct_pairs(quad, w[row], stamp))
    wall, wedge = (np.concatenate(x) for x in zip(*found, strict=True))
    order = np.lexsort((wedge, wall))
    return wall[order], wedge[order]


@numba.njit(cache=True, nogil=True)
def _in_front_of_a_face(n0, nn, wedge, fan):  # pragma: no cover (compiled)
    """[P, F]: whether each fan direction [F, 3] leaves the exterior of each point's wedge
    ``wedge`` [P] (in front of its 0-face or n-face, normals ``n0``, ``nn`` [E, 3])."""
    out = np.empty((len(wedge), len(fan)), np.bool_)
    for i in range(len(wedge)):
        w = wedge[i]
        for f in range(len(fan)):
            out[i, f] = ((n0[w, 0] * fan[f, 0] + n0[w, 1] * fan[f, 1] + n0[w, 2] * fan[f, 2] > 0.0)
                         | (nn[w, 0] * fan[f, 0] + nn[w, 1] * fan[f, 1] + nn[w, 2] * fan[f, 2]
                            > 0.0))
    return out


@numba.njit(cache=True, nogil=True)
def _distinct_pairs(quad, wedge, stamp):  # pragma: no cover (compiled)
    """The distinct (quad, wedge) pairs of hits ``quad`` [R] (−1: none) from ``wedge`` [R]
    (non-decreasing, also across calls), ``stamp`` [Q] the last wedge that met each quad."""
    out_q = np.empty(len(quad), np.int64)
    out_w = np.empty(len(quad), np.int64)
    m = 0
    for i in range(len(quad)):
        q = quad[i]
        if q >= 0 and stamp[q] != wedge[i]:
            stamp[q] = wedge[i]
            out_q[m], out_w[m] = q, wedge[i]
            m += 1
    return out_q[:m].copy(), out_w[:m].copy()  # not views of the batch-sized buffers


def near_walls_and_wedges(planes: Planes, wedges: Wedges, radius_m: float,
                          seen: tuple[np.ndarray, np.ndarray] | None = None
                          ) -> tuple[np.ndarray, ...]:
    """Walls and wedges less than ``radius_m`` apart in plan (the gap between the bounding
    circles of the wall's base segment and of the edge), and the (wall, wedge) pairs ``seen``
    (:func:`walls_seen_from_wedges`), both ways as CSR: (wall offsets [Q+1], wedges, wedge
    offsets [W+1], walls). ``radius_m`` ≤ 0 and no ``seen``: none."""
    from scipy.spatial import cKDTree

    n_walls = len(wedges.quad_offsets) - 1
    wall_mid = 0.5 * (planes.p[:n_walls] + planes.q[:n_walls])
    wall_half = 0.5 * np.linalg.norm(planes.q[:n_walls] - planes.p[:n_walls], axis=1)
    edge_mid = wedges.plan_mid_m
    edge_half = 0.5 * np.linalg.norm((wedges.b_m - wedges.a_m)[:, :2], axis=1)
    wall_of = wedge_of = np.zeros(0, np.int64)
    if n_walls and len(wedges) and radius_m > 0:
        pairs = cKDTree(wall_mid).sparse_distance_matrix(
            cKDTree(edge_mid), radius_m + wall_half.max() + edge_half.max(),
            output_type="ndarray")
        wall_of, wedge_of = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
        close = pairs["v"] - wall_half[wall_of] - edge_half[wedge_of] < radius_m
        wall_of, wedge_of = wall_of[close], wedge_of[close]
    if seen is not None and len(seen[0]):
        key = np.concatenate([wall_of, seen[0]]) * len(wedges) + np.concatenate([wedge_of,
                                                                                  seen[1]])
        if not (key[1:] > key[:-1]).all():  # distinct and in order already when they are
            key = np.unique(key)  # walls_seen_from_wedges's alone; else one per (wall, wedge)
        wall_of, wedge_of = key // len(wedges), key % len(wedges)
    by_wall = np.lexsort((wedge_of, wall_of))
    by_wedge = np.lexsort((wall_of, wedge_of))
    return (np.searchsorted(wall_of[by_wall], np.arange(n_walls + 1)), wedge_of[by_wall],
            np.searchsorted(wedge_of[by_wedge], np.arange(len(wedges) + 1)), wall_of[by_wedge])


def lit_relations(planes: Planes, wedges: Wedges, lit: np.ndarray,
                  lit_wedges: np.ndarray | None = None, near: tuple | None = None,
                  tx_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, tuple]:
    """What :func:`wall_edge_paths` needs of one transmitter, whatever the receivers: masks of
    the walls [Q] and wedges [W] it lights (``lit``, and :func:`lit_wedges_of` with
    ``lit_wedges``), and the ``near`` pairs (:func:`near_walls_and_wedges`; default: those
    within ``lte.wall_edge_radius_m``) narrowed to those ever tried: per wall its lit edges
    (DW), per edge its lit walls (WD); with the transmitter ``tx_m`` [3], only the WD walls its
    image can reach the edge through (:func:`walls_crossable`)."""
    lit_mask = np.zeros(len(planes.offset), bool)
    lit_mask[np.asarray(lit, np.int64)] = True
    lit_wedge = np.zeros(len(wedges), bool)
    lit_wedge[lit_wedges_of(wedges, lit, lit_wedges)] = True
    near = (near_walls_and_wedges(planes, wedges, ChannelSettings.wall_edge_radius_m)
            if near is None else near)
    wd = _csr_subset(*near[2:], lit_mask)
    if tx_m is not None:
        wd = walls_crossable(tx_m, planes, wedges, wd, lit_mask)
    return lit_mask, lit_wedge, (*_csr_subset(*near[:2], lit_wedge), *wd)


def walls_crossable(tx_m: np.ndarray, planes: Planes, wedges: Wedges,
                    walls_of_wedges: tuple[np.ndarray, np.ndarray], lit_mask: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The WD candidates of a CSR wedge → walls (offsets [W + 1], wall ids) that
    :func:`_wall_edge_kernel` can keep whatever the receiver: the wall lit (``lit_mask`` [Q])
    with the transmitter [3] in front of it, and a line from its image there to the edge able to
    cross the finite wall (:func:`_may_cross_wall`). The kernel tests these per receiver
    seeing the edge; here once per transmitter (on the 10k procedural city 7.5 % of its near
    pairs pass, 2026-12-25)."""
    return _crossable(np.asarray(tx_m, float), *walls_of_wedges, lit_mask, planes.normal,
                      planes.offset, planes.p, planes.q, planes.z0, planes.z1, wedges.a_m,
                      wedges.b_m)


@numba.njit(cache=True, nogil=True)
def _crossable(tx, offsets, ids, lit, nrm, off, p, q, z0, z1, a, b
               ):  # pragma: no cover (compiled)
    """:func:`walls_crossable`: the kernel's WD test, pair by pair."""
    out_offsets = np.zeros(len(offsets), np.int64)
    out_ids = np.empty(len(ids), np.int64)
    m = 0
    for w in range(len(offsets) - 1):
        for j in range(offsets[w], offsets[w + 1]):
            i = ids[j]
            d_tx = _side(nrm, off, i, tx)
            if lit[i] and d_tx > 0.0 and _may_cross_wall(
                    tx[0] - 2.0 * d_tx * nrm[i, 0], tx[1] - 2.0 * d_tx * nrm[i, 1],
                    tx[2] - 2.0 * d_tx * nrm[i, 2], d_tx,
                    _wall_terms(i, nrm, off, p, q, z0, z1), w, a, b):
                out_ids[m] = i
                m += 1
        out_offsets[w + 1] = m
    return out_offsets, out_ids[:m].copy()


def wall_edge_paths(tx_m: np.ndarray, rx_m: np.ndarray, wedges: Wedges, planes: Planes, seen,
                    lit: np.ndarray, lit_wedges: np.ndarray | None = None,
                    near: tuple | None = None, mirrored: tuple | None = None,
                    in_sight: tuple | None = None, frequency_hz: float | None = None,
                    floor_db: float | None = None, relations: tuple | None = None
                    ) -> list[PathGroup]:
    """Candidate WD and DW paths (not yet checked for occlusion), from
    :func:`_wall_edge_kernel`'s rules: the wall and the edge both seen by the receiver and lit
    by the transmitter (an edge seen: on a seen wall or in sight, ``in_sight``), and, for
    pairs in the ``near`` relation (close, or in sight of each other) or seen in a wall's
    mirror from the end that sees the bounce (``mirrored``), the transmitter lighting the
    first interaction and the receiver seeing the last (the first two rules symmetric in the
    two ends, so that the candidates stay reciprocal; the mirror rule looks from each end
    through the wall next to it, for DW from the receiver and for WD from the transmitter).

    Parameters
    ----------
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    wedges : Wedges
        The scene's wedges.
    planes : Planes
        The walls' planes (:class:`stages.lte.specular.Planes`).
    seen : tuple
        CSR (offsets [N + 1], wall ids) of the walls each receiver sees.
    lit : ndarray of int
        Walls the transmitter lights.
    lit_wedges : ndarray of int, optional
        Wedges it lights besides those of the ``lit`` walls (:func:`lit_wedges_of`).
    near : tuple, optional
        :func:`near_walls_and_wedges` of the scene (default: none).
    mirrored : tuple, optional
        The WD / DW pairs seen in mirrors (:func:`stages.lte.mirrors.mirrored_pairs`);
        default: none.
    in_sight : tuple, optional
        CSR (offsets [N + 1], wedge ids) of the edges each receiver has in sight; default:
        none.
    frequency_hz, floor_db : float, optional
        With both, the candidates whose gain is certainly under ``floor_db`` (dB,
        :func:`stages.lte.utd.gain_bound`) are not returned.
    relations : tuple, optional
        :func:`lit_relations` of ``lit``, ``lit_wedges`` and ``near``, when the caller keeps
        them per transmitter (found here when not given).

    Returns
    -------
    list of PathGroup
        WD, then DW.
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    offsets, seen_ids = seen
    walls = (planes.normal, planes.offset, planes.p, planes.q, planes.z0, planes.z1)
    lit_mask, lit_wedge, near = (lit_relations(planes, wedges, lit, lit_wedges, near, tx)
                                 if relations is None else relations)
    if mirrored is None:
        mirrored = (*empty_rows(len(seen_ids)), *empty_rows(len(wedges)))
    in_sight = empty_rows(len(rx)) if in_sight is None else in_sight
    f, k, i, w, qp, d = _wall_edge_kernel(tx, rx, offsets, seen_ids, *in_sight, lit_mask,
                                          lit_wedge, *near, *mirrored, *walls,
                                          wedges.quad_offsets, wedges.quad_wedges, wedges.a_m,
                                          wedges.b_m, wedges.e, wedges.length_m, wedges.n0,
                                          wedges.nn, wedges.t0, wedges.n,
                                          *bound_floor(frequency_hz, floor_db))
    f, k, i, w = (np.array(x, np.int64) for x in (f, k, i, w))
    qp, d = (np.array(x, float).reshape(-1, 3) for x in (qp, d))
    groups = []
    for kinds, sel in (((Interaction.WALL, Interaction.EDGE), f == 1),
                       ((Interaction.EDGE, Interaction.WALL), f == 0)):
        pts = [qp[sel], d[sel]] if kinds[0] == Interaction.WALL else [d[sel], qp[sel]]
        normals = [planes.normal[i[sel]] if kind == Interaction.WALL else None
                   for kind in kinds]
        groups.append(diffracted_group(tx, rx, k[sel], w[sel], kinds, pts, normals))
    return groups
