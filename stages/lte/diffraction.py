"""First-order edge diffraction paths: D, GD (a ground bounce before the edge) and DG (after
it), by Fermat's principle on each edge; with one wall bounce (WD, DW) in
:mod:`stages.lte.wall_edge`, and the coefficient in :mod:`stages.lte.utd`.

The diffraction point is where the unfolded path meets the edge line at equal angles (Fermat's
principle / Keller's cone): for source and observer at distances ρ', ρ from the edge line and
abscissas a', a along it, s = a' + (a − a') ρ' / (ρ' + ρ); only points inside the finite edge
are kept (:func:`stages.lte.wedges.edge_point`). Since 0 < s < ℓ (ℓ the edge's length) reads
−a'·ρ/ρ' < a < ℓ + (ℓ − a')·ρ/ρ', a box of receivers (bounds on a and ρ) rules a lit wedge out
for all of them at once (:func:`lit_reach`), as does the one-edge gain bound over the box's
angles and distances (:func:`stages.lte.utd.box_gain_clears`): with 8 receivers to a box, 21 %
of the lit wedges' candidates pass the first on the 10k procedural city (17 % meet their edge)
and 7 % both.
"""

from __future__ import annotations

import numba
import numpy as np

from stages.lte.ground import crossing, mirror
from stages.lte.paths import Interaction, PathGroup, diffracted_group
from stages.lte.specular import Planes
from stages.lte.utd import _angle, bound_floor, box_gain_clears, gain_clears
from stages.lte.wall_edge import wall_edge_paths
from stages.lte.walls import empty_rows
from stages.lte.wedges import Wedges, edge_frame, edge_point_from, lit_wedges_of

BOX_RECEIVERS = 8  # receivers per box of the lit wedges' reach test (:func:`lit_reach`): on a
# 256-node chunk of the 10k procedural city 19 / 21 / 27 / 35 % of the lit wedges' candidates
# pass at 4 / 8 / 16 / 32, 17 % meet their edge (2026-12-25)


def receiver_boxes(points_m: np.ndarray, size: int = BOX_RECEIVERS) -> np.ndarray:
    """Each receiver's box [N] (int): ``points_m`` [N, ≥2] (ENU m) in Morton order of their
    plan position on a 1 m grid, cut into runs of ``size``."""
    xy = np.asarray(points_m, float)[:, :2]
    if len(xy) == 0:
        return np.zeros(0, np.int64)
    q = np.floor(xy - xy.min(axis=0)).astype(np.uint64)
    key = np.zeros(len(xy), np.uint64)
    for b in range(32):  # interleave the bits of the two cell indices
        key |= ((q[:, 0] >> np.uint64(b)) & np.uint64(1)) << np.uint64(2 * b)
        key |= ((q[:, 1] >> np.uint64(b)) & np.uint64(1)) << np.uint64(2 * b + 1)
    box = np.empty(len(xy), np.int64)
    box[np.argsort(key, kind="stable")] = np.arange(len(xy)) // size
    return box


@numba.njit(cache=True, nogil=True, inline="always")
def _dot_off(x, w, a, u):  # pragma: no cover (compiled)
    """(x − a_w) · u_w: a point's offset from wedge ``w``'s end along a unit vector of it."""
    return (x[0] - a[w, 0]) * u[w, 0] + (x[1] - a[w, 1]) * u[w, 1] + (x[2] - a[w, 2]) * u[w, 2]


