import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import shapely
import shapely.affinity

from stages.atlas import SkyGrid, compute
from stages.frames import F_L1_HZ
from stages.materials import relative_permittivity
from stages.scene import scene_from_footprints
from tests.conftest import ROOT

RX_M = 1.5


def _grid_mesh(atlas):
    return np.meshgrid(atlas.el_deg, atlas.az_deg, indexing="ij")


def _boundary_el(los_column: np.ndarray, el_deg: np.ndarray) -> float:
    """Lowest elevation from which the column is LOS all the way up."""
    blocked = np.flatnonzero(~los_column)
    return el_deg[blocked.max() + 1] if len(blocked) else el_deg[0]


def _off(az_deg, centre_deg):
    """Signed azimuth difference in (−180, 180]."""
    return (np.asarray(az_deg) - centre_deg + 180.0) % 360.0 - 180.0


@pytest.mark.parametrize("turn_deg", [0.0, 90.0, 225.0])
def test_single_wall_los_and_excess(turn_deg):
    """A wall d east of the node, its scene turned counter-clockwise by turn_deg about the node
    (so every azimuth turns by −turn_deg): the LOS boundary and the image-method excess."""
    d, h, half_len = 20.0, 30.0, 300.0  # wall face at x = d, rising h above the antenna
    foot = shapely.affinity.rotate(shapely.box(d, -half_len, d + 1, half_len), turn_deg,
                                   origin=(0, 0))
    scene = scene_from_footprints([foot], [h + RX_M])
    atlas = compute(scene, np.array([[0.0, 0.0, RX_M]]))
    el, az = _grid_mesh(atlas)
    step = atlas.grid.el_step_deg
    facing = 90.0 - turn_deg  # azimuth of the wall seen from the node
    for i_az in np.flatnonzero(np.abs(_off(atlas.az_deg, facing)) < 40):
        daz = np.radians(_off(atlas.az_deg[i_az], facing))
        expect = np.degrees(np.arctan(h * np.cos(daz) / d))  # distance to the wall d / cos Δaz
        got = _boundary_el(atlas.los[0, :, i_az], atlas.el_deg)
        assert abs(got - expect) <= step, (atlas.az_deg[i_az], got, expect)
    # excess 2 d cos el cos Δaz, Δaz from the wall's outward normal (facing + 180°)
    daz = np.radians(_off(az, facing + 180.0))
    expect = 2 * d * np.cos(np.radians(el)) * np.cos(daz)
    # the specular point: height above the antenna d tan el / cos Δaz, along-wall d tan Δaz
    with np.errstate(divide="ignore", invalid="ignore"):
        z = d * np.tan(np.radians(el)) / np.cos(daz)
        y = np.abs(d * np.tan(daz))
    on_wall = (np.cos(daz) > 0) & (z < h - 0.5) & (y < half_len - 1)
    off_wall = (np.cos(daz) <= 0) | (z > h + 0.5) | (y > half_len + 1)
    got = atlas.nlos_excess_m[0]
    assert np.all(np.isfinite(got[on_wall])) and np.all(np.isnan(got[off_wall]))
    np.testing.assert_allclose(got[on_wall], expect[on_wall], atol=0.1)
    assert np.all(atlas.reflection_loss_db[0][on_wall] > 0)
    # co/cross-polar losses at incidence cos θ = u·n = cos el cos Δaz, against the Snell-law
    # Fresnel forms of a circular wave (co = (r_s + r_p)/2, cross = (r_s − r_p)/2)
    n = np.sqrt(relative_permittivity(F_L1_HZ))
    cos_i = np.cos(np.radians(el)) * np.cos(daz)
    cos_t = np.sqrt(1 - (1 - cos_i**2) / n**2)
    r_s = (cos_i - n * cos_t) / (cos_i + n * cos_t)
    r_p = (n * cos_i - cos_t) / (n * cos_i + cos_t)
    for stored, amp in ((atlas.co_loss_db[0], (r_s + r_p) / 2),
                        (atlas.cross_loss_db[0], (r_s - r_p) / 2)):
        expect_db = -20 * np.log10(np.abs(amp))
        sel = on_wall & (expect_db < 40)
        np.testing.assert_allclose(stored[sel], expect_db[sel], atol=0.02)


