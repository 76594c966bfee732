"""Edges seen in a wall's mirror: (wall, edge) candidates of one bounce and one diffraction,
found from the end that sees the bounce.

A DW path tx → D → Q → rx reaches the receiver by a bounce at Q on wall i: from the receiver's
image behind wall i, the edge shows through the wall's patch as through a window (the unfolded
path is straight from the image to D through Q). A WD path tx → Q → D → rx does the same from
the transmitter's image in a lit wall. Rays from the image through a grid of points on the
patch meet the faces beyond it; the wedges of what they hit pair with the wall (a wall hit
brings every wedge on that wall, a roof hit the wedges of that roof triangle). Unlike the
edges' own view rays (:func:`stages.lte.wall_edge.walls_seen_from_wedges`, a fixed angular
step from the edge), the grid spans the window whatever its distance.
"""

from __future__ import annotations

import numba
import numpy as np

from stages.lte.settings import ChannelSettings
from stages.lte.walls import WallQuads, cast_first_hits, empty_rows, row_ids
from stages.lte.wedges import Wedges
from stages.scene import Scene

_START_M = 1e-3  # rays start this far in front of the wall
_BATCH_RAYS = 500_000  # rays per Open3D cast (≈ 12 MB of float32 rays)


def edges_seen_in_walls(scene: Scene, quads: WallQuads, wedges: Wedges, points_m: np.ndarray,
                        walls: np.ndarray, n_grid: int = ChannelSettings.mirror_grid
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The wedges whose edge shows in a wall's mirror from a point, per (point, wall).

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    wedges : Wedges
        Its wedges.
    points_m : ndarray [M, 3]
        The ends (a receiver, or the transmitter), ENU m, one per wall asked about.
    walls : ndarray of int [M]
        The wall each point looks at (one it sees, or one the transmitter lights); a point
        behind its wall finds nothing.
    n_grid : int
        Rays per side of the window: n_grid² per (point, wall), through the centres of an
        n_grid × n_grid grid over the wall's patch.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [M + 1], the distinct wedge ids of each (point, wall), sorted.
    """
    points_m = np.asarray(points_m, dtype=float).reshape(-1, 3)
    walls = np.asarray(walls, dtype=np.int64)
    n_rows = len(walls)
    side = np.einsum("ij,ij->i", points_m[:, :2], quads.n[walls]) - quads.offset[walls]
    rows = np.flatnonzero(side > 0)
    if n_grid <= 0 or len(rows) == 0 or len(wedges) == 0:
        return empty_rows(n_rows)
    image = points_m[rows].copy()
    image[:, :2] -= 2 * side[rows, None] * quads.n[walls[rows]]
    u, v = np.meshgrid((np.arange(n_grid) + 0.5) / n_grid, (np.arange(n_grid) + 0.5) / n_grid)
    u, v = u.ravel(), v.ravel()  # [G] along the base, up the wall
    tri_off, tri_wedges = wedges.by_triangle(len(scene.triangles))
    stamps = (np.full(len(scene.triangles), -1, np.int64), np.full(len(quads), -1, np.int64),
              np.full(len(wedges), -1, np.int64))
    found_rows, found_wedges = [], []
    step = max(1, _BATCH_RAYS // len(u))
    for lo in range(0, len(rows), step):
        r, img = rows[lo:lo + step], image[lo:lo + step]
        rays = _window_rays(img, walls[r], u, v, quads.p, quads.q, quads.z0, quads.z1,
                            scene.origin_m, _START_M)
        tri, _ = cast_first_hits(scene, rays)
        row, wedge = _wedges_of_hits(tri, len(u), r, quads.of_triangle, wedges.quad_offsets,
                                     wedges.quad_wedges, tri_off, tri_wedges, *stamps)
        found_rows.append(row)
        found_wedges.append(wedge)
    row = np.concatenate(found_rows)
    return (np.searchsorted(row, np.arange(n_rows + 1)).astype(np.int64),
            np.concatenate(found_wedges))


@numba.njit(cache=True, nogil=True)
def _window_rays(image, walls, u, v, p, q, z0, z1, origin, start_m):  # pragma: no cover
    """Rays [len(walls) · G, 6] (float32, origins relative to ``origin``) from each image [M, 3]
    through the G grid points (``u`` along the base, ``v`` up the wall, [G]) of its wall's
    patch, starting ``start_m`` beyond the point, image by image."""
    n_grid = len(u)
    rays = np.empty((len(walls) * n_grid, 6), np.float32)
    for r in range(len(walls)):
        w = walls[r]
        for g in range(n_grid):
            x = p[w, 0] + u[g] * (q[w, 0] - p[w, 0])
            y = p[w, 1] + u[g] * (q[w, 1] - p[w, 1])
            z = z0[w] + v[g] * (z1[w] - z0[w])
            dx, dy, dz = x - image[r, 0], y - image[r, 1], z - image[r, 2]
            size = np.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / size, dy / size, dz / size
            i = r * n_grid + g
            rays[i, 0] = (x + start_m * dx) - origin[0]
            rays[i, 1] = (y + start_m * dy) - origin[1]
            rays[i, 2] = (z + start_m * dz) - origin[2]
            rays[i, 3], rays[i, 4], rays[i, 5] = dx, dy, dz
    return rays


@numba.njit(cache=True, nogil=True)
def _wedges_of_hits(tri, n_rays, rows, of_triangle, quad_off, quad_wedges, tri_off, tri_wedges,
                    tri_stamp, quad_stamp, wedge_stamp):  # pragma: no cover (compiled)
    """The distinct wedges the rays of each row hit, sorted per row: ``tri`` [len(rows) ·
    n_rays] the first-hit triangle of each ray (−1: none), row by row; a wall brings every
    wedge on it (``quad_*`` CSR), another face its own (``tri_*`` CSR). The stamps [T], [Q],
    [E] hold the last row that met each (rows ascending across calls). Returns (row, wedge)."""
    out_row = []
    out_wedge = []
    picked = np.empty(len(wedge_stamp), np.int64)
    for b in range(len(rows)):
        row = rows[b]
        m = 0
        for j in range(b * n_rays, (b + 1) * n_rays):
            t = tri[j]
            if t < 0 or tri_stamp[t] == row:
                continue
            tri_stamp[t] = row
            quad = of_triangle[t]
            if quad >= 0:
                if quad_stamp[quad] == row:
                    continue
                quad_stamp[quad] = row
                lo, hi, ids = quad_off[quad], quad_off[quad + 1], quad_wedges
            else:
                lo, hi, ids = tri_off[t], tri_off[t + 1], tri_wedges
            for k in range(lo, hi):
                w = ids[k]
                if wedge_stamp[w] != row:
                    wedge_stamp[w] = row
                    picked[m] = w
                    m += 1
        for w in np.sort(picked[:m]):
            out_row.append(row)
            out_wedge.append(w)
    return np.array(out_row, np.int64), np.array(out_wedge, np.int64)


def mirrored_pairs(scene: Scene, quads: WallQuads, wedges: Wedges, tx_m: np.ndarray,
                   rx_m: np.ndarray, seen, lit: np.ndarray,
                   n_grid: int = ChannelSettings.mirror_grid,
                   dw: tuple[np.ndarray, np.ndarray] | None = None,
                   wd: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, ...]:
    """The WD / DW candidates seen in mirrors (:func:`edges_seen_in_walls`): for DW, per wall
    each receiver sees, the wedges in its mirror from that receiver; for WD, per wedge, the lit
    walls in whose mirror the transmitter sees it (:func:`walls_mirroring_edges`).

    Parameters
    ----------
    scene, quads, wedges
        As :func:`edges_seen_in_walls`.
    tx_m : ndarray [3]
        Transmitter, ENU m.
    rx_m : ndarray [N, 3]
        Receivers.
    seen : tuple
        CSR (offsets [N + 1], wall ids) of the walls each receiver sees.
    lit : ndarray of int
        Walls the transmitter lights.
    n_grid : int
        As :func:`edges_seen_in_walls`.
    dw : tuple, optional
        The DW part (:func:`edges_seen_in_walls` over the positions of ``seen``), when the
        caller reuses it for several transmitters: it does not depend on them.
    wd : tuple, optional
        The WD part (:func:`walls_mirroring_edges`), when the caller reuses it for several
        sets of receivers: it depends on the transmitter alone.

    Returns
    -------
    (dw_offsets, dw_wedges, wd_offsets, wd_walls) : tuple of ndarray of int
        CSRs: over the positions of ``seen`` (offsets [len(seen ids) + 1]), and over the
        wedges (offsets [E + 1]).
    """
    if dw is None:
        rx_m = np.asarray(rx_m, dtype=float).reshape(-1, 3)
        dw = edges_seen_in_walls(scene, quads, wedges, rx_m[row_ids(seen[0])], seen[1], n_grid)
    if wd is None:
        wd = walls_mirroring_edges(scene, quads, wedges, tx_m, lit, n_grid)
    return (*dw, *wd)


def walls_mirroring_edges(scene: Scene, quads: WallQuads, wedges: Wedges, tx_m: np.ndarray,
                          lit: np.ndarray, n_grid: int = ChannelSettings.mirror_grid
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Per wedge, the lit walls in whose mirror the transmitter sees its edge
    (:func:`edges_seen_in_walls` from the transmitter through each of its ``lit`` walls):
    CSR (offsets [E + 1], wall ids)."""
    lit = np.asarray(lit, dtype=np.int64)
    wd_off, wd_wedges = edges_seen_in_walls(
        scene, quads, wedges, np.broadcast_to(np.asarray(tx_m, float), (len(lit), 3)), lit,
        n_grid)
    wall = np.repeat(lit, np.diff(wd_off))
    order = np.lexsort((wall, wd_wedges))
    return (np.searchsorted(wd_wedges[order], np.arange(len(wedges) + 1)).astype(np.int64),
            wall[order])
