"""The 3D scene: building footprints extruded into a closed triangle mesh over a ground plane.

Every triangle carries the id of its building (-1 for the ground), its kind (:data:`KINDS`) and
its outward unit normal. The mesh persists as a binary little-endian PLY (float64 vertices,
faces with ``building_id`` and ``kind`` properties, readable by Open3D, MeshLab and Blender)
plus an ``.npz`` sidecar with the per-triangle attributes; :attr:`Scene.raycasting` is the
Open3D ``RaycastingScene`` (Embree BVH, float32) built on first use.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

KINDS = {"ground": 0, "wall": 1, "roof": 2, "floor": 3, "structure": 4}
GROUND, WALL, ROOF, FLOOR, STRUCTURE = (KINDS[k] for k in ("ground", "wall", "roof", "floor",
                                                          "structure"))

GROUND_MARGIN_M = 500.0  # ground plane beyond the footprints (DESIGN.md §4)
# a footprint narrower than a wavelength at the seed's 2.1 GHz LTE carrier is a zero-thickness
# screen — a knife edge to diffraction, not two 90° wedges a fraction of a wavelength apart
# (issue 36; c / 2.1 GHz)
SCREEN_WIDTH_M = 299792458.0 / 2.1e9
SCREEN_FILL = 0.8  # the footprint fills this much of its minimum rectangle: a straight slab
ORIGIN_STEP_M = 1000.0  # local origin of the float32 copy: the scene centre, to the kilometre
_FACE_DTYPE = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("building_id", "<i4"), ("kind", "u1")])


def local_origin_m(vertices_m: np.ndarray) -> np.ndarray:
    """The centre [3] (m) of the points' bounding box rounded to :data:`ORIGIN_STEP_M`; zeros
    for no points. Float32 ray-casting copies are placed relative to it."""
    if len(vertices_m) == 0:
        return np.zeros(3)
    centre = 0.5 * (vertices_m.min(0) + vertices_m.max(0))
    return np.round(centre / ORIGIN_STEP_M) * ORIGIN_STEP_M


@dataclass
class Scene:
    """A triangle mesh with per-triangle attributes, in ENU metres.

    Attributes
    ----------
    vertices_m : float64[V, 3]
    triangles : int32[T, 3]       vertex indices, counter-clockwise seen from outside
    building_id : int32[T]        -1 for the ground
    kind : uint8[T]               :data:`KINDS`
    normal : float64[T, 3]        outward unit normals
    """

    vertices_m: np.ndarray
    triangles: np.ndarray
    building_id: np.ndarray
    kind: np.ndarray
    normal: np.ndarray
    _raycasting: object = field(default=None, repr=False, compare=False)

    @property
    def n_triangles(self) -> int:
        """Number of triangles T."""
        return len(self.triangles)

    @functools.cached_property
    def origin_m(self) -> np.ndarray:
        """Local origin [3] (m) of the float32 ray-casting copy: the centre of the vertices'
        bounding box rounded to :data:`ORIGIN_STEP_M` (0 for a scene already centred), so that
        ray casting does not depend on where the coordinates sit. Ray origins given to
        :attr:`raycasting` are relative to it (:meth:`local`)."""
        return local_origin_m(self.vertices_m)

    def local(self, points_m) -> np.ndarray:
        """Points [..., 3] (ENU m) relative to :attr:`origin_m`, float64."""
        return np.asarray(points_m, dtype=float) - self.origin_m

    @property
    def raycasting(self):
        """The ``open3d.t.geometry.RaycastingScene`` of this mesh (built once, lazily), in
        coordinates relative to :attr:`origin_m`."""
        if self._raycasting is None:
            import open3d as o3d

            rc = o3d.t.geometry.RaycastingScene()
            rc.add_triangles(
                o3d.core.Tensor(self.local(self.vertices_m).astype(np.float32)),
                o3d.core.Tensor(self.triangles.astype(np.uint32)))
            self._raycasting = rc
        return self._raycasting

    def build_bvh(self) -> Scene:
        """Build and commit the Open3D BVH now (one tiny query), so that threads sharing the
        scene afterwards only read it. Returns the scene."""
        import open3d as o3d

        ray = o3d.core.Tensor(np.array([[0, 0, 0, 0, 0, 1]], dtype=np.float32))
        self.raycasting.test_occlusions(ray)
        return self

    def save(self, ply_path: Path, sidecar_path: Path) -> None:
        """Write the mesh as binary PLY and the per-triangle attributes as ``.npz``."""
        header = (
            "ply\nformat binary_little_endian 1.0\ncomment integroute scene, ENU metres\n"
            f"element vertex {len(self.vertices_m)}\n"
            "property double x\nproperty double y\nproperty double z\n"
            f"element face {self.n_triangles}\n"
            "property list uchar int vertex_indices\nproperty int building_id\n"
            "property uchar kind\nend_header\n"
        ).encode("ascii")
        faces = np.empty(self.n_triangles, dtype=_FACE_DTYPE)
        faces["n"], faces["v"] = 3, self.triangles
        faces["building_id"], faces["kind"] = self.building_id, self.kind
        with open(ply_path, "wb") as fh:
            fh.write(header)
            fh.write(np.ascontiguousarray(self.vertices_m, dtype="<f8").tobytes())
            fh.write(faces.tobytes())
        np.savez(sidecar_path, building_id=self.building_id, kind=self.kind, normal=self.normal)

    @classmethod
    def load(cls, ply_path: Path, sidecar_path: Path) -> Scene:
        """Read a scene written by :meth:`save`; ValueError if PLY and sidecar disagree."""
        raw = Path(ply_path).read_bytes()
        end = raw.index(b"end_header\n") + len(b"end_header\n")
        header = raw[:end].decode("ascii").splitlines()
        n_v = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
        n_f = int(next(h for h in header if h.startswith("element face")).split()[-1])
        verts = np.frombuffer(raw, dtype="<f8", count=3 * n_v, offset=end).reshape(n_v, 3)
        faces = np.frombuffer(raw, dtype=_FACE_DTYPE, count=n_f, offset=end + 24 * n_v)
        side = np.load(sidecar_path)
        if len(side["kind"]) != n_f:
            raise ValueError(f"{sidecar_path}: {len(side['kind'])} triangles, {ply_path}: {n_f}")
        return cls(verts.copy(), faces["v"].astype(np.int32), side["building_id"],
                   side["kind"], side["normal"])


def _ring_walls(ring: np.ndarray, base_m: float, top_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Wall triangles [2k, 3, 3] and outward normals [2k, 3] of one closed ring [k+1, 2].

    Rings are oriented so that the solid lies on their left (exterior CCW, holes CW, as
    :func:`shapely.orient_polygons` gives); the outward normal is then (dy, −dx).
    """
    p, q = ring[:-1], ring[1:]
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    keep = length > 0
    p, q, d, length = p[keep], q[keep], d[keep], length[keep]
    zb = np.full(len(p), base_m)
    zt = np.full(len(p), top_m)
    p0, q0 = np.column_stack([p, zb]), np.column_stack([q, zb])
    p1, q1 = np.column_stack([p, zt]), np.column_stack([q, zt])
    tris = np.concatenate([np.stack([p0, q0, q1], 1), np.stack([p0, q1, p1], 1)])
    n = np.column_stack([d[:, 1] / length, -d[:, 0] / length, np.zeros(len(p))])
    return tris, np.concatenate([n, n])


