"""Terrain: DEM readers, void filling, the mesh in the ENU frame, buildings and nodes on it."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from stages import terrain
from stages.atlas import SkyGrid, compute_chunk
from stages.frames import WGS84_A_M, EnuFrame
from stages.scene import FLOOR, GROUND, ROOF, scene_from_footprints
from tests.conftest import shared_file

FRAME = EnuFrame(45.0, 0.0)


def _dem(heights_of_en, half_deg=0.3, step_deg=0.002) -> terrain.Dem:
    """A synthetic geographic DEM around FRAME whose post heights are a function of the posts'
    map (east, north) metres."""
    lat = FRAME.lat0_deg + half_deg - np.arange(int(2 * half_deg / step_deg) + 1) * step_deg
    lon = FRAME.lon0_deg - half_deg + np.arange(int(2 * half_deg / step_deg) + 1) * step_deg
    e, n = FRAME.map_en(*np.meshgrid(lon, lat))
    return terrain.Dem(heights_of_en(e, n).astype(float), lat, lon, 0, "synthetic")


def _boundary_el(scene, rx, az_deg, el_step_deg=0.02):
    """Lowest clear elevation (deg) of the atlas column nearest ``az_deg``."""
    grid = SkyGrid(1.0, el_step_deg, 0.0)
    los = compute_chunk(scene, rx[None], grid)[0][0]
    col = int(np.argmin(np.abs(grid.az_deg - az_deg)))
    blocked = np.flatnonzero(~los[:, col])
    return grid.el_deg[blocked.max() + 1] - 0.5 * el_step_deg if len(blocked) else 0.0


def test_ridge_masks_the_sky_with_the_earths_curvature():
    """A straight N–S ridge 600 m high, its front 20 km east: the atlas's LOS boundary to the
    east is atan((h − h_rx − d²/2R)/d) within one cell, and not the flat-Earth value."""
    probe = _dem(lambda e, n: e)
    j = int(np.argmin(np.abs(probe.heights_m[len(probe.lat_deg) // 2] - 20000.0)))
    d = float(probe.heights_m[len(probe.lat_deg) // 2, j])  # the front's east distance
    h, h_rx = 600.0, 1.5
    dem = _dem(lambda e, n: np.where((e >= d - 1.0) & (e <= d + 2000.0), h, 0.0))
    mesh = terrain.terrain_mesh(dem, FRAME, (-200, -200, 200, 200), horizon_m=25000.0)
    assert mesh.counts["max_stride"] == 1  # the front post is kept at this spacing
    scene = scene_from_footprints([], [], terrain=(mesh.vertices_m, mesh.triangles))
    surface = terrain.TerrainSurface(mesh.vertices_m, mesh.triangles)
    rx = np.array([0.0, 0.0, surface.height_m([[0.0, 0.0]])[0] + h_rx])
    el = _boundary_el(scene, rx, 90.0)
    radius = WGS84_A_M  # the prime-vertical radius at 45° differs by < 0.2 %: << one cell
    curved = np.degrees(np.arctan((h - h_rx - d ** 2 / (2 * radius)) / d))
    flat = np.degrees(np.arctan((h - h_rx) / d))
    assert abs(el - curved) <= 0.02
    assert abs(el - flat) > 3 * 0.02
    assert _boundary_el(scene, rx, 270.0) == 0.0  # nothing to the west: the horizon is clear


def test_far_terrain_is_decimated_with_distance_and_stays_crack_free():
    dem = _dem(lambda e, n: 50 * np.sin(e / 3000.0) * np.cos(n / 2000.0) + 100, step_deg=0.0005)
    near = terrain.terrain_mesh(dem, FRAME, (-300, -300, 300, 300), horizon_m=0.0)
    far = terrain.terrain_mesh(dem, FRAME, (-300, -300, 300, 300), horizon_m=20000.0)
    assert near.counts["max_stride"] == 1 and far.counts["max_stride"] >= 4
    full_posts = (40600 / (0.0005 * 111e3)) * (40600 / (0.0005 * 78.8e3))
    assert far.counts["posts"] < 0.3 * full_posts  # bounded: far fewer than every post
    # crack-free: every interior edge is shared by exactly two triangles
    edges = np.sort(far.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    assert np.unique(edges, axis=0, return_counts=True)[1].max() == 2
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    rim = far.vertices_m[np.unique(uniq[count == 1])]  # boundary edges: the outer rim only
    gap = np.maximum(np.abs(rim[:, :2]) - 300.0, 0.0)
    assert np.hypot(gap[:, 0], gap[:, 1]).min() > 19000.0


def test_terrain_surface_height_and_curvature():
    """A zero-height DEM is the ellipsoid: the surface drops by d²/2R with distance."""
    dem = _dem(lambda e, n: 0.0 * e)
    mesh = terrain.terrain_mesh(dem, FRAME, (-10000, -100, 10000, 100), horizon_m=0.0)
    surface = terrain.TerrainSurface(mesh.vertices_m, mesh.triangles)
    z = surface.height_m([[0.0, 0.0], [10000.0, 0.0]])
    assert z[0] == pytest.approx(0.0, abs=0.05)
    assert z[1] == pytest.approx(-10000.0 ** 2 / (2 * WGS84_A_M), abs=0.3)  # −7.8 m
    assert np.isnan(surface.height_m([[1e6, 0.0]])[0])


def _plane_mesh(a=0.1, b=-0.05, c=400.0, half=500.0):
    xs = np.linspace(-half, half, 11)
    xx, yy = np.meshgrid(xs, xs)
    v = np.column_stack([xx.ravel(), yy.ravel(), (a * xx + b * yy + c).ravel()])
    i = np.arange(10)
    q = (i[:, None] * 11 + i[None, :]).ravel()
    tri = np.concatenate([np.column_stack([q, q + 1, q + 12]),
                          np.column_stack([q, q + 12, q + 11])])
    return v, tri.astype(np.int32)


def test_building_on_a_tilted_plane_stands_on_its_lowest_corner():
    a, b, c = 0.1, -0.05, 400.0
    v, tri = _plane_mesh(a, b, c)
    surface = terrain.TerrainSurface(v, tri)
    square = shapely.box(10, 20, 40, 60)
    lowest = min(a * x + b * y + c for x, y in [(10, 20), (40, 20), (10, 60), (40, 60)])
    base = terrain.footprint_base_m(surface, [square])
    assert base[0] == pytest.approx(lowest, abs=1e-6)  # corner (10, 60): 398.0 m
    scene = scene_from_footprints([square], base + 12.0, base_m=base, terrain=(v, tri))
    z = scene.vertices_m[scene.triangles]
    assert z[scene.kind == FLOOR][:, :, 2] == pytest.approx(lowest)
    assert z[scene.kind == ROOF][:, :, 2] == pytest.approx(lowest + 12.0)
    ground = scene.normal[scene.kind == GROUND]
    assert np.allclose(ground, np.array([-a, -b, 1.0]) / np.sqrt(a * a + b * b + 1))
    h = surface.height_m([[25.0, 30.0], [-123.0, 456.0]])
    assert h == pytest.approx([a * 25 + b * 30 + c, a * -123 + b * 456 + c])


def test_flat_dem_gives_the_flat_ground_atlas():
    """Zero terrain under a small city: the same atlas as the flat ground plane (the
    ellipsoid's 3 mm drop over 200 m moves no LOS cell and no excess by 1 cm)."""
    feet = [shapely.box(20, -30, 40, 30), shapely.box(-60, 10, -30, 50)]
    heights = np.array([25.0, 15.0])
    rx = np.array([[0.0, 0.0, 1.5], [60.0, 5.0, 1.5], [-45.0, -20.0, 1.5]])
    grid = SkyGrid(2.0, 2.0, 5.0)
    flat = compute_chunk(scene_from_footprints(feet, heights), rx, grid, quantised=True)
    mesh = terrain.terrain_mesh(_dem(lambda e, n: 0.0 * e), FRAME, (-300, -300, 300, 300), 0.0)
    surface = terrain.TerrainSurface(mesh.vertices_m, mesh.triangles)
    base = terrain.footprint_base_m(surface, feet)
    lifted = rx.copy()
    lifted[:, 2] += surface.height_m(rx[:, :2])
    on = compute_chunk(scene_from_footprints(feet, heights + base, base_m=base,
                                             terrain=(mesh.vertices_m, mesh.triangles)),
                       lifted, grid, quantised=True)
    assert np.array_equal(flat[0], on[0])
    assert np.abs(flat[1].astype(int) - on[1].astype(int)).max() <= 1


def test_srtm_tile_reads_known_heights_and_counts_voids():
    dem = terrain.read_dem(shared_file("dem/N42E001.hgt.zip"))
    assert dem.heights_m.shape == (1201, 1201)
    assert dem.voids_filled == 7652  # the data README's count
    i, j = round((43 - 42.5063) * 1200), round((1.5218 - 1) * 1200)
    assert dem.heights_m[i, j] == 1024.0  # Andorra la Vella's cell (data README)
    # Coma Pedrosa, 2,942 m by survey (42.5917 N, 1.4444 E): 3" posts smooth the summit a little
    i, j = round((43 - 42.5917) * 1200), round((1.4444 - 1) * 1200)
    assert 2942 - 60 <= dem.heights_m[i - 3:i + 4, j - 3:j + 4].max() <= 2942 + 20
    assert dem.lat_deg[0] == 43.0 and dem.lon_deg[-1] == 2.0


def test_void_filling_takes_the_neighbours_mean():
    h = np.array([[10.0, 20.0, 30.0], [40.0, -32768, 60.0], [70.0, 80.0, 90.0]])
    filled, n = terrain.fill_voids(h, h == terrain.SRTM_VOID)
    assert n == 1 and filled[1, 1] == pytest.approx(np.mean([10, 20, 30, 40, 60, 70, 80, 90]))
    h = np.full((5, 5), -32768.0)
    h[0, 0] = 7.0
    filled, n = terrain.fill_voids(h, h == terrain.SRTM_VOID)
    assert n == 24 and np.all(filled == 7.0)


def test_geotiff_reader_and_its_errors(tmp_path):
    import rasterio  # a declared dependency: a failure, never a skip, where it is missing
    from rasterio.transform import from_origin

    data = np.arange(12, dtype=np.float32).reshape(3, 4) * 10
    data[1, 2] = -9999
    path = tmp_path / "dem.tif"
    with rasterio.open(path, "w", driver="GTiff", height=3, width=4, count=1, dtype="float32",
                       crs="EPSG:4326", transform=from_origin(1.0, 43.0, 0.25, 0.5),
                       nodata=-9999) as dst:
        dst.write(data, 1)
    dem = terrain.read_dem(path)
    assert dem.voids_filled == 1
    assert dem.lat_deg == pytest.approx([42.75, 42.25, 41.75])
    assert dem.lon_deg == pytest.approx([1.125, 1.375, 1.625, 1.875])
    assert dem.heights_m[0, 0] == 0 and dem.heights_m[2, 3] == 110
    assert dem.height_at(42.5, 1.25) == pytest.approx(np.mean([0, 10, 40, 50]))
    utm = tmp_path / "utm.tif"
    with rasterio.open(utm, "w", driver="GTiff", height=3, width=4, count=1, dtype="float32",
                       crs="EPSG:32631", transform=from_origin(4e5, 4.7e6, 30, 30)) as dst:
        dst.write(data, 1)
    with pytest.raises(terrain.TerrainError, match="utm.tif.*not geographic"):
        terrain.read_dem(utm)
    (tmp_path / "dem.asc").write_text("ncols 1")
    with pytest.raises(terrain.TerrainError, match="dem.asc: unknown DEM format"):
        terrain.read_dem(tmp_path / "dem.asc")
    bad = tmp_path / "N42E001.hgt"
    bad.write_bytes(b"\0" * 100)
    with pytest.raises(terrain.TerrainError, match="N42E001.hgt: 100 bytes"):
        terrain.read_dem(bad)


def test_dem_that_misses_the_area_is_named():
    dem = _dem(lambda e, n: 0.0 * e, half_deg=0.01)
    with pytest.raises(terrain.TerrainError, match="synthetic.*does not cover the area"):
        terrain.terrain_mesh(dem, FRAME, (-5000, -5000, 5000, 5000))
