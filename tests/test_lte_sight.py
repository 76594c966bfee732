"""Edges in sight by aimed rays (stages.lte.sight) against what boxes show analytically: from
outside a convex solid, an edge is in sight exactly when one of its two faces fronts the
viewpoint, and a solid that fills the view behind it hides everything behind."""

import numpy as np
import pytest
import shapely

from stages.lte import (
    ChannelSettings,
    SceneGeometry,
    lit_from,
    seen_from,
    triangles_lit_from,
    walls_facing,
    walls_seen_from_points,
    wedges_in_sight,
)
from stages.scene import GROUND, scene_from_footprints
from tests.conftest import grid_mesh


def _city(boxes, heights):
    scene = scene_from_footprints(boxes, heights)
    return scene, SceneGeometry(scene, ChannelSettings(wall_edge_view_rays=0, mirror_grid=0))


def _fronting(wedges, point, among=None):
    """Wedges with a face whose outward normal points to ``point`` (of ``among``)."""
    faces = np.stack([wedges.n0, wedges.nn], 1)  # [E, 2, 3]
    front = ((faces * (point - wedges.a_m)[:, None, :]).sum(2) > 1e-9).any(1)
    if among is not None:
        front &= among
    return set(np.flatnonzero(front).tolist())


@pytest.mark.parametrize(("viewpoint", "n_expected"), [([-30.0, -40.0, 1.5], 5),
                                                       ([10.0, -40.0, 1.5], 3),
                                                       ([10.0, -0.5, 1.5], 3),
                                                       ([50.0, 50.0, 30.0], 7)])
def test_an_edge_of_a_box_is_in_sight_where_one_of_its_faces_fronts_the_viewpoint(
        viewpoint, n_expected):
    """A 20 × 10 × 15 m block. Off its corner at street level two walls front the viewpoint:
    three vertical edges and their two roof edges. Straight ahead, one wall: its two corners
    and its roof edge, from 40 m as from half a metre. Above the roof, off the far corner: the
    roof's four edges and the three vertical edges of the two fronting walls."""
    scene, geometry = _city([shapely.box(0, 0, 20, 10)], [15.0])
    point = np.array([viewpoint])
    offsets, ids = wedges_in_sight(scene, geometry.wedges, point, None)
    expect = _fronting(geometry.wedges, point[0])
    assert len(expect) == n_expected
    assert set(ids.tolist()) == expect
    np.testing.assert_array_equal(offsets, [0, n_expected])


def test_a_block_in_front_hides_the_edges_behind_it_and_the_radius_bounds_the_search():
    """A viewpoint south of a 100 m wide, 40 m high slab sees only the slab's south side: a
    15 m block behind it is hidden whole. Beside the slab, the block's fronting edges are in
    sight, and a search radius keeps exactly the edges in sight whose midpoint lies within it
    in plan (none of the block's at 50 m)."""
    boxes = [shapely.box(-50, 0, 50, 5), shapely.box(0, 20, 20, 30)]
    scene, geometry = _city(boxes, [40.0, 15.0])
    w = geometry.wedges
    block = w.a_m[:, 1] >= 20.0 - 1e-9  # the edges of the block behind
    behind = np.array([[10.0, -10.0, 1.5]])
    ids = wedges_in_sight(scene, w, behind, None)[1]
    assert not block[ids].any()
    assert set(ids.tolist()) == _fronting(w, behind[0], ~block)
    beside = np.array([[80.0, 25.0, 1.5]])
    ids = wedges_in_sight(scene, w, beside, None)[1]
    assert set(np.flatnonzero(block).tolist()) & set(ids.tolist()) \
        == _fronting(w, beside[0], block) != set()
    assert not block[wedges_in_sight(scene, w, beside, 50.0)[1]].any()  # block ≥ 60 m away
    plan_m = np.hypot(*(0.5 * (w.a_m + w.b_m)[:, :2] - beside[0, :2]).T)
    for radius_m in (50.0, 70.0, 200.0):
        assert set(wedges_in_sight(scene, w, beside, radius_m)[1].tolist()) \
            == {i for i in ids.tolist() if plan_m[i] <= radius_m}


