"""Specular paths by the image method over sequences of reflecting planes: building walls and
the ground, up to two bounces (G, W, WW, WG, GW).

Candidate sequences come from ray shooting at both ends (:mod:`stages.lte.walls`): the first
bounce is on a wall the transmitter lights or the ground, the last on a wall the receiver sees
or the ground. Each sequence is solved exactly: the transmitter is mirrored in the planes in
order, the receiver is joined to the last image, and the crossing points are traced back
(Born & Wolf's image construction). A path is kept when every reflection point lies on its
finite wall (the ground is unbounded) and, later, when every leg is clear. The ground plane is
the one of the facet under each receiver (:mod:`stages.lte.ground`; z = 0 on flat ground).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from stages.lte.paths import Interaction, PathGroup
from stages.lte.walls import WallQuads


@dataclass(frozen=True)
class Planes:
    """Reflecting planes: the wall quads, then the ground z = 0 as the last plane.

    ``normal`` [P, 3] outward unit normals, ``offset`` [P] (n·x = offset on the plane);
    ``p``, ``q`` [P, 2] wall base segment, ``z0``, ``z1`` [P] its height range (the ground's
    entries are unused: it is unbounded).
    """

    normal: np.ndarray
    offset: np.ndarray
    p: np.ndarray
    q: np.ndarray
    z0: np.ndarray
    z1: np.ndarray

    @classmethod
    def from_quads(cls, quads: WallQuads) -> Planes:
        """The walls' planes followed by the ground plane z = 0."""
        w = len(quads)
        normal = np.zeros((w + 1, 3))
        normal[:w, :2], normal[w] = quads.n, (0.0, 0.0, 1.0)
        pad2 = np.zeros((1, 2))
        return cls(normal, np.append(quads.offset, 0.0), np.vstack([quads.p, pad2]),
                   np.vstack([quads.q, pad2]), np.append(quads.z0, 0.0), np.append(quads.z1, 0.0))

    @property
    def ground(self) -> int:
        """Index of the ground plane."""
        return len(self.offset) - 1


@numba.njit(cache=True, nogil=True, inline="always")
def _on_plane_patch(x, y, z, i, ground, p, q, z0, z1):  # pragma: no cover (compiled)
    if i == ground:
        return True
    dx, dy = q[i, 0] - p[i, 0], q[i, 1] - p[i, 1]
    s = ((x - p[i, 0]) * dx + (y - p[i, 1]) * dy) / (dx * dx + dy * dy)
    return 0.0 <= s <= 1.0 and z0[i] <= z <= z1[i]


@numba.njit(cache=True, nogil=True, inline="always")
def _side(nrm, off, i, x):  # pragma: no cover (compiled)
    return nrm[i, 0] * x[0] + nrm[i, 1] * x[1] + nrm[i, 2] * x[2] - off[i]


@numba.njit(cache=True, nogil=True)
def _single_kernel(tx, rx, offsets, seen, ground, g_nrm, g_off, nrm, off, p, q, z0,
                   z1):  # pragma: no cover (compiled)
    """One bounce on plane i (seen walls and receiver k's ground plane): (node, i, Q [3])."""
    out_k = []
    out_i = []
    out_q = []
    img = np.empty(3)
    pt = np.empty(3)
    for k in range(rx.shape[0]):
        nrm[ground] = g_nrm[k]
        off[ground] = g_off[k]
        for idx in range(offsets[k], offsets[k + 1] + 1):
            i = seen[idx] if idx < offsets[k + 1] else ground
            d_tx, d_rx = _side(nrm, off, i, tx), _side(nrm, off, i, rx[k])
            if d_tx <= 0.0 or d_rx <= 0.0:
                continue
            s = d_rx / (d_rx + d_tx)  # along rx → image(tx)
            for c in range(3):
                img[c] = tx[c] - 2.0 * d_tx * nrm[i, c]
                pt[c] = rx[k, c] + s * (img[c] - rx[k, c])
            if _on_plane_patch(pt[0], pt[1], pt[2], i, ground, p, q, z0, z1):
                out_k.append(k)
                out_i.append(i)
                out_q.append((pt[0], pt[1], pt[2]))
    return out_k, out_i, out_q