@pytest.mark.parametrize("offset", [0.0, 3.0])
def test_street_canyon(offset):
    w, h = 20.0, 18.0  # street width and wall height above the antenna
    walls = [shapely.box(-w / 2 - 10, -500, -w / 2, 500), shapely.box(w / 2, -500, w / 2 + 10, 500)]
    scene = scene_from_footprints(walls, [h + RX_M] * 2)
    atlas = compute(scene, np.array([[offset, 0.0, RX_M]]))
    step = atlas.grid.el_step_deg
    east = np.argmin(np.abs(atlas.az_deg - 90.5))
    west = np.argmin(np.abs(atlas.az_deg - 270.5))
    for i_az, dist in ((east, w / 2 - offset), (west, w / 2 + offset)):
        expect = np.degrees(np.arctan(h / dist))
        assert abs(_boundary_el(atlas.los[0, :, i_az], atlas.el_deg) - expect) <= step
    # along the street the sky is open down to the mask
    north = np.argmin(np.abs(atlas.az_deg - 0.5))
    assert atlas.los[0, :, north].all()


def test_courtyard_sees_no_outside_walls():
    yard = shapely.Polygon(shapely.box(-40, -40, 40, 40).exterior.coords,
                           [shapely.box(-15, -15, 15, 15).exterior.coords])
    # outside buildings no taller than the yard's walls: hidden from the yard floor
    outside = [shapely.box(60, -40, 80, 40), shapely.box(-40, 60, 40, 70)]
    node = np.array([[3.0, -2.0, RX_M]])
    alone = compute(scene_from_footprints([yard], [20.0]), node)
    crowded = compute(scene_from_footprints([yard, *outside], [20.0, 20.0, 15.0]), node)
    np.testing.assert_array_equal(alone.los, crowded.los)
    np.testing.assert_array_equal(alone.nlos_excess_m, crowded.nlos_excess_m)
    assert np.isfinite(alone.nlos_excess_m).any()  # the inner walls do reflect
    # excess 2 d cos el cos Δaz: largest off the farthest inner wall (x = −15, d = 18 m) at the
    # lowest elevation whose sky leg still clears the opposite 20 m wall 30 m further east,
    # tan el ≥ (20 − 1.5) / (18 + 30): el ≥ 21.1°, the 21.5° cell; Δaz 0.5° (cell centre)
    el_min = np.degrees(np.arctan((20 - RX_M) / (18 + 30)))
    el_cell = np.floor(el_min - 0.5) + 1.5
    expect = 2 * 18 * np.cos(np.radians(el_cell)) * np.cos(np.radians(0.5))
    assert np.nanmax(alone.nlos_excess_m) == pytest.approx(expect, abs=0.01)


def test_empty_scene_is_all_sky():
    atlas = compute(scene_from_footprints([], []), np.array([[0.0, 0.0, RX_M], [50, 50, RX_M]]))
    assert atlas.los.all() and np.isnan(atlas.nlos_excess_m).all()
    assert atlas.los.shape == (2, 85, 360)


