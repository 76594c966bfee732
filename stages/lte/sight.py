"""Edges in sight of a point, by rays aimed at them.

A receiver's fan (:func:`stages.lte.walls.walls_seen_from_points`) and a transmitter's sphere
of rays (:func:`stages.lte.walls.triangles_lit_from`) sample directions and find the faces
they hit; an edge counts as seen or lit through a face. An edge is a line, though: its faces
can both be missed (met edge-on, hidden but for a strip at the edge, or small and far) while
the edge itself is in clear sight. Here each edge is tested directly, by aiming at points
along it (:meth:`stages.lte.wedges.Wedges.points_along`, just off the edge in its
exterior) with segments tested for occlusion exactly like a diffracted path's legs
(:func:`stages.lte.walls.legs_clear`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from stages.lte.settings import ChannelSettings
from stages.lte.walls import WallQuads, csr_from_pairs, legs_clear, row_ids, subset_rows
from stages.lte.wedges import Wedges
from stages.scene import Scene

# aim points along each edge: the centres of equal pieces at most lte.edge_sight_spacing_m
# long (stages.lte.settings), and two points this far inside its ends: the view over another
# roof can leave an edge in sight along a thin strip at one end, between piece centres.
# Measured (2026-12-22): a vertical corner of the Helsinki 75 % patch is in the mast's sight
# over its top 0.19 m only (14.80–14.99 m of 15 m), and Sionna RT's reciprocal run finds two
# DW paths diffracted there
EDGE_SIGHT_END_M = 0.05
_BATCH_RAYS = 2_000_000  # segments per occlusion call (≈ 48 MB of float32 rays)


def wedges_in_sight(scene: Scene, wedges: Wedges, points_m: np.ndarray,
                    radius_m: float | None = ChannelSettings.edge_sight_radius_m,
                    spacing_m: float = ChannelSettings.edge_sight_spacing_m
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Edges each viewpoint has in clear sight: from the edge's exterior (in front of either
    face), an unobstructed segment to one of its aim points (:meth:`Wedges.points_along`:
    the centres of pieces at most ``spacing_m`` long, and :data:`EDGE_SIGHT_END_M` inside
    each end).

    Parameters
    ----------
    scene : Scene
        The city mesh.
    wedges : Wedges
        Its edges.
    points_m : ndarray [N, 3]
        Viewpoints, ENU m.
    radius_m : float or None
        Only edges whose midpoint lies within this plan distance (None: all, e.g. for one
        transmitter).
    spacing_m : float
        Longest piece of edge per aim point, m.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [N + 1], sorted distinct wedge ids per viewpoint.
    """
    points_m = np.asarray(points_m, dtype=float).reshape(-1, 3)
    n = len(points_m)
    if radius_m is None:
        row, w = np.repeat(np.arange(n), len(wedges)), np.tile(np.arange(len(wedges)), n)
    else:
        near = cKDTree(points_m[:, :2]).sparse_distance_matrix(wedges.plan_tree, radius_m,
                                                                output_type="ndarray")
        row, w = near["i"].astype(np.int64), near["j"].astype(np.int64)
    rel = points_m[row] - wedges.a_m[w]  # in the exterior: in front of a face (convex wedge)
    outside = (np.einsum("ij,ij->i", rel, wedges.n0[w]) > 0.0) \
        | (np.einsum("ij,ij->i", rel, wedges.nn[w]) > 0.0)
    row, w = row[outside], w[outside]
    aim, first = wedges.aim_points(spacing_m, EDGE_SIGHT_END_M)  # each edge's from first
    # each pair's middle aim point first; its other points only where that one is hidden (the
    # edge is in sight through any of them): most edges in sight show their middle
    middle = first[w] + (first[w + 1] - first[w]) // 2
    clear = _segments_clear(scene, points_m, aim, row, middle)
    hidden = np.flatnonzero(~clear)
    per_pair, target = subset_rows(first, np.arange(len(aim)), w[hidden])
    pair = row_ids(per_pair)
    others = target != middle[hidden][pair]
    pair, target = hidden[pair[others]], target[others]
    clear[pair[_segments_clear(scene, points_m, aim, row[pair], target)]] = True
    return csr_from_pairs(row[clear], w[clear], n)


def _segments_clear(scene: Scene, points_m: np.ndarray, aim: np.ndarray, rows: np.ndarray,
                    targets: np.ndarray) -> np.ndarray:
    """Whether each segment points_m[rows[i]] → aim[targets[i]] is unobstructed, in batches."""
    clear = np.zeros(len(rows), bool)
    for lo in range(0, len(rows), _BATCH_RAYS):
        sl = slice(lo, lo + _BATCH_RAYS)
        clear[sl] = legs_clear(scene, [points_m], [aim], rows[sl], targets[sl])
    return clear


def walls_facing(quads: WallQuads, wedges: Wedges, points_m: np.ndarray,
                 in_sight: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The walls of each viewpoint's edges in sight (:func:`wedges_in_sight`) whose front faces
    it: seen beside the edge, however narrow (a wall a fraction of a metre wide falls between
    two rays of a fan).

    Parameters
    ----------
    quads : WallQuads
        The scene's walls.
    wedges : Wedges
        Its edges.
    points_m : ndarray [N, 3]
        Viewpoints, ENU m.
    in_sight : tuple
        CSR (offsets [N + 1], wedge ids) of the edges each viewpoint has in sight.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [N + 1], sorted distinct quad ids per viewpoint.
    """
    points_m = np.asarray(points_m, dtype=float).reshape(-1, 3)
    row = np.repeat(row_ids(in_sight[0]), 2)
    quad = wedges.walls[in_sight[1]].ravel()
    quad, row = quad[quad >= 0], row[quad >= 0]
    front = (quads.n[quad] * points_m[row, :2]).sum(1) > quads.offset[quad]
    return csr_from_pairs(row[front], quad[front], len(points_m))