def test_a_sliver_of_wall_between_two_fan_rays_is_seen_beside_its_edge():
    """A block with one corner cut by a 0.3 m chamfer facing a receiver 40 m away: the
    chamfer spans 0.43° of azimuth, less than the 4° between the rays of a 90-ray fan and
    between two of them, so the fan misses it; its two edges with the block's walls are in
    sight and it fronts the receiver, so :func:`walls_facing` finds it, and the channel's seen
    walls (:func:`seen_from`) hold it."""
    c = 0.3 / np.sqrt(2)
    block = shapely.Polygon([(0, 0), (20 - c, 0), (20, c), (20, 10), (0, 10)])
    scene, geometry = _city([block], [15.0])
    quads = geometry.quads
    chamfer = int(np.flatnonzero(np.isclose(np.linalg.norm(quads.q - quads.p, axis=1),
                                            0.3))[0])
    rx = np.array([[20.0 + 40 / np.sqrt(2), -40 / np.sqrt(2), 1.5]])
    end_az = np.degrees(np.arctan2(*(np.array([quads.p[chamfer], quads.q[chamfer]])
                                     - rx[0, :2]).T[::-1]))
    az = np.mod(90.0 - end_az, 360.0)  # compass azimuths of the chamfer's two ends
    fan_az = (np.arange(90) + 0.5) * 4.0
    assert not ((fan_az > az.min()) & (fan_az < az.max())).any() and np.ptp(az) < 0.5
    fan = walls_seen_from_points(scene, quads, rx, n_azimuths=90)[1]
    assert chamfer not in fan
    in_sight = wedges_in_sight(scene, geometry.wedges, rx)
    facing = walls_facing(quads, geometry.wedges, rx, in_sight)[1]
    assert chamfer in facing
    assert set(facing.tolist()) == {i for i in range(len(quads))
                                    if quads.n[i] @ rx[0, :2] > quads.offset[i]}
    assert chamfer in seen_from(scene, geometry, rx)[0][1]


def test_an_edge_in_sight_only_over_a_strip_at_its_end_is_found_by_its_end_point(monkeypatch):
    """A 15 m block's corner seen from a mast 30 m up, over a 22.4 m wall halfway: by similar
    triangles only the corner's top 0.2 m clears the wall (brute force: every centimetre of
    the edge tested), above every piece centre of the edge; the aim point just inside its top
    end finds it, and without end points it is missed."""
    import stages.lte.sight as sight
    from stages.lte.walls import legs_clear

    scene, geometry = _city([shapely.box(0, 0, 20, 10), shapely.box(-20, -31, 60, -30)],
                            [15.0, 22.4])
    w = geometry.wedges
    corner = int(np.flatnonzero(np.all(np.abs(w.a_m[:, :2] - [20.0, 0.0]) < 1e-9, axis=1)
                                & (np.abs(w.e[:, 2]) > 0.99))[0])
    mast = np.array([20.0, -60.0, 30.0])
    z = np.arange(0.005, 15.0, 0.01)
    points = np.column_stack([np.full_like(z, 20.0), np.zeros_like(z), z]) \
        + 0.02 * w.bisector(np.full(len(z), corner))
    clear = legs_clear(scene, [np.tile(mast, (len(z), 1))], [points])
    assert 14.75 < z[clear].min() < 14.85 and z[clear].max() > 14.99  # the top 0.2 m
    assert corner in wedges_in_sight(scene, w, mast[None], None)[1]
    monkeypatch.setattr(sight, "EDGE_SIGHT_END_M", 0.0)
    assert corner not in wedges_in_sight(scene, w, mast[None], None)[1]


def test_a_transmitter_lights_the_edges_in_its_sight_however_few_its_rays():
    """With 20 rays over its sphere a transmitter hits no face of a block 300 m away (the
    ground only), so it lights no wall of it; yet :func:`lit_from` lights every edge of it
    that a face turns to the transmitter: the roof's four and the west wall's two corners."""
    scene, geometry = _city([shapely.box(300, 0, 310, 10)], [12.0])
    tx = np.array([0.0, 5.0, 30.0])
    assert (scene.kind[triangles_lit_from(scene, tx, 20)] == GROUND).all()
    walls, wedges = lit_from(scene, geometry, tx, 20)
    assert len(walls) == 0
    expect = _fronting(geometry.wedges, tx)
    assert len(expect) == 6
    assert set(wedges.tolist()) == expect
    off = SceneGeometry(scene, ChannelSettings(wall_edge_view_rays=0, mirror_grid=0,
                                              edge_sight_radius_m=0.0))
    assert len(lit_from(scene, off, tx, 20)[1]) == 0  # no aimed rays: nothing lit
    rx = np.array([[250.0, 5.0, 1.5]])
    assert len(seen_from(scene, geometry, rx)[1][1]) > 0
    assert len(seen_from(scene, off, rx)[1][1]) == 0


def _valley(x, y):
    """A terrain for the sight filter: a slope along x and a valley along the middle street."""
    return 100.0 + 0.04 * x + 0.0015 * (y - 32.0) ** 2