def _cap_triangles(polygon: shapely.Polygon) -> np.ndarray:
    """Triangles [k, 3, 2] covering a polygon with holes (GEOS constrained Delaunay), CCW."""
    tri = shapely.get_parts(shapely.constrained_delaunay_triangles(polygon))
    xy = shapely.get_coordinates(shapely.get_exterior_ring(tri)).reshape(len(tri), 4, 2)[:, :3]
    cross = ((xy[:, 1, 0] - xy[:, 0, 0]) * (xy[:, 2, 1] - xy[:, 0, 1])
             - (xy[:, 1, 1] - xy[:, 0, 1]) * (xy[:, 2, 0] - xy[:, 0, 0]))
    xy[cross < 0] = xy[cross < 0][:, ::-1]
    return xy[np.abs(cross) > 0]


def building_triangles(polygon: shapely.Polygon, base_m: float, top_m: float):
    """Closed prism of one footprint, outward normals.

    Parameters
    ----------
    polygon : shapely.Polygon
        Footprint (ENU m; holes become courtyard walls).
    base_m, top_m : float
        Heights of the floor and the roof, m (ENU up).

    Returns
    -------
    (triangles, normals, kinds) : tuple of ndarray
        Vertices [T, 3, 3] (m), unit outward normals [T, 3], triangle kinds [T]
        (``WALL``, ``ROOF``, ``FLOOR``).
    """
    polygon = shapely.orient_polygons(shapely.remove_repeated_points(polygon))
    walls, wall_n = [], []
    for ring in [polygon.exterior, *polygon.interiors]:
        t, n = _ring_walls(np.asarray(ring.coords)[:, :2], base_m, top_m)
        walls.append(t)
        wall_n.append(n)
    cap = _cap_triangles(polygon)
    roof = np.concatenate([cap, np.full((*cap.shape[:2], 1), top_m)], axis=2)
    floor = np.concatenate([cap[:, ::-1], np.full((*cap.shape[:2], 1), base_m)], axis=2)
    tris = np.concatenate([*walls, roof, floor])
    normals = np.concatenate([*wall_n, np.tile([0.0, 0.0, 1.0], (len(cap), 1)),
                              np.tile([0.0, 0.0, -1.0], (len(cap), 1))])
    kinds = np.concatenate([np.full(sum(len(w) for w in walls), WALL, np.uint8),
                            np.full(len(cap), ROOF, np.uint8), np.full(len(cap), FLOOR, np.uint8)])
    return tris, normals, kinds


