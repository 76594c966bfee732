import numpy as np
import open3d as o3d
import pytest
import shapely

from stages.scene import GROUND, ROOF, WALL, Scene, scene_from_footprints


def _cast(scene: Scene, origins, directions):
    rays = np.hstack([scene.local(origins), np.asarray(directions, float)])
    hit = scene.raycasting.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    return hit["t_hit"].numpy(), hit["primitive_ids"].numpy()


def _edge_use(tris: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0, return_counts=True)[1]


def test_ray_hits_box_at_analytic_distance():
    # box 10 m x 20 m x 15 m with its west wall at x = 30, and a second building further away
    scene = scene_from_footprints([shapely.box(30, -10, 40, 10), shapely.box(100, -5, 110, 5)],
                                  [15.0, 30.0], building_ids=[7, 8])
    # ray from (0, 0, 1.5) due east, and one 30 deg up toward the roof edge
    t, prim = _cast(scene, [[0, 0, 1.5], [0, 0, 1.5], [0, 0, 1.5]],
                    [[1, 0, 0], [np.cos(np.radians(20)), 0, np.sin(np.radians(20))], [0, 0, 1]])
    assert t[0] == pytest.approx(30.0, abs=1e-4)
    assert scene.building_id[prim[0]] == 7 and scene.kind[prim[0]] == WALL
    np.testing.assert_allclose(scene.normal[prim[0]], [-1, 0, 0])
    # at 20 deg the ray rises 30 tan 20 = 10.9 m < 13.5 m: still the west wall
    assert t[1] == pytest.approx(30.0 / np.cos(np.radians(20)), abs=1e-4)
    assert np.isinf(t[2])  # straight up: open sky
    # downward ray hits the ground plane
    t, prim = _cast(scene, [[0, 0, 1.5]], [[0, 0, -1]])
    assert t[0] == pytest.approx(1.5, abs=1e-5) and scene.kind[prim[0]] == GROUND
    # from above the roof of building 8
    t, prim = _cast(scene, [[105, 0, 50]], [[0, 0, -1]])
    assert t[0] == pytest.approx(20.0, abs=1e-4) and scene.kind[prim[0]] == ROOF
    assert scene.building_id[prim[0]] == 8


def test_buildings_are_closed(helsinki_scene):
    bids = helsinki_scene.building_id
    for bid in np.unique(bids[bids >= 0]):
        uses = _edge_use(helsinki_scene.triangles[bids == bid])
        assert np.all(uses == 2), f"building {bid} has an open or non-manifold edge"


def test_normals_point_outward(helsinki_scene, helsinki_city):
    """A point just outside each wall triangle, along its normal, is outside its footprint,
    and just inside, against it, is inside."""
    s = helsinki_scene
    walls = np.flatnonzero(s.kind == WALL)
    centre = s.vertices_m[s.triangles[walls]].mean(axis=1)
    # geometric normal from the winding agrees with the stored normal
    v = s.vertices_m[s.triangles[walls]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(n, s.normal[walls], atol=1e-6)
    footprint = dict(zip(helsinki_city.buildings["building_id"],
                         helsinki_city.buildings.geometry, strict=True))
    polys = np.array([footprint[b] for b in s.building_id[walls]], dtype=object)
    out = centre[:, :2] + 0.05 * s.normal[walls, :2]
    inside = centre[:, :2] - 0.05 * s.normal[walls, :2]
    assert not shapely.contains_xy(polys, out[:, 0], out[:, 1]).any()
    assert shapely.contains_xy(polys, inside[:, 0], inside[:, 1]).mean() > 0.999


def test_courtyard_is_open_to_the_sky():
    ring = shapely.Polygon(shapely.box(0, 0, 60, 60).exterior.coords,
                           [shapely.box(20, 20, 40, 40).exterior.coords])
    scene = scene_from_footprints([ring], [20.0])
    t, prim = _cast(scene, [[30, 30, 1.5], [10, 10, 30.0]], [[0, 0, 1], [0, 0, -1]])
    assert np.isinf(t[0])  # courtyard: sky above
    assert t[1] == pytest.approx(10.0, abs=1e-4) and scene.kind[prim[1]] == ROOF
    # from the courtyard toward the east: the inner wall at x = 40, normal pointing back (-x)
    t, prim = _cast(scene, [[30, 30, 1.5]], [[1, 0, 0]])
    assert t[0] == pytest.approx(10.0, abs=1e-4)
    np.testing.assert_allclose(scene.normal[prim[0]], [-1, 0, 0])
    assert np.all(_edge_use(scene.triangles[scene.building_id == 0]) == 2)


def test_save_load_roundtrip(tmp_path, helsinki_scene):
    helsinki_scene.save(tmp_path / "s.ply", tmp_path / "s.npz")
    back = Scene.load(tmp_path / "s.ply", tmp_path / "s.npz")
    np.testing.assert_array_equal(back.vertices_m, helsinki_scene.vertices_m)
    np.testing.assert_array_equal(back.triangles, helsinki_scene.triangles)
    np.testing.assert_array_equal(back.building_id, helsinki_scene.building_id)
    mesh = o3d.t.io.read_triangle_mesh(str(tmp_path / "s.ply"))  # a standard PLY for others
    assert mesh.triangle.indices.shape[0] == helsinki_scene.n_triangles


def test_multipolygon_footprint_is_one_prism_per_part_and_bad_input_says_why():
    two = shapely.MultiPolygon([shapely.box(0, 0, 10, 10), shapely.box(20, 0, 30, 10)])
    multi = scene_from_footprints([two], [12.0], building_ids=[5])
    apart = scene_from_footprints([shapely.box(0, 0, 10, 10), shapely.box(20, 0, 30, 10)],
                                  [12.0, 12.0], building_ids=[5, 5])
    assert multi.n_triangles == apart.n_triangles
    np.testing.assert_array_equal(multi.building_id, apart.building_id)
    bowtie = shapely.Polygon([(0, 0), (10, 10), (10, 0), (0, 10)])
    with pytest.raises(ValueError, match=r"footprint 0 is not a valid polygon: Self-intersection"):
        scene_from_footprints([bowtie], [10.0])
    with pytest.raises(ValueError, match="footprint 1 is a LineString, not a Polygon"):
        scene_from_footprints([shapely.box(0, 0, 1, 1), shapely.LineString([(0, 0), (1, 1)])],
                              [5.0, 5.0])