@numba.njit(cache=True, nogil=True, inline="always")
def _wall_wall_points(i, j, rx, k, d_rx, image, idx, d_tx, ground, nrm, off, p, q, z0,
                      z1):  # pragma: no cover (compiled)
    """The path tx → plane i → plane j → receiver k by the double image (``image[idx]``: tx's
    image in i; ``d_tx``, ``d_rx``: tx's and rx's distances from i and j): (kept, Q1, Q2),
    kept when both points lie on their finite planes."""
    none = (0.0, 0.0, 0.0)
    t1 = (image[idx, 0], image[idx, 1], image[idx, 2])
    d_t1 = nrm[j, 0] * t1[0] + nrm[j, 1] * t1[1] + nrm[j, 2] * t1[2] - off[j]
    if d_t1 <= 0.0:
        return False, none, none
    s = d_rx / (d_rx + d_t1)  # rx → image(image(tx)) crosses plane j
    x2 = rx[k, 0] + s * (t1[0] - 2.0 * d_t1 * nrm[j, 0] - rx[k, 0])
    y2 = rx[k, 1] + s * (t1[1] - 2.0 * d_t1 * nrm[j, 1] - rx[k, 1])
    z2 = rx[k, 2] + s * (t1[2] - 2.0 * d_t1 * nrm[j, 2] - rx[k, 2])
    if not _on_plane_patch(x2, y2, z2, j, ground, p, q, z0, z1):
        return False, none, none
    d_q2 = nrm[i, 0] * x2 + nrm[i, 1] * y2 + nrm[i, 2] * z2 - off[i]
    if d_q2 <= 0.0:
        return False, none, none
    s2 = d_q2 / (d_q2 + d_tx)  # Q2 → image(tx) crosses plane i
    x1, y1, z_1 = x2 + s2 * (t1[0] - x2), y2 + s2 * (t1[1] - y2), z2 + s2 * (t1[2] - z2)
    if not _on_plane_patch(x1, y1, z_1, i, ground, p, q, z0, z1):
        return False, none, none
    return True, (x1, y1, z_1), (x2, y2, z2)


@numba.njit(cache=True, nogil=True)
def _rows_by_wall(offsets, seen, n_planes):  # pragma: no cover (compiled)
    """The CSR ``seen`` turned round: (walls [S] in order of first sight, offsets [S + 1],
    positions in ``seen`` [len(seen)], the receiver of each position [len(seen)])."""
    row = np.empty(len(seen), np.int64)
    for k in range(len(offsets) - 1):
        row[offsets[k]:offsets[k + 1]] = k
    slot = np.full(n_planes, -1, np.int64)
    walls = np.empty(len(seen), np.int64)
    count = np.zeros(len(seen) + 1, np.int64)
    n_slots = 0
    for j in seen:
        if slot[j] < 0:
            slot[j] = n_slots
            walls[n_slots] = j
            n_slots += 1
        count[slot[j] + 1] += 1
    by_off = np.cumsum(count[:n_slots + 1])
    fill = by_off[:-1].copy()
    positions = np.empty(len(seen), np.int64)
    for jdx in range(len(seen)):
        s = slot[seen[jdx]]
        positions[fill[s]] = jdx
        fill[s] += 1
    return walls[:n_slots], by_off, positions, row