@numba.njit(cache=True, nogil=True)
def lit_reach(src, shared, dst, box, n_box, lit, a, e, length, t0, n0, n, wavenumber,
              floor):  # pragma: no cover (compiled)
    """Whether a lit wedge's diffraction point can fall inside its edge, on a path that may
    clear the floor, for some receiver of a box: [C, n_box, len(lit)] (bool) for the C cases'
    sources ``src`` [C, N, 3] (only the ``shared`` ones, [C], are tested: the others are all
    True), ends ``dst`` [C, N, 3], receivers in boxes ``box`` [N] and wedges ``lit``.

    In the edge frame (abscissa a, distance ρ; the source's a', ρ' > 0) the point lies inside
    where −a'q < a < ℓ + (ℓ − a')q, q = ρ/ρ' (module docstring); over a box a takes the range
    of a linear function, ρ (1-Lipschitz) the centre's ± the half-diagonal h, and both bounds
    are linear in q: False where no (a, q) of those ranges meets them, with 1e-6 m to spare
    (the exact test asks 1e-6 m inside the edge). With ``floor`` > 0 (amplitude, at
    ``wavenumber``), also False where :func:`~stages.lte.utd.box_gain_clears` says no path to
    the box clears it: the receivers' angle around the edge within asin(h/ρ_c) of the
    centre's, s ≥ ρ_c − h, s' and sin β0 at their least over the edge (no bound where the
    box's angles wrap past the faces' 0 = 2π)."""
    n_cases, n_lit = src.shape[0], len(lit)
    lo = np.full((n_cases, n_box, 3), np.inf)
    hi = np.full((n_cases, n_box, 3), -np.inf)
    for c in range(n_cases):
        for k in range(dst.shape[1]):
            for d in range(3):
                lo[c, box[k], d] = min(lo[c, box[k], d], dst[c, k, d])
                hi[c, box[k], d] = max(hi[c, box[k], d], dst[c, k, d])
    half = 0.5 * (hi - lo)  # [C, boxes, 3]
    centre = lo + half
    diagonal = np.sqrt((half * half).sum(axis=2))  # [C, boxes]
    reach = np.ones((n_cases, n_box, n_lit), np.bool_)
    for c in range(n_cases):
        if not shared[c]:
            continue
        for j in range(n_lit):
            w = lit[j]
            at, rt = edge_frame(src[c, 0], w, a, e)
            if rt < 1e-9:
                continue
            ell = length[w]
            phi_p = _angle(_dot_off(src[c, 0], w, a, n0), _dot_off(src[c, 0], w, a, t0))
            s_p_min = np.sqrt(rt * rt + max(0.0, -at, at - ell) ** 2)
            sin_b0_min = rt / np.sqrt(rt * rt + max(abs(at), abs(ell - at)) ** 2)
            for g in range(n_box):
                ac, rc = edge_frame(centre[c, g], w, a, e)
                spread = (abs(e[w, 0]) * half[c, g, 0] + abs(e[w, 1]) * half[c, g, 1]
                          + abs(e[w, 2]) * half[c, g, 2])
                h = diagonal[c, g]
                q0, q1 = max(rc - h, 0.0) / rt, (rc + h) / rt
                low = min(-at * q0, -at * q1)
                up = max(ell + (ell - at) * q0, ell + (ell - at) * q1)
                ok = (ac + spread > low - 1e-6) & (ac - spread < up + 1e-6)
                if ok and floor > 0.0 and rc > h * (1.0 + 1e-9) + 1e-9:
                    turn = np.arcsin(h / rc) * (1.0 + 1e-9) + 1e-12
                    phi_c = _angle(_dot_off(centre[c, g], w, a, n0),
                                   _dot_off(centre[c, g], w, a, t0))
                    if turn <= phi_c < 2 * np.pi - turn:  # the range does not wrap
                        ok = box_gain_clears(phi_p, phi_c, turn, sin_b0_min, s_p_min, rc - h,
                                             n[w], wavenumber, floor)
                reach[c, g, j] = ok
    return reach


@numba.njit(cache=True, nogil=True)
def _edge_kernel(src, shared, dst, offsets, seen, q_off, q_wedges, a, e, length, n0, nn, t0, n,
                 lit_row, sight_off, sight, mid, radius_m, wavenumber, floor, box,
                 reach):  # pragma: no cover (compiled)
    """Diffraction points on the wedges of the walls each receiver sees, for C cases at once
    (D, and GD, DG: the same wedges tried, each with its unfolded ends): (case, node, wedge,
    D [3]), by receiver and wedge.

    ``src`` [C, N, 3] (a transmitter or its image, per receiver; ``shared`` [C]: one for all,
    framed once per wedge) and ``dst`` [C, N, 3] (a receiver or its image). Of the wedges of
    row ``lit_row`` (the lit ones), those whose midpoint ``mid`` [W, 2] lies within
    ``radius_m`` of ``dst`` in plan are tried only when in the receiver's sight (``sight``
    CSR; ``radius_m`` < 0: all tried). A point whose path's
    :func:`~stages.lte.utd.gain_bound` at ``wavenumber`` lies under ``floor`` (amplitude; 0:
    none) is dropped (:func:`~stages.lte.utd.gain_clears`). The lit row's wedges are tried
    only where :func:`lit_reach`'s ``reach`` [C, boxes, lit] holds for the receiver's ``box``
    [N]."""
    n_cases, n_w = src.shape[0], len(length)
    stamp = np.full(n_w, -1, np.int64)
    in_sight = np.full(n_w, -1, np.int64)
    out_c, out_k, out_w, out_d = [0], [0], [0], [(0.0, 0.0, 0.0)]  # typed, then emptied
    out_c.pop()
    out_k.pop()
    out_w.pop()
    out_d.pop()
    r2 = radius_m * radius_m
    src_at = np.empty((n_cases, n_w))  # the shared sources' edge frames, as met
    src_rt = np.empty((n_cases, n_w))
    framed = np.zeros((n_cases, n_w), np.bool_)
    at = rt = 0.0
    for k in range(dst.shape[1]):
        for idx in range(sight_off[k], sight_off[k + 1]):
            in_sight[sight[idx]] = k
        for idx in range(offsets[k], offsets[k + 1]):
            quad = seen[idx]
            for jdx in range(q_off[quad], q_off[quad + 1]):
                w = q_wedges[jdx]
                if stamp[w] == k:
                    continue
                stamp[w] = k
                lit_j = jdx - q_off[quad] if quad == lit_row else -1
                aimed = lit_j >= 0 and radius_m >= 0.0 and in_sight[w] != k
                for c in range(n_cases):
                    if lit_j >= 0 and not reach[c, box[k], lit_j]:
                        continue
                    if aimed and (mid[w, 0] - dst[c, k, 0]) ** 2 \
                            + (mid[w, 1] - dst[c, k, 1]) ** 2 <= r2:
                        continue
                    if shared[c]:
                        if not framed[c, w]:
                            src_at[c, w], src_rt[c, w] = edge_frame(src[c, 0], w, a, e)
                            framed[c, w] = True
                        at, rt = src_at[c, w], src_rt[c, w]
                    else:
                        at, rt = edge_frame(src[c, k], w, a, e)
                    kept, dx, dy, dz = edge_point_from(at, rt, src[c, k], dst[c, k], w, a, e,
                                                       length, n0, nn)
                    if kept and floor > 0.0:
                        kept = gain_clears(src[c, k], dst[c, k], dx, dy, dz, w, e, t0, n0, n,
                                           wavenumber, floor)
                    if kept:
                        out_c.append(c)
                        out_k.append(k)
                        out_w.append(w)
                        out_d.append((dx, dy, dz))
    return out_c, out_k, out_w, out_d


