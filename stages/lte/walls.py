"""Wall geometry of the scene for the LTE channel: quads, what each end of a link sees, and the
occlusion test that validates every leg of a path.

The shooting here only prunes candidates (walls the base station lights, walls a receiver sees);
every kept path is solved exactly elsewhere, and each of its legs is checked by
:func:`legs_clear` (one batched Open3D ``test_occlusions`` call).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from stages.frames import unit_from_azel
from stages.scene import WALL, Scene

EPS_LEG_M = 0.02  # trim path legs at their end points against self-hits
SKYLINE_MARGIN_M = 0.05  # a skyline ray's clearance over the wall top it aims past


@dataclass(frozen=True)
class WallQuads:
    """Vertical wall rectangles: base segment p → q, heights z0..z1, outward normal (n_x, n_y),
    plane offset (p·n). ``of_triangle`` maps scene triangles to quads (−1 for non-walls)."""

    p: np.ndarray
    q: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    n: np.ndarray
    offset: np.ndarray
    of_triangle: np.ndarray

    @classmethod
    def from_scene(cls, scene: Scene) -> WallQuads:
        """The scene's wall rectangles (triangles merged by their corners), with the triangle →
        quad map ``of_triangle``."""
        walls = np.flatnonzero(scene.kind == WALL)
        v = scene.vertices_m[scene.triangles[walls]]  # [W, 3, 3]
        z0, z1 = v[:, :, 2].min(1), v[:, :, 2].max(1)
        n = scene.normal[walls, :2]
        along = np.stack([-n[:, 1], n[:, 0]], 1)  # direction p → q for outward n = (dy, −dx)
        s = np.einsum("wij,wj->wi", v[:, :, :2], along)
        p = v[np.arange(len(v)), s.argmin(1), :2]
        q = v[np.arange(len(v)), s.argmax(1), :2]
        key = np.round(np.column_stack([p, q, z0, z1]), 3)
        uniq, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        of_tri = np.full(scene.n_triangles, -1, dtype=np.int64)
        of_tri[walls] = inv.ravel()
        nq = n[first]
        return cls(p[first], q[first], z0[first], z1[first], nq,
                   (p[first] * nq).sum(1), of_tri)

    def __len__(self) -> int:
        return len(self.z0)

    def walls_of(self, triangles: np.ndarray) -> np.ndarray:
        """The distinct quads (sorted ids) that mesh ``triangles`` belong to; others skipped."""
        q = self.of_triangle[triangles]
        return np.unique(q[q >= 0])

    def arrays(self):
        """(p, q, z0, z1, n, offset): the arrays the Numba kernels take."""
        return (self.p, self.q, self.z0, self.z1, self.n, self.offset)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (golden-angle spiral).

    Parameters
    ----------
    n : int

    Returns
    -------
    ndarray [n, 3]
    """
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5.0**0.5) * k
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _first_hits(scene: Scene, origins: np.ndarray, directions: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The mesh triangle each ray [R] (unit directions) hits first (−1: none) and its distance
    in m (inf: none)."""
    return cast_first_hits(scene, _rays(np.ascontiguousarray(origins, dtype=float),
                                        np.ascontiguousarray(directions, dtype=float),
                                        scene.origin_m))


def cast_first_hits(scene: Scene, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_first_hits` of rays built already: [R, 6] float32, origins relative to
    ``scene.origin_m``, unit directions."""
    import open3d as o3d

    hit = scene.raycasting.cast_rays(o3d.core.Tensor.from_numpy(rays))
    t_m = hit["t_hit"].numpy().astype(float)
    return np.where(np.isfinite(t_m), hit["primitive_ids"].numpy().astype(np.int64), -1), t_m


def _first_hit_triangles(scene: Scene, origins: np.ndarray, directions: np.ndarray
                         ) -> np.ndarray:
    """The mesh triangle each ray [R] hits first (−1: none)."""
    return _first_hits(scene, origins, directions)[0]


def first_hit_quads(scene: Scene, quads: WallQuads, rays: np.ndarray) -> np.ndarray:
    """The wall quad each ray [R, 6] (built: :func:`cast_first_hits`) hits first (−1: none, or
    not a wall): a miss (−1) reads the −1 appended to the triangle → quad map."""
    return np.append(quads.of_triangle, -1)[cast_first_hits(scene, rays)[0]]


@numba.njit(cache=True, nogil=True)
def fan_rays(points, fan, front, origin):  # pragma: no cover (compiled)
    """Rays [R, 6] (float32, origins relative to ``origin``) from each point [P, 3] along each
    fan direction [F, 3] where ``front`` [P, F] holds, point by point, and their point [R]."""
    n_rays = 0
    for i in range(front.shape[0]):
        for f in range(front.shape[1]):
            n_rays += front[i, f]
    rays = np.empty((n_rays, 6), np.float32)
    row = np.empty(n_rays, np.int64)
    m = 0
    for i in range(front.shape[0]):
        for f in range(front.shape[1]):
            if front[i, f]:
                for c in range(3):
                    rays[m, c] = points[i, c] - origin[c]
                    rays[m, 3 + c] = fan[f, c]
                row[m] = i
                m += 1
    return rays, row


def walls_seen_from_points(scene: Scene, quads: WallQuads, points_m: np.ndarray,
                           n_azimuths: int = 720,
                           elevations_deg=(0.0, 5.0, 12.0, 22.0, 35.0, 55.0)):
    """Walls each point sees, from a fan of rays around it.

    Default fan: 720 azimuths (0.5° apart) on 6 rings. Measured (bench/lte_vs_sionna.py
    patches against Sionna RT at 10⁷ samples per source, 2026-12-21): the share of Sionna's
    paths the channel forms at any power 99.1 / 99.1 / 96.9 % at 360 azimuths, 99.1 / 99.5 /
    98.2 % at 720, 99.1 / 99.8 / 98.3 % at 720 on 12 rings 0–55° (twice the rays again),
    99.4 / 99.8 / 98.6 % on 12 rings packed under 8° (far walls whose foot is hidden: see
    :func:`walls_seen_over_skyline`).

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    points_m : ndarray [N, 3]
        Viewpoints, ENU m.
    n_azimuths : int
        Rays per elevation ring.
    elevations_deg : sequence of float
        Ring elevations, degrees.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [N + 1], quad ids.
    """
    e, a = np.meshgrid(np.asarray(elevations_deg, dtype=float),
                       (np.arange(n_azimuths) + 0.5) * 360.0 / n_azimuths, indexing="ij")
    fan = unit_from_azel(a.ravel(), e.ravel())  # elevation-major
    m = len(fan)
    points_m = np.ascontiguousarray(points_m, dtype=float)
    rays, _ = fan_rays(points_m, fan, np.ones((len(points_m), m), bool), scene.origin_m)
    q = first_hit_quads(scene, quads, rays)
    return _distinct_per_row(q.reshape(len(points_m), m))


def walls_seen_over_skyline(scene: Scene, quads: WallQuads, points_m: np.ndarray,
                            seen: tuple[np.ndarray, np.ndarray] | None = None, steps: int = 2,
                            n_azimuths: int = 720, elevation_deg: float = 0.0):
    """Walls each point sees over the skyline: far walls whose foot is hidden.

    From each point, a ray per azimuth at ``elevation_deg`` meets the nearest building; a ray
    then aims just over the top of the wall it hit (:data:`SKYLINE_MARGIN_M` above the wall's
    top, over the hit point) and meets what stands behind, ``steps`` times. A far wall shows
    only above the buildings before it, often in a strip between two rings of
    :func:`walls_seen_from_points`' fan.

    Measured (bench/lte_vs_sionna.py patches against the union of 4 seeds × 10⁷ Sionna RT
    samples per source, 2026-12-22): the share of Sionna's paths the channel forms at any
    power 99.1 / 99.3 / 97.4 % with the fan alone, 99.4 / 99.8 / 98.1 % with these walls as
    seen walls of the WD/DW pairs in sight, 99.4 / 99.8 / 98.2 % in every candidate rule
    (:func:`walls_seen`; 1 or 2 steps alike; the lost paths on walls the fan misses 14 → 1). On
    the demo's 1,607 nodes: 69.6 walls per node from the fan, 12.0 / 14.4 / 14.6 more at 1 / 2
    / 3 steps.

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    points_m : ndarray [N, 3]
        Viewpoints, ENU m.
    seen : tuple, optional
        CSR (offsets [N + 1], quad ids) of walls already known to be seen (e.g.
        :func:`walls_seen_from_points`), left out of the result.
    steps : int
        Rays over the skyline per azimuth.
    n_azimuths : int
        Azimuths.
    elevation_deg : float
        Elevation of the first ray, degrees.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [N + 1], quad ids.
    """
    points_m = np.asarray(points_m, dtype=float)
    n = len(points_m)
    fan = unit_from_azel((np.arange(n_azimuths) + 0.5) * 360.0 / n_azimuths,
                         np.full(n_azimuths, float(elevation_deg)))
    o, d = np.repeat(points_m, n_azimuths, 0), np.tile(fan, (n, 1))
    ray = np.arange(len(o))  # which of the n × n_azimuths rays each still going is
    quad_of = np.append(quads.of_triangle, -1)
    tri, hit_t = _first_hits(scene, o, d)
    hit_q, over = quad_of[tri], []
    for _ in range(steps):
        on = hit_q >= 0
        ray, o = ray[on], o[on]
        target = o + d[on] * hit_t[on, None]
        target[:, 2] = quads.z1[hit_q[on]] + SKYLINE_MARGIN_M
        d = target - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        tri, hit_t = _first_hits(scene, o, d)
        hit_q = quad_of[tri]
        step_q = np.full(n * n_azimuths, -1, dtype=np.int64)
        step_q[ray] = hit_q
        over.append(step_q.reshape(n, n_azimuths))
    q = np.concatenate(over, axis=1) if over else np.full((n, 0), -1, np.int64)
    if seen is not None:  # drop the walls already seen: one key per (row, wall)
        width = len(quads) + 1
        known = row_ids(seen[0]) * width + seen[1]
        key = np.arange(n)[:, None] * width + q
        q = np.where(np.isin(key, known), -1, q)
    return _distinct_per_row(q)


def walls_seen(scene: Scene, quads: WallQuads, points_m: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Walls each point sees: those of its fan (:func:`walls_seen_from_points`) and those over
    the skyline (:func:`walls_seen_over_skyline`), at their defaults; with the walls beside
    the edges in sight (:func:`stages.lte.channel.seen_from`), the receivers' seen walls of
    every candidate rule of the channel. On the demo, with the branch-free candidate kernels,
    they cost 2–4 % of the lte stage's path search over the fan alone, and receive 68.8 %
    instead of 67.7 % of the node × base-station pairs.

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    points_m : ndarray [N, 3]
        Viewpoints, ENU m.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
        CSR: offsets [N + 1], sorted distinct quad ids per row.
    """
    fan = walls_seen_from_points(scene, quads, points_m)
    return union_rows(fan, walls_seen_over_skyline(scene, quads, points_m, fan))


def csr_from_pairs(rows: np.ndarray, ids: np.ndarray, n_rows: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """CSR (offsets [n_rows + 1], sorted distinct ids ≥ 0 per row) of (row, id) pairs."""
    rows, ids = np.asarray(rows, np.int64), np.asarray(ids, np.int64)
    order = np.lexsort((ids, rows))
    rows, ids = rows[order], ids[order]
    keep = ids >= 0
    keep[1:] &= (rows[1:] != rows[:-1]) | (ids[1:] != ids[:-1])
    return np.searchsorted(rows[keep], np.arange(n_rows + 1)).astype(np.int64), ids[keep]


def union_rows(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]
               ) -> tuple[np.ndarray, np.ndarray]:
    """Row by row union of two CSR structures with the same rows: sorted distinct ids."""
    return csr_from_pairs(np.concatenate([row_ids(a[0]), row_ids(b[0])]),
                          np.concatenate([a[1], b[1]]), len(a[0]) - 1)


def _distinct_per_row(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR (offsets [N + 1], sorted distinct ids ≥ 0 per row) of an id array [N, M]."""
    q = np.sort(q, axis=1)
    first = np.ones(q.shape, bool)
    first[:, 1:] = q[:, 1:] != q[:, :-1]
    keep = first & (q >= 0)
    offsets = np.concatenate([[0], np.cumsum(keep.sum(axis=1))]).astype(np.int64)
    return offsets, q[keep].astype(np.int64)


def walls_lit_from(scene: Scene, quads: WallQuads, tx_m: np.ndarray, n_rays: int) -> np.ndarray:
    """Walls a transmitter illuminates: first hits of rays over its sphere.

    Parameters
    ----------
    scene : Scene
        The city mesh.
    quads : WallQuads
        Its walls.
    tx_m : ndarray [3]
        Transmitter, ENU m.
    n_rays : int
        Rays (:func:`fibonacci_sphere`).

    Returns
    -------
    ndarray of int
        Quad ids, unique.
    """
    return quads.walls_of(triangles_lit_from(scene, tx_m, n_rays))


def triangles_lit_from(scene: Scene, tx_m: np.ndarray, n_rays: int) -> np.ndarray:
    """Mesh triangles a transmitter illuminates (walls, roofs, ground): first hits of rays over
    its sphere (:func:`fibonacci_sphere`), unique ids."""
    tri = _first_hit_triangles(scene, np.repeat(np.asarray(tx_m, float)[None], n_rays, 0),
                               fibonacci_sphere(n_rays))
    return np.unique(tri[tri >= 0])


def legs_clear(scene: Scene, starts: list[np.ndarray], ends: list[np.ndarray],
               start_rows: np.ndarray | None = None, end_rows: np.ndarray | None = None
               ) -> np.ndarray:
    """Whether every leg of each path is unobstructed (one batched occlusion call).

    Parameters
    ----------
    scene : Scene
        The city mesh.
    starts, ends : list of ndarray [M, 3]
        Leg end points, one array per leg.
    start_rows, end_rows : ndarray of int [M], optional
        With one leg: its ends are ``starts[0][start_rows]`` and ``ends[0][end_rows]`` (a
        gather left to the compiled ray builder).

    Returns
    -------
    ndarray of bool [M]
    """
    import open3d as o3d

    if not starts or len(starts[0]) == 0:
        return np.zeros(len(starts[0]) if starts else 0, dtype=bool)
    a = np.concatenate(starts) if len(starts) > 1 else np.asarray(starts[0], float)
    b = np.concatenate(ends) if len(ends) > 1 else np.asarray(ends[0], float)
    rows_a = np.arange(len(a)) if start_rows is None else np.asarray(start_rows, np.int64)
    rows_b = np.arange(len(b)) if end_rows is None else np.asarray(end_rows, np.int64)
    if len(rows_a) == 0:
        return np.zeros(0, dtype=bool)
    rays = _leg_rays(np.ascontiguousarray(a, dtype=float), rows_a,
                     np.ascontiguousarray(b, dtype=float), rows_b, scene.origin_m, EPS_LEG_M)
    hit = scene.raycasting.test_occlusions(o3d.core.Tensor.from_numpy(rays), tnear=0.0,
                                           tfar=1.0).numpy().astype(bool)
    return ~hit.reshape(len(starts), -1).any(axis=0)


@numba.njit(cache=True, nogil=True)
def _rays(origins, directions, origin):  # pragma: no cover (compiled)
    """Rays [R, 6] (float32): ``origins`` [R, 3] relative to ``origin``, then ``directions``."""
    rays = np.empty((len(origins), 6), np.float32)
    for i in range(len(origins)):
        for c in range(3):
            rays[i, c] = origins[i, c] - origin[c]
            rays[i, 3 + c] = directions[i, c]
    return rays


@numba.njit(cache=True, nogil=True)
def _leg_rays(a, rows_a, b, rows_b, origin, eps):  # pragma: no cover (compiled)
    """Occlusion rays [M, 6] (float32, relative to ``origin``) of the segments a[rows_a[i]] →
    b[rows_b[i]], each trimmed by ``eps`` at both ends; the direction scaled to the trimmed
    length (test_occlusions with tfar = 1)."""
    rays = np.empty((len(rows_a), 6), np.float32)
    for i in range(len(rows_a)):
        p, q = a[rows_a[i]], b[rows_b[i]]
        dx, dy, dz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / max(length, 1e-9)
        dx, dy, dz = dx * inv, dy * inv, dz * inv
        span = max(length - 2.0 * eps, 0.0)
        rays[i, 0] = p[0] + eps * dx - origin[0]
        rays[i, 1] = p[1] + eps * dy - origin[1]
        rays[i, 2] = p[2] + eps * dz - origin[2]
        rays[i, 3], rays[i, 4], rays[i, 5] = dx * span, dy * span, dz * span
    return rays


def empty_rows(n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """A CSR structure (offsets [n_rows + 1], ids) with every row empty."""
    return np.zeros(n_rows + 1, np.int64), np.zeros(0, np.int64)


def row_ids(offsets: np.ndarray) -> np.ndarray:
    """The row of each id of a CSR structure with ``offsets`` [N + 1]: int [offsets[-1]]."""
    return np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))


def subset_rows(offsets: np.ndarray, ids: np.ndarray, rows: np.ndarray):
    """Rows of a CSR structure (e.g. of :func:`walls_seen_from_points`).

    Parameters
    ----------
    offsets : ndarray of int [N + 1]
    ids : ndarray of int
    rows : ndarray of int
        Rows to keep, in order.

    Returns
    -------
    (offsets, ids) : tuple of ndarray of int
    """
    rows = np.asarray(rows, dtype=np.int64)
    count = np.diff(offsets)[rows]
    first = np.repeat(offsets[rows] - np.cumsum(count) + count, count)  # each id's row start
    return (np.concatenate([[0], np.cumsum(count)]).astype(np.int64),
            np.asarray(ids)[first + np.arange(count.sum())].astype(np.int64))