@numba.njit(cache=True, nogil=True)
def _double_kernel(tx, rx, offsets, seen, lit, ground, g_nrm, g_off, nrm, off, p, q, z0,
                   z1):  # pragma: no cover (compiled)
    """Two bounces tx → plane i (lit walls and the ground) → plane j (seen walls and the
    ground) → rx, the ground being receiver k's ground plane: (node, i, j, Q1 [3], Q2 [3]),
    by receiver, seen wall (ground last) and lit wall (ground last).

    The transmitter's side of each lit wall and its image there are the same for every
    receiver: computed once, the walls it stands behind dropped. Wall-wall pairs go by seen
    wall j: the lit walls that may precede it are found once, with their double images in
    j's frame; per receiver seeing j, a branch-free test of where the line to each double
    image crosses j's plane keeps the few that land on the wall (with 1e-6 to spare: the
    exact test :func:`_wall_wall_points` decides). Pairs with the ground follow per receiver.
    Same paths, in the same order, as trying every pair per receiver: 4–5× faster on the
    demo's chunks."""
    out_k = []
    out_i = []
    out_j = []
    out_q1 = []
    out_q2 = []
    out_key = []  # (position of (k, j) in the order above) × (lit walls + 1) + i's position
    front = np.empty(lit.shape[0] + 1, np.int64)  # the lit walls tx stands in front of, + ground
    side = np.empty(lit.shape[0] + 1)
    image = np.empty((lit.shape[0] + 1, 3))
    n_front = 0
    for i in lit:
        d_tx = _side(nrm, off, i, tx)
        if d_tx > 0.0:
            front[n_front], side[n_front] = i, d_tx
            for c in range(3):
                image[n_front, c] = tx[c] - 2.0 * d_tx * nrm[i, c]
            n_front += 1
    stride = n_front + 1
    cand = np.empty(n_front, np.int64)
    u_img = np.empty(n_front)  # double image: along j's base (0..1), behind j (m), height (m)
    d_img = np.empty(n_front)
    z_img = np.empty(n_front)
    hit = np.empty(n_front, np.bool_)  # per lit wall, then per candidate: the test passed
    # the lit walls' arrays, one per coordinate (the test below vectorises over them)
    im0, im1, im2 = image[:n_front, 0].copy(), image[:n_front, 1].copy(), image[:n_front, 2].copy()
    fp0, fp1 = p[front[:n_front], 0], p[front[:n_front], 1]
    fq0, fq1 = q[front[:n_front], 0], q[front[:n_front], 1]
    fn0, fn1, f_off = nrm[front[:n_front], 0], nrm[front[:n_front], 1], off[front[:n_front]]
    walls, by_off, positions, row = _rows_by_wall(offsets, seen, len(off))
    for s_j in range(len(walls)):  # wall i → wall j
        j = walls[s_j]
        ux, uy = q[j, 0] - p[j, 0], q[j, 1] - p[j, 1]
        inv = 1.0 / (ux * ux + uy * uy)
        nj0, nj1, nj2, off_j = nrm[j, 0], nrm[j, 1], nrm[j, 2], off[j]
        pj0, pj1, qj0, qj1 = p[j, 0], p[j, 1], q[j, 0], q[j, 1]
        # necessary whatever the receiver: tx's image in i in front of j, and each wall
        # partly in front of the other's plane (the bounce on i lies in front of j, the one on
        # j in front of i; both walls are vertical: the ends of their base segments bound it)
        for idx in range(n_front):
            d_img[idx] = nj0 * im0[idx] + nj1 * im1[idx] + nj2 * im2[idx] - off_j
            hit[idx] = ((front[idx] != j) & (d_img[idx] > 0.0)
                        & (max(nj0 * fp0[idx] + nj1 * fp1[idx],
                               nj0 * fq0[idx] + nj1 * fq1[idx]) - off_j > -1e-9)
                        & (max(fn0[idx] * pj0 + fn1[idx] * pj1,
                               fn0[idx] * qj0 + fn1[idx] * qj1) - f_off[idx] > -1e-9))
        m = 0
        for idx in range(n_front):
            if hit[idx]:
                d_t1 = d_img[idx]
                x2 = image[idx, 0] - 2.0 * d_t1 * nrm[j, 0]
                y2 = image[idx, 1] - 2.0 * d_t1 * nrm[j, 1]
                cand[m], d_img[m], z_img[m] = idx, d_t1, image[idx, 2] - 2.0 * d_t1 * nrm[j, 2]
                u_img[m] = ((x2 - p[j, 0]) * ux + (y2 - p[j, 1]) * uy) * inv
                m += 1
        for pos in positions[by_off[s_j]:by_off[s_j + 1]]:
            k = row[pos]
            d_rx = _side(nrm, off, j, rx[k])
            if d_rx <= 0.0:
                continue
            u_rx = ((rx[k, 0] - p[j, 0]) * ux + (rx[k, 1] - p[j, 1]) * uy) * inv
            z_rx, lo, hi = rx[k, 2], z0[j] - 1e-6, z1[j] + 1e-6
            for c in range(m):  # affine: the crossing's u and z are those of the line, times
                den = d_rx + d_img[c]  # the line's length in d (> 0): no division
                u = u_rx * d_img[c] + d_rx * u_img[c]
                z = z_rx * d_img[c] + d_rx * z_img[c]
                hit[c] = ((u > -1e-6 * den) & (u < (1.0 + 1e-6) * den) & (z > lo * den)
                          & (z < hi * den))
            for c in range(m):
                if not hit[c]:
                    continue
                idx = cand[c]
                kept, q1, q2 = _wall_wall_points(front[idx], j, rx, k, d_rx, image, idx,
                                                 side[idx], ground, nrm, off, p, q, z0, z1)
                if kept:
                    out_k.append(k)
                    out_i.append(front[idx])
                    out_j.append(j)
                    out_q1.append(q1)
                    out_q2.append(q2)
                    out_key.append((pos + k) * stride + idx)
    for k in range(rx.shape[0]):  # the ground first or second: receiver k's ground plane
        nrm[ground] = g_nrm[k]
        off[ground] = g_off[k]
        front[n_front] = ground  # the last slot
        side[n_front] = _side(nrm, off, ground, tx)
        for c in range(3):
            image[n_front, c] = tx[c] - 2.0 * side[n_front] * nrm[ground, c]
        for jdx in range(offsets[k], offsets[k + 1] + 1):
            j = seen[jdx] if jdx < offsets[k + 1] else ground
            d_rx = _side(nrm, off, j, rx[k])
            if d_rx <= 0.0:
                continue
            for idx in range(n_front + 1) if j == ground else range(n_front, n_front + 1):
                i, d_tx = front[idx], side[idx]
                if i == j or d_tx <= 0.0:
                    continue
                kept, q1, q2 = _wall_wall_points(i, j, rx, k, d_rx, image, idx, d_tx, ground,
                                                 nrm, off, p, q, z0, z1)
                if kept:
                    out_k.append(k)
                    out_i.append(i)
                    out_j.append(j)
                    out_q1.append(q1)
                    out_q2.append(q2)
                    out_key.append((jdx + k) * stride + idx)
    order = np.argsort(np.array(out_key, np.int64))
    return ([out_k[x] for x in order], [out_i[x] for x in order], [out_j[x] for x in order],
            [out_q1[x] for x in order], [out_q2[x] for x in order])