def edge_paths(tx_m: np.ndarray, rx_m: np.ndarray, wedges: Wedges, seen, with_ground: bool,
               ground: tuple[np.ndarray, np.ndarray], lit: np.ndarray | None = None,
               lit_wedges: np.ndarray | None = None, in_sight: tuple | None = None,
               sight_radius_m: float = 0.0, frequency_hz: float | None = None,
               floor_db: float | None = None) -> list[PathGroup]:
    """Candidate D, GD and DG paths (not yet checked for occlusion).

    D and, with ``with_ground``, GD (ground bounce before the edge) and DG (after it); ground
    bounces are solved by imaging the transmitter or the receiver in the receiver's ground
    plane (z = 0 on flat ground), so the diffraction point (Fermat's principle on the edge) is
    exact for the unfolded path. They try the wedges of the receiver's seen walls and the lit
    wedges, those of the lit within ``sight_radius_m`` only when in the receiver's sight: the
    last leg of D and GD leaves the edge for the receiver, and DG's leg to the ground bounce
    runs under the receiver's sightline to the edge along the same plan line, so on a 2.5-D
    city (solid under every roof) it is blocked wherever that sightline is.

    Parameters
    ----------
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    wedges : Wedges
        The scene's wedges; those of the walls each receiver sees are tried, and with ``lit``
        those the transmitter lights (a distant roof edge over a wall whose foot is hidden
        falls between the rings of the receiver's fan).
    seen : tuple
        CSR (offsets [N + 1], wall ids) of the walls each receiver sees
        (:func:`stages.lte.walls.walls_seen`).
    with_ground : bool
        Add GD and DG.
    ground : (normal [N, 3], offset [N])
        Each receiver's ground plane (:meth:`stages.lte.ground.Ground.plane_under`).
    lit : ndarray of int, optional
        Walls the transmitter lights: their wedges and ``lit_wedges`` join every receiver's
        candidates (:func:`lit_wedges_of`).
    lit_wedges : ndarray of int, optional
        Wedges the transmitter lights besides those of the ``lit`` walls.
    in_sight : tuple, optional
        CSR (offsets [N + 1], wedge ids) of the edges each receiver has in sight
        (:func:`stages.lte.sight.wedges_in_sight`); default: none.
    sight_radius_m : float
        The radius ``in_sight`` was aimed within: of the lit wedges, those this close to the
        receiver (their midpoint, in plan) are tried only when in its sight; 0: all lit
        wedges are tried.
    frequency_hz, floor_db : float, optional
        With both, the candidates whose gain is certainly under ``floor_db`` (dB,
        :func:`stages.lte.utd.gain_bound`) are not returned.

    Returns
    -------
    list of PathGroup
        D, then GD and DG.
    """
    tx, rx = np.asarray(tx_m, float), np.asarray(rx_m, float).reshape(-1, 3)
    offsets, seen_ids = seen
    g_n, g_c = ground
    tx_n = np.broadcast_to(tx, rx.shape)
    arrays = (wedges.quad_offsets, wedges.quad_wedges, wedges.a_m, wedges.e, wedges.length_m,
              wedges.n0, wedges.nn)
    edge_offsets, edge_walls, edge_arrays = offsets, seen_ids, arrays
    pseudo = -1  # the row of the lit wedges in edge_walls (none without lit)
    all_lit = np.zeros(0, np.int64)
    if lit is not None:  # the lit wedges as one more "wall" every receiver sees
        all_lit = lit_wedges_of(wedges, lit, lit_wedges)
        pseudo = len(wedges.quad_offsets) - 1
        edge_walls = np.insert(seen_ids, offsets[1:], pseudo)
        edge_offsets = offsets + np.arange(len(offsets))
        edge_arrays = (np.append(wedges.quad_offsets, wedges.quad_offsets[-1] + len(all_lit)),
                       np.concatenate([wedges.quad_wedges, all_lit]), *arrays[2:])
    edge, ground_bounce = Interaction.EDGE, Interaction.GROUND
    cases = [((edge,), tx_n, rx)]
    if with_ground:
        cases += [((ground_bounce, edge), mirror(tx_n, g_n, g_c), rx),
                  ((edge, ground_bounce), tx_n, mirror(rx, g_n, g_c))]
    in_sight = empty_rows(len(rx)) if in_sight is None else in_sight
    mid = wedges.plan_mid_m
    groups = []
    radius = sight_radius_m if sight_radius_m > 0 else -1.0
    wavenumber, floor = bound_floor(frequency_hz, floor_db)
    sources = np.ascontiguousarray(np.stack([c[1] for c in cases]), float)  # [C, N, 3]
    ends = np.ascontiguousarray(np.stack([c[2] for c in cases]), float)
    shared = np.array([len(x) > 0 and bool((x == x[:1]).all()) for x in sources])
    box = receiver_boxes(rx)
    n_box = int(box.max(initial=-1)) + 1
    reach = lit_reach(sources, shared, ends, box, n_box, all_lit, wedges.a_m, wedges.e,
                      wedges.length_m, wedges.t0, wedges.n0, wedges.n, wavenumber, floor)
    case, node, wedge, point = _edge_kernel(sources, shared, ends, edge_offsets, edge_walls,
                                            *edge_arrays, wedges.t0, wedges.n, pseudo,
                                            *in_sight, mid, radius, wavenumber, floor, box,
                                            reach)
    case = np.array(case, np.int64)
    by_case = np.argsort(case, kind="stable")  # each case's points by receiver and wedge
    bounds = np.searchsorted(case[by_case], np.arange(len(cases) + 1))
    node, wedge = np.array(node, np.int64)[by_case], np.array(wedge, np.int64)[by_case]
    point = np.array(point, float).reshape(-1, 3)[by_case]
    for c, (kinds, src, dst) in enumerate(cases):
        sel = slice(bounds[c], bounds[c + 1])
        k, w, d = node[sel], wedge[sel], point[sel]
        if kinds == (edge,):
            pts = [d]
        elif kinds[0] == ground_bounce:
            pts = [crossing(src[k], d, g_n[k], g_c[k]), d]
        else:
            pts = [d, crossing(d, dst[k], g_n[k], g_c[k])]
        normals = [g_n[k] if kind == ground_bounce else None for kind in kinds]
        groups.append(diffracted_group(tx, rx, k, w, kinds, pts, normals))
    return groups