@pytest.mark.parametrize("terrain", [False, True], ids=["flat", "valley"])
def test_the_sight_filter_drops_only_diffracted_candidates_that_are_blocked(terrain):
    """D, GD and DG with the lit edges near a receiver tried only when in its sight, against
    all lit edges tried: every candidate the filter drops has a leg that the occlusion test
    (the one that validates every path) finds blocked, and some are dropped — on a street
    grid where most lit roof edges are hidden from most receivers, on flat ground and on a
    sloping valley (the filter's argument is 2.5-D: solid under every roof, on any terrain)."""
    from stages.lte.diffraction import diffraction_paths
    from stages.lte.solver import validation_points
    from stages.lte.walls import legs_clear

    xs = ((0, 25), (32, 55), (62, 90), (97, 120))
    boxes = [shapely.box(x0, y0, x1, y0 + 20) for y0 in (0, 36, 72) for x0, x1 in xs]
    heights = np.array([18.0, 31.0, 12.0, 24.0, 15.0, 40.0, 22.0, 9.0, 27.0, 14.0, 33.0, 20.0])
    ground_z = _valley if terrain else (lambda x, y: 0.0 * x)
    rng = np.random.default_rng(3)
    rx = np.column_stack([rng.uniform(0, 120, 20), rng.choice([28.0, 64.0], 20),
                          np.zeros(20)])
    rx[:, 2] = ground_z(rx[:, 0], rx[:, 1]) + 1.5
    tx = np.array([58.5, 28.0, ground_z(58.5, 28.0) + 45.0])
    if terrain:
        grid = np.linspace(-500.0, 620.0, 57)
        foot = [np.array(b.exterior.coords) for b in boxes]
        base = np.array([ground_z(f[:, 0], f[:, 1]).min() - 0.5 for f in foot])
        scene = scene_from_footprints(boxes, base + 0.5 + heights, base_m=base,
                                      terrain=grid_mesh(grid, grid, ground_z))
        geometry = SceneGeometry(scene, ChannelSettings(wall_edge_view_rays=0, mirror_grid=0))
        assert not geometry.ground.is_flat
    else:
        scene, geometry = _city(boxes, heights)
    seen, in_sight = seen_from(scene, geometry, rx)
    lit, lit_wedges = lit_from(scene, geometry, tx, 200_000)
    ground = geometry.ground.plane_under(rx[:, :2])
    args = (tx, rx, geometry.wedges, seen, True, ground, geometry.planes, lit, geometry.near,
            lit_wedges, None, in_sight)

    def paths(radius_m):
        groups = diffraction_paths(*args, radius_m)
        return {(g.label[0], int(k), int(w)): g.subset(np.array([m]))
                for g in groups if len(g) and g.label[0] in ("D", "GD", "DG")
                for m, (k, w) in enumerate(zip(g.node, g.wedge.max(1), strict=True))}

    every, kept = paths(0.0), paths(300.0)
    assert set(kept) <= set(every)
    dropped = [every[key] for key in set(every) - set(kept)]
    assert len(dropped) > 0
    for path in dropped:
        pts = validation_points(path, geometry.wedges)
        assert not legs_clear(scene, list(pts[:, :-1].transpose(1, 0, 2)),
                              list(pts[:, 1:].transpose(1, 0, 2)))[0]


def test_the_middle_first_search_finds_every_edge_some_aim_point_shows():
    """An edge is in sight when a segment to any of its aim points is clear: testing each
    pair's middle point first, the others only where it is hidden, finds the same edges as
    testing every point (a random block of 16 buildings, 25 viewpoints in its streets)."""
    from scipy.spatial import cKDTree

    from stages.lte.sight import EDGE_SIGHT_END_M
    from stages.lte.walls import legs_clear

    rng = np.random.default_rng(5)
    boxes = [shapely.box(x, y, x + rng.uniform(10, 25), y + rng.uniform(10, 25))
             for x in range(-120, 120, 60) for y in range(-120, 120, 60)]
    scene, geometry = _city(boxes, list(rng.uniform(8, 40, len(boxes))))
    w = geometry.wedges
    points = np.column_stack([rng.uniform(-130, 130, 25), rng.choice([-95, -35, 25, 85], 25),
                              np.full(25, 1.5)])
    offsets, ids = wedges_in_sight(scene, w, points, 150.0, 4.0)
    aim, first = w.aim_points(4.0, EDGE_SIGHT_END_M)
    want = set()
    near = cKDTree(points[:, :2]).query_ball_point(w.plan_mid_m, 150.0)
    for e, rows in enumerate(near):
        for r in rows:
            rel = points[r] - w.a_m[e]
            if rel @ w.n0[e] <= 0 and rel @ w.nn[e] <= 0:
                continue
            targets = np.arange(first[e], first[e + 1])
            if legs_clear(scene, [points], [aim], np.full(len(targets), r), targets).any():
                want.add((r, e))
    got = {(r, int(e)) for r in range(len(points)) for e in ids[offsets[r]:offsets[r + 1]]}
    assert got == want and len(want) > 50