def _group(tx, rx, node, plane_ids: list[np.ndarray], points: list[np.ndarray],
           planes: Planes, ground: tuple[np.ndarray, np.ndarray]) -> PathGroup:
    m, k = len(node), len(plane_ids)
    verts = np.empty((m, k + 2, 3))
    verts[:, 0], verts[:, -1] = tx, rx[node]
    for b, pts in enumerate(points):
        verts[:, b + 1] = pts
    ids = np.stack(plane_ids, 1) if k else np.zeros((m, 0), np.int64)
    is_ground = ids == planes.ground
    normal = planes.normal[ids]
    normal[is_ground] = np.broadcast_to(ground[0][node][:, None], normal.shape)[is_ground]
    interaction = np.where(is_ground, Interaction.GROUND, Interaction.WALL).astype(np.int8)
    return PathGroup(node, verts, interaction, normal, np.full((m, k), -1, np.int64))


def specular_paths(tx_m: np.ndarray, rx_m: np.ndarray, planes: Planes, seen, lit: np.ndarray,
                   max_reflections: int, ground: tuple[np.ndarray, np.ndarray]
                   ) -> list[PathGroup]:
    """Direct and specular path candidates (not yet checked for occlusion), by the image
    method.

    Parameters
    ----------
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    planes : Planes
        Walls and the ground.
    seen : tuple
        CSR (offsets [N + 1], wall ids) of the walls each receiver sees.
    lit : ndarray of int
        Walls the transmitter lights.
    max_reflections : int
        Bounces per path, ground included.
    ground : (normal [N, 3], offset [N])
        Each receiver's ground plane (:meth:`stages.lte.ground.Ground.plane_under`).

    Returns
    -------
    list of PathGroup
        One per number of bounces.
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    offsets, seen_ids = seen
    g = (np.ascontiguousarray(ground[0], float), np.ascontiguousarray(ground[1], float))
    # the kernels write each receiver's ground plane into the ground row: work on copies
    arrays = (planes.normal.copy(), planes.offset.copy(), planes.p, planes.q, planes.z0,
              planes.z1)
    groups = [_group(tx, rx, np.arange(len(rx)), [], [], planes, g)]
    if max_reflections >= 1:
        k, i, qp = _single_kernel(tx, rx, offsets, seen_ids, planes.ground, *g, *arrays)
        groups.append(_group(tx, rx, np.array(k, np.int64), [np.array(i, np.int64)],
                             [np.array(qp, float).reshape(-1, 3)], planes, g))
    if max_reflections >= 2:
        k, i, j, q1, q2 = _double_kernel(tx, rx, offsets, seen_ids,
                                         np.asarray(lit, np.int64), planes.ground, *g, *arrays)
        groups.append(_group(tx, rx, np.array(k, np.int64),
                             [np.array(i, np.int64), np.array(j, np.int64)],
                             [np.array(q1, float).reshape(-1, 3),
                              np.array(q2, float).reshape(-1, 3)], planes, g))
    return groups