def screen_line(polygon: shapely.Polygon, width_m: float = SCREEN_WIDTH_M
                ) -> np.ndarray | None:
    """The centre line [2, 2] of a footprint that is a straight slab narrower than
    ``width_m`` (its minimum rotated rectangle's short side, and it fills at least
    :data:`SCREEN_FILL` of that rectangle), else None."""
    rect = polygon.minimum_rotated_rectangle
    if not isinstance(rect, shapely.Polygon):  # degenerate (a line)
        return None
    xy = np.asarray(rect.exterior.coords)[:4]
    side = np.hypot(*(np.roll(xy, -1, 0) - xy).T)
    short = int(np.argmin(side[:2]))  # sides 0 and 2 are parallel, so are 1 and 3
    if side[short] >= width_m or polygon.area < SCREEN_FILL * rect.area:
        return None
    # the midpoints of the two short sides
    mids = 0.5 * (xy + np.roll(xy, -1, 0))
    return mids[[short, short + 2]]


def screen_triangles(line_m: np.ndarray, base_m: float, top_m: float):
    """A zero-thickness vertical screen over ``line_m`` [2, 2]: two back-to-back wall quads
    (outward normals opposite) sharing their edges, so its top and ends are knife edges
    (exterior angle 2π) of the mesh. Returns as :func:`building_triangles` (``WALL`` only)."""
    tris, normals = _ring_walls(np.asarray(line_m, float)[[0, 1, 0]], base_m, top_m)
    return tris, normals, np.full(len(tris), WALL, np.uint8)


def _footprint_parts(geom, i: int) -> list:
    """The polygons of footprint ``i`` (a Polygon or a MultiPolygon's parts); ValueError that
    says what is wrong with anything else."""
    if isinstance(geom, shapely.MultiPolygon):
        parts = list(geom.geoms)
    elif isinstance(geom, shapely.Polygon):
        parts = [geom]
    else:
        raise ValueError(f"footprint {i} is a {type(geom).__name__}, not a Polygon or "
                         f"MultiPolygon")
    if geom.is_empty:
        raise ValueError(f"footprint {i} is empty")
    if not geom.is_valid:
        raise ValueError(f"footprint {i} is not a valid polygon: {shapely.is_valid_reason(geom)}"
                         f" (shapely.make_valid repairs most such footprints)")
    return parts


