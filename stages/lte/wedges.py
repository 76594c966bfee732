"""Wedges: the diffracting edges of the building mesh, and where each is exposed.

A wedge is a mesh edge shared by two non-coplanar faces that meet convexly, or by the two
back-to-back faces of a zero-thickness screen (:func:`stages.scene.screen_triangles`: a knife
edge, n = 2); the exterior angle nπ = π + the angle between the face normals. Angles φ are
measured around the edge from the 0-face, direction(φ) = cos φ t̂0 + sin φ n̂0 (t̂0 in the
0-face away from the edge, n̂0 its outward normal), ê = t̂0 × n̂0, so the exterior is
0 < φ < nπ.

Exposure: buildings are separate solids, and neighbours touch (a terrace of houses, a block
split into parcels, a footprint overlapping the next). Where another solid covers a face next
to the edge, or fills the exterior there, the edge is no edge of the city: a corner of one
house inside a continuous façade, a roof edge against a taller neighbour's wall, a wall's foot
below sloping ground. :meth:`Wedges.exposed` keeps the stretches of each edge whose three
probes — just in front of either face beside the edge, and along the exterior's bisector —
are all in open air.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numba
import numpy as np

from stages.lte.walls import empty_rows, row_ids, subset_rows
from stages.scene import FLOOR, GROUND, Scene

VALIDATION_OFFSET_M = 0.02  # diffraction points are tested this far off the edge, outward
# exposure probes: every EXPOSURE_STEP_M along each edge (a stretch's ends are then within half
# a step of where cover begins), EXPOSURE_PROBE_M off the edge (a gap narrower than that
# between neighbours counts as touching; 5 cm ≈ λ/3 at 2.1 GHz)
EXPOSURE_STEP_M = 0.25
EXPOSURE_PROBE_M = 0.05


def inside_solid(scene: Scene, points_m: np.ndarray) -> np.ndarray:
    """Whether points [M, 3] lie inside a closed solid of the scene (a building, a raised
    structure) or under the terrain: the first face met straight up from the point is met from
    behind (its outward normal points up).

    Parameters
    ----------
    scene : Scene
        The city mesh (closed solids over an open ground, outward normals).
    points_m : ndarray [M, 3]
        ENU m.

    Returns
    -------
    ndarray of bool [M]
    """
    points_m = np.asarray(points_m, dtype=float).reshape(-1, 3)
    rays = np.zeros((len(points_m), 6), np.float32)
    rays[:, :3] = scene.local(points_m)
    rays[:, 5] = 1.0
    return _first_face_from_behind(scene, rays)


def _first_face_from_behind(scene: Scene, rays: np.ndarray) -> np.ndarray:
    """:func:`inside_solid` of upward rays [M, 6] built already (float32, relative to
    ``scene.origin_m``)."""
    import open3d as o3d

    hit = scene.raycasting.cast_rays(o3d.core.Tensor.from_numpy(rays))
    tri = hit["primitive_ids"].numpy().astype(np.int64)
    met = np.isfinite(hit["t_hit"].numpy())
    out = np.zeros(len(rays), bool)
    out[met] = scene.normal[tri[met], 2] > 0.0
    return out


@numba.njit(cache=True, nogil=True)
def _probe_rays(a, e, length, per_edge, offset, probe_m, origin):  # pragma: no cover
    """Upward rays [S, 6] (float32, relative to ``origin``) from the probes of
    :meth:`Wedges.exposed` along one offset direction per edge [E, 3], piece by piece of every
    edge (``per_edge`` [E] equal pieces): each piece centre moved ``probe_m`` along it."""
    n_pieces = 0
    for i in range(len(per_edge)):
        n_pieces += per_edge[i]
    rays = np.zeros((n_pieces, 6), np.float32)
    r = 0
    for i in range(len(per_edge)):
        for piece in range(per_edge[i]):
            s = (piece + 0.5) / per_edge[i] * length[i]
            for c in range(3):
                rays[r, c] = (a[i, c] + s * e[i, c]) + probe_m * offset[i, c] - origin[c]
            rays[r, 5] = 1.0
            r += 1
    return rays


@dataclass(frozen=True)
class Wedges:
    """Diffracting edges of a scene: ``a_m``, ``b_m`` [E, 3] end points (a → b along ê),
    ``e``, ``t0``, ``n0``, ``nn`` [E, 3] edge direction, 0-face tangent and normal, n-face
    normal, ``n`` [E] exterior angle / π, the CSR ``quad_offsets`` [Q+1], ``quad_wedges`` of
    the wedges on each wall quad, and ``faces`` [E, 2] the mesh triangles of the 0- and n-face
    (None for a wedge built by hand)."""

    a_m: np.ndarray
    b_m: np.ndarray
    e: np.ndarray
    t0: np.ndarray
    n0: np.ndarray
    nn: np.ndarray
    n: np.ndarray
    quad_offsets: np.ndarray
    quad_wedges: np.ndarray
    faces: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.n)

    # derived arrays, computed once per instance (every chunk of a stage asks for them)

    @cached_property
    def length_m(self) -> np.ndarray:
        """Edge lengths [W], m."""
        return np.linalg.norm(self.b_m - self.a_m, axis=1)

    @cached_property
    def plan_mid_m(self) -> np.ndarray:
        """Edge midpoints in plan [W, 2] (east, north), m."""
        return np.ascontiguousarray(0.5 * (self.a_m + self.b_m)[:, :2])

    @cached_property
    def plan_tree(self):
        """A k-d tree (``scipy.spatial.cKDTree``) of :attr:`plan_mid_m`."""
        from scipy.spatial import cKDTree

        return cKDTree(self.plan_mid_m)

    def _once(self, key: tuple, build):
        """``build()`` once per instance and ``key`` (the frozen class's own cache)."""
        memo = self.__dict__.setdefault("_memo", {})
        if key not in memo:
            memo[key] = build()
        return memo[key]

    def aim_points(self, spacing_m: float, ends_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The points of :meth:`points_along` [S, 3] and each edge's first [W + 1] (the CSR of
        its points), once per spacing."""
        def build():
            points, edge = self.points_along(spacing_m, ends_m)
            return points, np.searchsorted(edge, np.arange(len(self) + 1))

        return self._once(("aim", float(spacing_m), float(ends_m)), build)

    def by_triangle(self, n_triangles: int) -> tuple[np.ndarray, np.ndarray]:
        """CSR triangle → the wedges with it as a face (none for hand-built wedges), once per
        mesh size."""
        def build():
            if self.faces is None or len(self) == 0:
                return empty_rows(n_triangles)
            tri = self.faces.ravel()
            order = np.argsort(tri, kind="stable")
            return (np.searchsorted(tri[order], np.arange(n_triangles + 1)).astype(np.int64),
                    (order // 2).astype(np.int64))

        return self._once(("by_triangle", int(n_triangles)), build)

    @classmethod
    def from_scene(cls, scene: Scene, wall_of_triangle: np.ndarray,
                   ground_height=None) -> Wedges:
        """Convex mesh edges shared by exactly two faces, neither of them the ground or a floor
        resting on it, cut to their exposed stretches (:meth:`exposed`).

        Parameters
        ----------
        scene : Scene
            The city mesh.
        wall_of_triangle : ndarray of int [T]
            Triangle → wall quad (−1: not a wall).
        ground_height : callable, optional
            Map points [M, 2] → ground height [M] (m); a floor at or below the ground under its
            centre rests on it (a building on terrain stands at its lowest ground). Default:
            flat ground z = 0.

        Returns
        -------
        Wedges
        """
        tri = scene.triangles.astype(np.int64)
        t = len(tri)
        edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), 1)
        face = np.tile(np.arange(t), 3)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        edges, face = edges[order], face[order]
        same = (edges[1:] == edges[:-1]).all(1)
        before = np.concatenate([[False], same[:-1]])
        after = np.concatenate([same[1:], [False]])
        first = np.flatnonzero(same & ~before & ~after)  # groups of exactly two faces
        va, vb = edges[first, 0], edges[first, 1]
        fa, fb = face[first], face[first + 1]
        v = scene.vertices_m

        def grounded(f):  # the ground, or a floor resting on it
            floor = scene.kind[f] == FLOOR
            h = np.zeros(len(f))
            if ground_height is not None and floor.any():
                h[floor] = ground_height(v[tri[f[floor]]].mean(1)[:, :2])
            return (scene.kind[f] == GROUND) | (floor & (v[tri[f]][:, :, 2].max(1) - h < 1e-6))

        na, nb = scene.normal[fa], scene.normal[fb]
        mid = 0.5 * (v[va] + v[vb])
        u = v[vb] - v[va]
        u /= np.linalg.norm(u, axis=1, keepdims=True)

        def in_face(f):
            d = v[tri[f]].mean(1) - mid
            d -= np.einsum("ij,ij->i", d, u)[:, None] * u
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        ta, tb = in_face(fa), in_face(fb)
        # convex: each face behind the other's outward normal; or a zero-thickness screen's
        # edge (both faces on one side of the edge, back to back): a knife edge, n = 2
        knife = (np.einsum("ij,ij->i", na, nb) < -1 + 1e-9) & \
            (np.einsum("ij,ij->i", ta, tb) > 1 - 1e-9)
        convex = (np.einsum("ij,ij->i", tb, na) < -1e-9) | knife
        keep = convex & ~grounded(fa) & ~grounded(fb) & (np.einsum("ij,ij->i", na, nb) < 1 - 1e-9)
        va, vb, fa, fb, na, nb, ta, tb = (x[keep] for x in (va, vb, fa, fb, na, nb, ta, tb))
        e = np.cross(ta, na)
        flip = np.einsum("ij,ij->i", e, v[vb] - v[va]) < 0
        a = np.where(flip[:, None], v[vb], v[va])
        b = np.where(flip[:, None], v[va], v[vb])
        n = 1.0 + np.arccos(np.clip(np.einsum("ij,ij->i", na, nb), -1, 1)) / np.pi
        pairs = np.concatenate([np.column_stack([wall_of_triangle[f], np.arange(len(f))])
                                for f in (fa, fb)])
        pairs = pairs[pairs[:, 0] >= 0]
        pairs = np.unique(pairs, axis=0)
        n_quads = int(wall_of_triangle.max(initial=-1)) + 1
        offsets = np.searchsorted(pairs[:, 0], np.arange(n_quads + 1)).astype(np.int64)
        return cls(a, b, e, ta, na, nb, n, offsets, pairs[:, 1].astype(np.int64),
                   np.column_stack([fa, fb])).exposed(scene)

    def exposed(self, scene: Scene, step_m: float = EXPOSURE_STEP_M,
                probe_m: float = EXPOSURE_PROBE_M) -> Wedges:
        """The stretches of every edge in open air (module docstring): each edge probed at
        the centres of ``ceil(length / step_m)`` equal pieces, three points ``probe_m`` off it
        (in front of the 0-face and of the n-face, each as far along its face, and along the
        bisector), none :func:`inside_solid`; a run of such pieces is one wedge of the result,
        with the edge's faces, angles and wall quads. Edges exposed whole are kept as they
        are.

        Returns
        -------
        Wedges
            Edge by edge in the original order, stretch by stretch along each.
        """
        length = self.length_m
        edge, piece, per_edge = self._pieces(step_m)
        every = np.arange(len(self))  # the directions per edge (the rays take them per piece)
        off_n_face = self.direction(every, np.pi * self.n) + self.nn  # along it, away, and out
        open_air = np.ones(len(edge), bool)
        for offset in (self.t0 + self.n0, off_n_face, self.bisector(every)):  # one cast each
            open_air &= ~_first_face_from_behind(scene, _probe_rays(
                self.a_m, self.e, length, per_edge, offset, probe_m, scene.origin_m))
        if open_air.all():
            return self
        # runs of open pieces: a run starts where an open piece follows a covered one or an
        # edge's first piece, and ends likewise
        starts = open_air & ((piece == 0) | ~np.r_[False, open_air[:-1]])
        ends = open_air & ((piece == per_edge[edge] - 1) | ~np.r_[open_air[1:], False])
        first, last = np.flatnonzero(starts), np.flatnonzero(ends)
        old = edge[first]
        u0 = piece[first] / per_edge[old] * length[old]
        u1 = (piece[last] + 1) / per_edge[old] * length[old]
        a = np.where((piece[first] == 0)[:, None], self.a_m[old],
                     self.a_m[old] + u0[:, None] * self.e[old])
        b = np.where((piece[last] == per_edge[old] - 1)[:, None], self.b_m[old],
                     self.a_m[old] + u1[:, None] * self.e[old])
        # the wall quads' CSR, each old wedge's pairs repeated for its stretches
        wall, wedge = row_ids(self.quad_offsets), self.quad_wedges
        new_of_old = np.searchsorted(old, np.arange(len(self) + 1))  # stretches per old wedge
        count = np.diff(new_of_old)[wedge]
        pair_wall = np.repeat(wall, count)
        pair_new = np.repeat(new_of_old[wedge], count) + (
            np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))
        order = np.lexsort((pair_new, pair_wall))
        offsets = np.searchsorted(pair_wall[order], np.arange(len(self.quad_offsets)))
        return replace(self, a_m=a, b_m=b, e=self.e[old], t0=self.t0[old], n0=self.n0[old],
                       nn=self.nn[old], n=self.n[old], quad_offsets=offsets.astype(np.int64),
                       quad_wedges=pair_new[order].astype(np.int64),
                       faces=None if self.faces is None else self.faces[old])

    def on_triangles(self, triangles: np.ndarray) -> np.ndarray:
        """Ids of the wedges with a face among mesh ``triangles`` (e.g. those a transmitter
        lights: a roof edge is lit through its roof even where its wall faces away)."""
        return np.flatnonzero(np.isin(self.faces, triangles).any(1))

    @property
    def walls(self) -> np.ndarray:
        """The wall quads of each wedge's faces [E, 2], −1 for a face that is no wall (a roof);
        the inverse of the ``quad_offsets`` / ``quad_wedges`` CSR."""
        wall, wedge = row_ids(self.quad_offsets), self.quad_wedges
        order = np.lexsort((wall, wedge))
        wall, wedge = wall[order], wedge[order]
        second = np.zeros(len(wedge), np.int64)
        second[1:] = wedge[1:] == wedge[:-1]
        out = np.full((len(self), 2), -1, np.int64)
        out[wedge, second] = wall
        return out

    def points_along(self, spacing_m: float, ends_m: float = 0.0
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Points along every edge: the centres of ``ceil(length / spacing_m)`` equal pieces
        (at least one) and, with ``ends_m`` > 0, the two points that far inside its ends (at
        most half the edge), moved :data:`VALIDATION_OFFSET_M` off the edge along the
        bisector.

        Returns
        -------
        (points_m [S, 3], wedge [S]) : tuple of ndarray, the points edge by edge, each edge's
        from its end ``a_m`` to ``b_m``.
        """
        edge, piece, per_edge = self._pieces(spacing_m)
        along = (piece + 0.5) / per_edge[edge]
        if ends_m > 0:
            inside = np.minimum(ends_m / self.length_m, 0.5)
            edge = np.concatenate([edge, np.arange(len(self)), np.arange(len(self))])
            along = np.concatenate([along, inside, 1.0 - inside])
            order = np.lexsort((along, edge))
            edge, along = edge[order], along[order]
        points = self.a_m[edge] + along[:, None] * (self.b_m - self.a_m)[edge] \
            + VALIDATION_OFFSET_M * self.bisector(np.arange(len(self)))[edge]
        return points, edge

    def _pieces(self, spacing_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each edge cut into ``ceil(length / spacing_m)`` equal pieces (at least one): the
        edge [S] and index along it [S] of every piece, and the pieces per edge [E]."""
        per_edge = np.maximum(1, np.ceil(self.length_m / spacing_m)).astype(np.int64)
        edge = np.repeat(np.arange(len(self)), per_edge)
        piece = np.arange(len(edge)) - np.repeat(np.cumsum(per_edge) - per_edge, per_edge)
        return edge, piece, per_edge

    def direction(self, idx: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Unit vectors [M, 3] at angles ``phi`` [M] around wedges ``idx`` [M] (module
        docstring: cos φ t̂0 + sin φ n̂0)."""
        return np.cos(phi)[:, None] * self.t0[idx] + np.sin(phi)[:, None] * self.n0[idx]

    def phi(self, idx: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Angle φ ∈ [0, 2π) of directions [M, 3] (from the edge) around wedges ``idx`` [M]."""
        x = np.einsum("ij,ij->i", direction, self.t0[idx])
        y = np.einsum("ij,ij->i", direction, self.n0[idx])
        return np.mod(np.arctan2(y, x), 2 * np.pi)

    def bisector(self, idx: np.ndarray) -> np.ndarray:
        """Unit vectors [M, 3] halfway through the exterior of wedges ``idx``."""
        return self.direction(idx, 0.5 * np.pi * self.n[idx])


def lit_wedges_of(wedges: Wedges, lit: np.ndarray, lit_wedges: np.ndarray | None
                  ) -> np.ndarray:
    """The wedges a transmitter lights: those of its ``lit`` walls and ``lit_wedges`` (roof
    edges lit through their roofs, edges in its sight: :func:`stages.lte.channel.lit_from`)."""
    return np.union1d(subset_rows(wedges.quad_offsets, wedges.quad_wedges,
                                  np.asarray(lit, np.int64))[1],
                      [] if lit_wedges is None else lit_wedges).astype(np.int64)


# the diffraction point on an edge (Keller's cone), compiled: every diffracted-path kernel
# solves it per candidate

@numba.njit(cache=True, nogil=True, inline="always")
def edge_frame(x, w, a, e):  # pragma: no cover (compiled)
    """Point ``x`` [3] in wedge ``w``'s edge frame: (abscissa along the edge line from its end
    ``a``, distance from the line), m."""
    along = 0.0
    for c in range(3):
        along += (x[c] - a[w, c]) * e[w, c]
    off = 0.0
    for c in range(3):
        off += (x[c] - a[w, c] - along * e[w, c]) ** 2
    return along, np.sqrt(off)


@numba.njit(cache=True, nogil=True, inline="always")
def edge_point(src, dst, w, a, e, length, n0, nn):  # pragma: no cover (compiled)
    """Diffraction point on wedge ``w`` of the unfolded path ``src`` → edge → ``dst``:
    (kept, x, y, z), kept when it lies inside the edge and both ends are outside the wedge
    (0 < φ, φ' < nπ: for a convex wedge, in front of one face or the other)."""
    at, rt = edge_frame(src, w, a, e)
    return edge_point_from(at, rt, src, dst, w, a, e, length, n0, nn)


@numba.njit(cache=True, nogil=True, inline="always")
def edge_point_from(at, rt, src, dst, w, a, e, length, n0, nn):  # pragma: no cover (compiled)
    """:func:`edge_point` with ``src``'s :func:`edge_frame` given (``at``, ``rt``): a source
    shared by many receivers is framed once per wedge."""
    ar, rr = edge_frame(dst, w, a, e)
    s = at + (ar - at) * rt / max(rt + rr, 1e-300)  # branch-free: it runs per candidate
    dx, dy, dz = a[w, 0] + s * e[w, 0], a[w, 1] + s * e[w, 1], a[w, 2] + s * e[w, 2]
    kept = ((rt + rr > 0.0) & (s > 1e-6) & (s < length[w] - 1e-6)
            & outside(src, dx, dy, dz, w, n0, nn) & outside(dst, dx, dy, dz, w, n0, nn))
    return kept, dx, dy, dz


@numba.njit(cache=True, nogil=True, inline="always")
def outside(x, dx, dy, dz, w, n0, nn):  # pragma: no cover (compiled)
    """Point ``x`` strictly in front of face 0 or face n of wedge ``w`` seen from (dx, dy, dz)."""
    f0 = (x[0] - dx) * n0[w, 0] + (x[1] - dy) * n0[w, 1] + (x[2] - dz) * n0[w, 2]
    fn = (x[0] - dx) * nn[w, 0] + (x[1] - dy) * nn[w, 1] + (x[2] - dz) * nn[w, 2]
    return (f0 > 0.0) | (fn > 0.0)

