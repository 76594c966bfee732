"""The ground as a reflector: the plane of the terrain facet under a point, images in it, and the
check that a bounce point lies on that plane's facets.

A flat scene's ground is z = 0 (its two ground triangles); over terrain (:mod:`stages.terrain`)
every ground bounce of a receiver's paths (G, WG, GW, GD, DG) is solved by the image method in
the plane of the facet under that receiver, and kept only when the bounce point lies on a facet
of the same plane (:meth:`Ground.on_plane`): exact wherever the terrain is planar around the
receiver; a bounce that would land on a differently tilted facet is dropped (an under-count,
never a wrong path).
"""

from __future__ import annotations

import numpy as np

from stages.scene import GROUND, Scene
from stages.terrain import TerrainSurface

COPLANAR_TOL = 1e-6  # facet planes this close (normal components, offset in m) are one plane


class Ground:
    """The scene's ground triangles as facet planes.

    Parameters
    ----------
    scene : Scene
        Its ``GROUND`` triangles (a flat plane or a terrain mesh).
    """

    def __init__(self, scene: Scene):
        tri = scene.triangles[scene.kind == GROUND]
        self.surface = TerrainSurface(scene.vertices_m, tri)
        self.is_flat = self.surface.is_flat

    def height_m(self, xy_m) -> np.ndarray:
        """Ground height [M] (m) under map points [M, 2]; NaN off the ground."""
        if self.is_flat:
            return np.zeros(len(np.asarray(xy_m).reshape(-1, 2)))
        return self.surface.height_m(xy_m)

    def plane_under(self, xy_m) -> tuple[np.ndarray, np.ndarray]:
        """(normal [M, 3], offset [M]) of the facet under each map point (n·x = offset);
        off the ground: the horizontal plane z = 0."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        if self.is_flat:
            return np.tile([0.0, 0.0, 1.0], (len(xy), 1)), np.zeros(len(xy))
        f = self.surface.facet(xy)
        normal = np.where(f[:, None] >= 0, self.surface.normal[np.maximum(f, 0)], [0, 0, 1.0])
        return normal, np.where(f >= 0, self.surface.offset[np.maximum(f, 0)], 0.0)

    def on_plane(self, points_m, normal, offset) -> np.ndarray:
        """Whether each point [M, 3] lies on a ground facet of the plane (normal [M, 3],
        offset [M]) it was solved in."""
        pts = np.asarray(points_m, float).reshape(-1, 3)
        if self.is_flat or len(pts) == 0:
            return np.ones(len(pts), bool)
        n2, c2 = self.plane_under(pts[:, :2])
        return ((np.abs(n2 - normal) <= COPLANAR_TOL).all(1)
                & (np.abs(c2 - offset) <= COPLANAR_TOL * (1 + np.abs(offset))))


def mirror(points_m: np.ndarray, normal: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Images [M, 3] of points in planes n·x = offset: x − 2 (n·x − offset) n."""
    d = np.einsum("ij,ij->i", points_m, normal) - offset
    return points_m - 2 * d[:, None] * normal


def crossing(a_m: np.ndarray, b_m: np.ndarray, normal: np.ndarray,
             offset: np.ndarray) -> np.ndarray:
    """Where the segments a → b [M, 3] cross the planes n·x = offset."""
    da = np.einsum("ij,ij->i", a_m, normal) - offset
    db = np.einsum("ij,ij->i", b_m, normal) - offset
    return a_m + (da / (da - db))[:, None] * (b_m - a_m)