def diffraction_paths(tx_m: np.ndarray, rx_m: np.ndarray, wedges: Wedges, seen,
                      with_ground: bool, ground: tuple[np.ndarray, np.ndarray],
                      planes: Planes | None = None, lit: np.ndarray | None = None,
                      near: tuple | None = None, lit_wedges: np.ndarray | None = None,
                      mirrored: tuple | None = None, in_sight: tuple | None = None,
                      sight_radius_m: float = 0.0, frequency_hz: float | None = None,
                      floor_db: float | None = None) -> list[PathGroup]:
    """Every first-order diffracted candidate: :func:`edge_paths` (D, GD, DG) and, with
    ``with_ground``, ``planes`` and ``lit``, :func:`stages.lte.wall_edge.wall_edge_paths`
    (WD, DW; ``near`` and ``mirrored`` its extra pairs). Arguments as theirs."""
    groups = edge_paths(tx_m, rx_m, wedges, seen, with_ground, ground, lit, lit_wedges,
                        in_sight, sight_radius_m, frequency_hz, floor_db)
    if with_ground and planes is not None and lit is not None:
        groups += wall_edge_paths(tx_m, rx_m, wedges, planes, seen, lit, lit_wedges, near,
                                  mirrored, in_sight, frequency_hz, floor_db)
    return groups