def scene_from_footprints(
    polygons_enu: list[shapely.Polygon],
    heights_m,
    ground_margin_m: float = GROUND_MARGIN_M,
    base_m=None,
    building_ids=None,
    terrain: tuple[np.ndarray, np.ndarray] | None = None,
    structure=None,
    screen_width_m: float = SCREEN_WIDTH_M,
) -> Scene:
    """Extrude footprints into a closed mesh over a ground plane at z = 0, or over terrain.

    Parameters
    ----------
    polygons_enu : footprints in ENU metres, Polygons or MultiPolygons (holes allowed;
        invalid ones are an error that says why).
    heights_m : top height above ground per footprint [B].
    ground_margin_m : the ground covers the footprints' bounding box plus this margin.
    base_m : bottom height per footprint [B] (default 0: on the ground).
    building_ids : id per footprint [B] stored on its triangles (default 0..B-1).
    terrain : (vertices_m [V, 3], triangles [T, 3], CCW from above) replacing the ground plane
        (:func:`stages.terrain.terrain_mesh`); heights and bases are then absolute ENU up.
    structure : bool per footprint [B]: raised structures (bridges, viaducts), every triangle
        of kind ``STRUCTURE`` — they occlude, and reflect nothing (walls alone are reflectors).
    screen_width_m : a footprint part that is a straight slab narrower than this becomes a
        zero-thickness screen (:func:`screen_line`, :func:`screen_triangles`); 0: none.
    """
    heights = np.asarray(heights_m, dtype=float)
    base = np.zeros(len(polygons_enu)) if base_m is None else np.asarray(base_m, dtype=float)
    ids = np.arange(len(polygons_enu)) if building_ids is None else np.asarray(building_ids)
    if not (len(heights) == len(base) == len(ids) == len(polygons_enu)):
        raise ValueError("polygons_enu, heights_m, base_m and building_ids differ in length")
    tris, normals, kinds, bids = [], [], [], []
    for i, poly in enumerate(polygons_enu):
        for part in _footprint_parts(poly, i):  # a MultiPolygon: one prism per part
            if heights[i] <= base[i]:
                raise ValueError(f"footprint {i}: height {heights[i]} m is not above its base")
            raised = structure is not None and structure[i]
            line = None if raised or screen_width_m <= 0 else screen_line(part, screen_width_m)
            if line is not None:
                t, n, k = screen_triangles(line, base[i], heights[i])
            else:
                t, n, k = building_triangles(part, base[i], heights[i])
            if raised:
                k = np.full(len(k), STRUCTURE, np.uint8)
            tris.append(t)
            normals.append(n)
            kinds.append(k)
            bids.append(np.full(len(t), ids[i], np.int32))
    if terrain is None:
        bounds = (np.array(shapely.total_bounds(polygons_enu)) if polygons_enu
                  else np.zeros(4))
        x0, y0 = bounds[:2] - ground_margin_m
        x1, y1 = bounds[2:] + ground_margin_m
        ground = np.array([[[x0, y0, 0], [x1, y0, 0], [x1, y1, 0]],
                           [[x0, y0, 0], [x1, y1, 0], [x0, y1, 0]]], dtype=float)
        ground_n = np.tile([0.0, 0.0, 1.0], (2, 1))
    else:
        ground = np.asarray(terrain[0], float)[np.asarray(terrain[1])]
        ground_n = np.cross(ground[:, 1] - ground[:, 0], ground[:, 2] - ground[:, 0])
        ground_n /= np.linalg.norm(ground_n, axis=1, keepdims=True)
    tris.append(ground)
    normals.append(ground_n)
    kinds.append(np.full(len(ground), GROUND, np.uint8))
    bids.append(np.full(len(ground), -1, np.int32))
    all_tris = np.concatenate(tris)
    vertices, inverse = np.unique(all_tris.reshape(-1, 3), axis=0, return_inverse=True)
    return Scene(vertices_m=vertices, triangles=inverse.reshape(-1, 3).astype(np.int32),
                 building_id=np.concatenate(bids), kind=np.concatenate(kinds),
                 normal=np.concatenate(normals))