def test_lookup_nearest_cell():
    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [31.5])
    atlas = compute(scene, np.array([[0.0, 0.0, RX_M], [0.0, 50.0, RX_M]]))
    rng = np.random.default_rng(3)
    az, el = rng.uniform(0, 360, (2, 50)), rng.uniform(5, 90, (2, 50))
    los, exc = atlas.lookup(np.array([[0], [1]]), az, el)
    i_el = np.minimum(((el - 5) // 1).astype(int), 84)
    i_az = (az // 1).astype(int)
    np.testing.assert_array_equal(los, atlas.los[np.array([[0], [1]]), i_el, i_az])
    np.testing.assert_array_equal(exc, atlas.nlos_excess_m[np.array([[0], [1]]), i_el, i_az])
    los, exc = atlas.lookup(0, np.array([10.0]), np.array([2.0]))  # below the mask
    assert not los[0] and np.isnan(exc[0])


def test_grid_definition():
    g = SkyGrid(2.0, 3.0, 10.0)
    assert g.shape == (27, 180) and g.el_deg[0] == 11.5 and g.el_deg[-1] == 89.5


def _skyline_los(city, node_xy: np.ndarray, grid: SkyGrid, reach_m: float = 2000.0):
    """2.5D reference: LOS at (az, el) iff el is above every building top along that azimuth."""
    polys = list(city.buildings.geometry)
    tops = city.buildings["height_m"].to_numpy() - RX_M
    tree = shapely.STRtree(polys)
    az = np.radians(grid.az_deg)
    out = []
    for x, y in node_xy:
        ends = np.column_stack([x + reach_m * np.sin(az), y + reach_m * np.cos(az)])
        rays = shapely.linestrings([[[x, y], [ex, ey]] for ex, ey in ends])
        ray_i, poly_j = tree.query(rays, predicate="intersects")
        dist = shapely.distance(shapely.Point(x, y),
                                shapely.intersection(rays[ray_i], np.array(polys)[poly_j]))
        el = np.degrees(np.arctan2(tops[poly_j], np.maximum(dist, 1e-3)))
        sky = np.full(len(az), -90.0)
        np.maximum.at(sky, ray_i, el)
        out.append(grid.el_deg[:, None] > sky[None, :])
    return np.array(out)


def test_helsinki_los_agrees_with_2p5d_skyline(helsinki_city, helsinki_scene, helsinki_nodes):
    nodes = helsinki_nodes.nodes.query("not in_building").iloc[::16]
    enu = nodes[["e_m", "n_m", "up_m"]].to_numpy()
    atlas = compute(helsinki_scene, enu)
    ref = _skyline_los(helsinki_city, enu[:, :2], atlas.grid)
    agree = (atlas.los == ref).mean()
    print(f"Helsinki LOS vs 2.5D skyline: {agree:.4%} of {ref.size:,} cells, {len(enu)} nodes")
    assert agree >= 0.99


def _atlas_cli(cache, *extra):
    return [sys.executable, "-m", "pipeline", "run", "atlas", "--scenario",
            str(ROOT / "data/scenarios/helsinki.toml"), "--cache", str(cache),
            "--set", "atlas.az_step_deg=2", "--set", "atlas.el_step_deg=2",
            "--set", "atlas.chunk_nodes=8", *extra]


def test_killed_build_resumes_bit_for_bit(tmp_path):
    whole = subprocess.run(_atlas_cli(tmp_path / "a"), cwd=ROOT, capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr
    proc = subprocess.Popen(_atlas_cli(tmp_path / "b"), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 300
    done = []
    while time.time() < deadline and proc.poll() is None:
        done = list((tmp_path / "b/atlas").glob(".partial-*/atlas.done/*"))
        if len(done) >= 20:
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 20 <= len(done) < 201, "the build was not interrupted part-way"
    resumed = subprocess.run(_atlas_cli(tmp_path / "b"), cwd=ROOT, capture_output=True,
                             text=True)
    assert resumed.returncode == 0, resumed.stderr
    reused = int(resumed.stdout.split(" resumed")[0].rsplit(", ", 1)[1].split()[0])
    assert reused >= 20
    ma = json.loads(next((tmp_path / "a/atlas").glob("*/manifest.json")).read_text())
    mb = json.loads(next((tmp_path / "b/atlas").glob("*/manifest.json")).read_text())
    assert ma["key"] == mb["key"] and ma["files"] == mb["files"]
    assert mb["summary"]["rays"] == ma["summary"]["rays"]  # every chunk counted, resumed too


def quantise(values, step, none, dtype):
    """Reference encoder of the stored atlas: round to the step, NaN or beyond range → none."""
    q = np.round(np.asarray(values, dtype=float) / step)
    ok = np.isfinite(q) & (q >= 0) & (q < int(none))
    return np.where(ok, q, int(none)).astype(dtype)


def test_storage_encoding_roundtrip():
    from stages.atlas import (
        EXCESS_NONE,
        EXCESS_STEP_M,
        LOSS_NONE,
        LOSS_STEP_DB,
        POLAR_LOSS_STEP_DB,
        QuantisedView,
    )

    values = np.array([0.0, 0.004, 12.3456, 655.33, 700.0, np.nan], dtype=np.float32)
    q = quantise(values, EXCESS_STEP_M, EXCESS_NONE, np.uint16)
    view = QuantisedView(q, EXCESS_STEP_M, EXCESS_NONE)
    back = view[:]
    np.testing.assert_allclose(back[:4], values[:4], atol=0.005 + 1e-6)
    assert np.isnan(back[4]) and np.isnan(back[5])  # beyond 655.34 m and none: no reflection
    np.testing.assert_array_equal(view.get_coordinate_selection(np.array([2, 5])), back[[2, 5]])
    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [31.5])
    from stages.atlas import compute_chunk

    floats = compute_chunk(scene, np.array([[0.0, 0.0, RX_M]]), SkyGrid())
    stored = compute_chunk(scene, np.array([[0.0, 0.0, RX_M]]), SkyGrid(), quantised=True)
    decoded = QuantisedView(stored[1], EXCESS_STEP_M, EXCESS_NONE)[:]
    np.testing.assert_array_equal(np.isnan(decoded), np.isnan(floats[1]))
    np.testing.assert_allclose(decoded, floats[1], atol=0.005 + 1e-5)
    # losses: total in 0.05 dB, co/cross in 0.2 dB steps, saturating at 254 steps
    for j, step in enumerate((LOSS_STEP_DB, POLAR_LOSS_STEP_DB, POLAR_LOSS_STEP_DB)):
        back = QuantisedView(stored[2][j], step, LOSS_NONE)[:]
        np.testing.assert_array_equal(np.isnan(back), np.isnan(floats[2][j]))
        np.testing.assert_allclose(back, np.minimum(floats[2][j], 254 * step),
                                   atol=step / 2 + 1e-4)


def _shifted_atlas(city, nodes, shift):
    b = city.buildings
    feet = [shapely.affinity.translate(g, *shift[:2]) for g in b.geometry]
    scene = scene_from_footprints(feet, b["height_m"].to_numpy() + shift[2],
                                  base_m=b["base_m"].to_numpy() + shift[2])
    return compute(scene, nodes.enu_m[::16] + shift)


def test_atlas_does_not_depend_on_where_the_coordinates_sit(helsinki_city, helsinki_nodes,
                                                             monkeypatch):
    """The demo's buildings and 101 nodes at the origin and 58 km away: the same LOS cells and
    reflections (excess and loss to 0.1 mm / 1e-4 dB, far below their
    storage steps), because ray casting runs in the scene's local frame."""
    from stages import scene as scene_mod

    near = _shifted_atlas(helsinki_city, helsinki_nodes, np.zeros(3))
    shift = np.array([50000.0, -30000.0, 0.0])
    far = _shifted_atlas(helsinki_city, helsinki_nodes, shift)
    assert np.array_equal(near.los, far.los)
    present = np.isfinite(near.nlos_excess_m)
    assert present.sum() > 10000 and np.array_equal(present, np.isfinite(far.nlos_excess_m))
    assert np.abs(near.nlos_excess_m - far.nlos_excess_m)[present].max() < 1e-4
    assert np.abs(near.reflection_loss_db - far.reflection_loss_db)[present].max() < 1e-4
    monkeypatch.setattr(scene_mod, "ORIGIN_STEP_M", 1e9)  # no local origin: float32 at 58 km
    raw = _shifted_atlas(helsinki_city, helsinki_nodes, shift)
    assert not (np.array_equal(near.los, raw.los)
                and np.array_equal(present, np.isfinite(raw.nlos_excess_m)))


def test_sky_cells_at_the_grid_edges():
    g = SkyGrid()  # 1° × 1° above 5°: 85 × 360 cells
    az = np.array([0.0, 359.99, 360.0, -0.5, 10.0, 10.0, np.nan, 30.0, 123.4])
    el = np.array([5.0, 89.99, 90.0, 45.2, 4.99, 90.01, 30.0, np.nan, 6.7])
    i_el, i_az, inside = g.cell_of(az, el)
    np.testing.assert_array_equal(inside, [1, 1, 1, 1, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(i_el[inside], [0, 84, 84, 40, 1])
    np.testing.assert_array_equal(i_az[inside], [0, 359, 0, 359, 123])
    coarse = SkyGrid(2.0, 0.5, 10.0)
    i_el, i_az, inside = coarse.cell_of(np.array([3.9, 359.0]), np.array([10.7, 89.9]))
    assert inside.all() and i_az.tolist() == [1, 179] and i_el.tolist() == [1, 159]


def test_compute_of_no_nodes_and_of_chunks():
    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [31.5])
    empty = compute(scene, np.zeros((0, 3)))
    assert empty.los.shape == empty.nlos_excess_m.shape == (0, 85, 360)
    assert empty.los.dtype == bool and empty.nlos_excess_m.dtype == np.float32
    for arr in (empty.reflection_loss_db, empty.co_loss_db, empty.cross_loss_db):
        assert arr.shape == (0, 85, 360) and arr.dtype == np.float32
    nodes = np.array([[0.0, 0.0, RX_M], [5.0, 40.0, RX_M], [-30.0, -10.0, RX_M]])
    whole, split = compute(scene, nodes), compute(scene, nodes, chunk_nodes=1)
    for name in ("los", "nlos_excess_m", "reflection_loss_db", "co_loss_db", "cross_loss_db"):
        np.testing.assert_array_equal(getattr(split, name), getattr(whole, name))
    masked = compute(scene, nodes[:1], el_mask_deg=10.0)
    assert masked.grid.el_mask_deg == 10.0 and masked.los.shape == (1, 80, 360)


def test_blocking_share_of_a_long_wall_by_its_cells():
    """A 30 m wall 10 m east of the node, 2 km long: a cell is blocked by a building iff its
    centre direction meets x = 10 m below the top within the wall's length (exact geometry;
    cells whose centre grazes the top or the ends may differ)."""
    from stages.atlas import blocking_shares

    scene = scene_from_footprints([shapely.box(10, -1000, 11, 1000)], [30.0])
    g = SkyGrid()
    el, az = np.meshgrid(np.radians(g.el_deg), np.radians(g.az_deg), indexing="ij")
    east = np.cos(el) * np.sin(az)
    t = np.where(east > 0, 10.0 / np.where(east > 0, east, 1.0), np.inf)
    z = RX_M + t * np.sin(el)
    y = t * np.cos(el) * np.cos(az)
    blocked = (east > 0) & (z < 30.0) & (np.abs(y) < 1000.0)
    nodes = np.array([[0.0, 0.0, RX_M], [0.0, 0.0, RX_M]])
    for chunk in (1, 64):
        share = blocking_shares(scene, nodes, g, chunk_nodes=chunk)
        np.testing.assert_allclose(share["blocked_by_buildings_fraction"], blocked.mean(),
                                   atol=20 / blocked.size)
        assert (share["blocked_by_terrain_fraction"] == 0).all()
        assert (share["blocked_by_structure_fraction"] == 0).all()
        kinds = ("terrain", "structure", "buildings")
        assert set(share) == {f"{w}_by_{k}_fraction" for w in ("blocked", "reflected_only")
                              for k in kinds}
        assert all((share[f"reflected_only_by_{k}_fraction"] == 0).all() for k in kinds)
    # cells a reflection reaches move from blocked to reflected-only, by what blocks them
    split = blocking_shares(scene, nodes, g, np.broadcast_to(blocked, (2, *blocked.shape)))
    np.testing.assert_allclose(split["reflected_only_by_buildings_fraction"],
                               share["blocked_by_buildings_fraction"], atol=1e-12)
    assert (split["blocked_by_buildings_fraction"] <= 20 / blocked.size).all()


def test_quantised_view_as_an_array():
    from stages.atlas import EXCESS_NONE, EXCESS_STEP_M, QuantisedView

    q = quantise(np.array([[1.0, np.nan], [2.5, 0.0]], np.float32), EXCESS_STEP_M, EXCESS_NONE,
                 np.uint16)
    view = QuantisedView(q, EXCESS_STEP_M, EXCESS_NONE)
    a, b = np.asarray(view), np.asarray(view, dtype=np.float64)
    assert a.dtype == np.float32 and b.dtype == np.float64 and view[:].dtype == np.float32
    np.testing.assert_allclose(b, [[1.0, np.nan], [2.5, 0.0]], atol=EXCESS_STEP_M)
    np.testing.assert_array_equal(np.isnan(a), [[False, True], [False, False]])


def test_wall_planes_of_a_box_and_a_slanted_wall():
    """Outward normals and azimuths of a box's four walls; a wall that is not vertical is an
    error (the mirror construction needs n_z = 0)."""
    from stages.atlas import wall_planes
    from stages.scene import WALL, Scene

    scene = scene_from_footprints([shapely.box(10, 20, 14, 26)], [9.0])
    planes = wall_planes(scene)
    walls = scene.kind == WALL
    az = np.round(planes["az_deg"][walls]).astype(int) % 360
    np.testing.assert_array_equal(np.sort(np.unique(az)), [0, 90, 180, 270])
    np.testing.assert_allclose(planes["n_x"][walls], np.sin(np.radians(az)), atol=1e-12)
    np.testing.assert_allclose(planes["n_y"][walls], np.cos(np.radians(az)), atol=1e-12)
    # p·n: the east face x = 14, the north face y = 26, the west face −x = −10, south −20
    offset = {90: 14.0, 0: 26.0, 270: -10.0, 180: -20.0}
    np.testing.assert_allclose(planes["offset_m"][walls] + (scene.origin_m[:2] * np.stack(
        [planes["n_x"], planes["n_y"]], 1)[walls]).sum(1), [offset[a] for a in az], atol=1e-9)
    tilted = scene.normal.copy()
    tilted[np.flatnonzero(walls)[0]] = [0.6, 0.0, 0.8]
    slanted = Scene(scene.vertices_m, scene.triangles, scene.building_id, scene.kind, tilted)
    with pytest.raises(ValueError, match=r"^atlas reflections assume vertical walls \(n_z = 0\)$"):
        wall_planes(slanted)


def _ramp_and_deck():
    """Terrain rising 200 m over x = 100…500 m east of the node, and a raised deck (10–12 m)
    west of it."""
    xs, ys = np.array([-500.0, 100.0, 500.0]), np.array([-500.0, 500.0])
    vx, vy = np.meshgrid(xs, ys, indexing="ij")
    verts = np.column_stack([vx.ravel(), vy.ravel(), np.where(vx.ravel() > 200, 200.0, 0.0)])
    tri = np.array([[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])  # CCW from above
    return scene_from_footprints([shapely.box(-60, -30, -30, 30)], [12.0], base_m=[10.0],
                                 terrain=(verts, tri), structure=[True])


def test_ray_counts_and_first_hits_by_kind():
    """compute_chunk's ray counts: one primary ray per node and cell, one validation and one
    sky leg per reflection candidate; blocked cells by what they first meet equal
    blocking_shares' (its own casting) times the cells."""
    from stages.atlas import blocking_shares, compute_chunk

    scene = _ramp_and_deck()
    nodes = np.array([[0.0, 0.0, RX_M], [-45.0, 0.0, RX_M]])
    g = SkyGrid()
    c = int(np.prod(g.shape))
    los, excess, losses, rays = compute_chunk(scene, nodes, g)
    assert los.dtype == bool and excess.dtype == np.float32 and losses.dtype == np.float32
    _, q_excess, q_losses, _ = compute_chunk(scene, nodes, g, quantised=True)
    assert q_excess.dtype == np.uint16 and q_losses.dtype == np.uint8  # 6 bytes per cell
    assert rays["primary"] == 2 * c
    assert rays["validation"] == rays["sky_leg"] and rays["excess_beyond_range"] == 0
    share = blocking_shares(scene, nodes, g)
    assert share["blocked_by_terrain_fraction"][0] > 0.05  # the ramp, east of node 0
    assert share["blocked_by_structure_fraction"][1] > 0.5  # node 1 stands under the deck
    assert rays["terrain_cells"] == round(share["blocked_by_terrain_fraction"].sum() * c)
    assert rays["structure_cells"] == round(share["blocked_by_structure_fraction"].sum() * c)
    assert share["blocked_by_buildings_fraction"].max() == 0  # no building at all
    assert (~los).sum() == rays["terrain_cells"] + rays["structure_cells"]
    plain = compute_chunk(scene_from_footprints([shapely.box(20, -300, 21, 300)], [31.5]),
                          nodes[:1], g)[3]
    assert "terrain_cells" not in plain and "structure_cells" not in plain
    assert plain["validation"] > 0


def test_zarr_backed_atlas_reads_like_the_arrays():
    """The pipeline's stored atlas (zarr, quantised reflections) looked up at scattered nodes and
    directions gives the in-memory atlas's values (to the storage step)."""
    import zarr

    from stages.atlas import (
        EXCESS_NONE,
        EXCESS_STEP_M,
        LOSS_NONE,
        POLAR_LOSS_STEP_DB,
        Atlas,
        QuantisedView,
    )

    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [31.5])
    nodes = np.array([[0.0, 0.0, RX_M], [0.0, 50.0, RX_M], [5.0, -20.0, RX_M]])
    mem = compute(scene, nodes)
    root = zarr.open_group(zarr.storage.MemoryStore(), mode="w")
    for name, arr in (("los", mem.los),
                      ("excess", quantise(mem.nlos_excess_m, EXCESS_STEP_M, EXCESS_NONE,
                                          np.uint16)),
                      ("co", quantise(mem.co_loss_db, POLAR_LOSS_STEP_DB, LOSS_NONE, np.uint8))):
        root.create_array(name, data=arr, chunks=(1, *arr.shape[1:]))
    stored = Atlas(mem.grid, root["los"], QuantisedView(root["excess"], EXCESS_STEP_M,
                                                        EXCESS_NONE),
                   mem.reflection_loss_db, QuantisedView(root["co"], POLAR_LOSS_STEP_DB,
                                                         LOSS_NONE), mem.cross_loss_db)
    rng = np.random.default_rng(5)
    idx = rng.integers(0, 3, 400)
    az, el = rng.uniform(220, 320, 400), rng.uniform(5, 60, 400)  # reflections: from the west
    (los_a, exc_a), (los_b, exc_b) = mem.lookup(idx, az, el), stored.lookup(idx, az, el)
    np.testing.assert_array_equal(los_a, los_b)
    assert np.isfinite(exc_a).sum() > 50
    np.testing.assert_allclose(exc_b, exc_a, atol=EXCESS_STEP_M / 2 + 1e-4)
    co_a, co_b = mem.polar_losses(idx, az, el)[0], stored.polar_losses(idx, az, el)[0]
    sel = co_a < 50
    np.testing.assert_allclose(co_b[sel], co_a[sel], atol=POLAR_LOSS_STEP_DB / 2 + 1e-4)
    # a chunk's rows read into memory, still encoded, look up as the stored atlas does
    part, later = stored.read_rows(1, 3), idx >= 1
    assert isinstance(part.nlos_excess_m.raw, np.ndarray) and isinstance(part.los, np.ndarray)
    for lookup in ("lookup", "polar_losses"):
        got = getattr(part, lookup)(idx[later] - 1, az[later], el[later])
        want = getattr(stored, lookup)(idx[later], az[later], el[later])
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
