"""The LTE channel over terrain: ground bounces on tilted facets, diffraction over a ridge, base
stations above the ground at their site."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from stages.frames import C_M_S
from stages.lte import SceneGeometry, propagation_paths, rooftop_paths
from stages.scene import scene_from_footprints
from tests.conftest import grid_mesh

F_HZ = 2.1e9


def _facet_plane(xs, ys, z_of, x, y):
    """Brute force: the plane (unit normal, offset) of the grid triangle containing (x, y)."""
    i = np.searchsorted(xs, x) - 1
    j = np.searchsorted(ys, y) - 1
    x0, x1, y0, y1 = xs[i], xs[i + 1], ys[j], ys[j + 1]
    upper = (y - y0) / (y1 - y0) > (x - x0) / (x1 - x0)  # above the cell's diagonal
    corners = ([(x0, y0), (x1, y1), (x0, y1)] if upper else [(x0, y0), (x1, y0), (x1, y1)])
    p = np.array([[cx, cy, z_of(np.array(cx), np.array(cy))] for cx, cy in corners], float)
    n = np.cross(p[1] - p[0], p[2] - p[0])
    n /= np.linalg.norm(n)
    return n, float(n @ p[0])


FAR_HOUSE = [shapely.box(900, 900, 920, 920)]  # one building, far from every link


def _scene(v, tri):
    base = np.array([v[:, 2].max()])
    return scene_from_footprints(FAR_HOUSE, base + 10.0, base_m=base, terrain=(v, tri))


def test_ground_bounce_on_a_tilted_plane_is_the_image_in_that_plane():
    a, b, c = 0.1, -0.05, 400.0
    xs = ys = np.linspace(-1000, 1000, 21)
    v, tri = grid_mesh(xs, ys, lambda x, y: a * x + b * y + c)
    scene = _scene(v, tri)
    z = lambda x, y: a * x + b * y + c  # noqa: E731
    tx = np.array([-200.0, 0.0, z(-200, 0) + 30.0])
    rx = np.array([[150.0, 20.0, z(150, 20) + 1.5]])
    paths = propagation_paths(scene, tx, rx, F_HZ, max_reflections=1, diffraction=False,
                              n_rays=2000)[0]
    n = np.array([-a, -b, 1.0]) / np.sqrt(a * a + b * b + 1)
    image = tx - 2 * (n @ tx - c / np.sqrt(a * a + b * b + 1)) * n
    expected = np.linalg.norm(rx[0] - image)
    g = list(paths.label).index("G")
    assert paths.delay_s[g] * C_M_S == pytest.approx(expected, abs=1e-6)
    q = paths.points_m[g, 0]
    assert q[2] == pytest.approx(z(q[0], q[1]), abs=1e-6)
    flat_z0 = np.linalg.norm(rx[0] - tx * [1, 1, -1])  # what a z = 0 ground would give
    assert abs(expected - flat_z0) > 1.0


def test_every_ground_bounce_over_hills_obeys_the_local_facet():
    """Rolling terrain, many receivers: each reported ground bounce lies on the terrain and
    reflects specularly about the normal of the facet it lies on (brute force on the grid)."""
    xs = ys = np.linspace(-600, 600, 25)
    z_of = lambda x, y: 30 * np.sin(x / 170.0) * np.cos(y / 230.0) + 500.0  # noqa: E731
    v, tri = grid_mesh(xs, ys, z_of)
    scene = _scene(v, tri)
    rng = np.random.default_rng(3)
    xy = rng.uniform(-400, 400, (40, 2))
    rx = np.column_stack([xy, z_of(xy[:, 0], xy[:, 1]) + 1.5])
    tx = np.array([0.0, -450.0, z_of(0.0, -450.0) + 35.0])
    found = propagation_paths(scene, tx, rx, F_HZ, max_reflections=1, diffraction=False,
                              n_rays=2000)
    bounces = 0
    for k, paths in enumerate(found):
        for label, pts in zip(paths.label, paths.points_m, strict=True):
            if label != "G":
                continue
            q = pts[0]
            n, off = _facet_plane(xs, ys, z_of, q[0], q[1])
            assert n @ q == pytest.approx(off, abs=1e-6)  # on the facet's plane
            d_in = (q - tx) / np.linalg.norm(q - tx)
            d_out = (rx[k] - q) / np.linalg.norm(rx[k] - q)
            assert d_out == pytest.approx(d_in - 2 * (d_in @ n) * n, abs=1e-9)  # Snell
            bounces += 1
    assert bounces >= 10  # the test saw ground bounces, not an empty channel


def test_diffraction_over_a_ridge_follows_the_taut_string():
    """A 100 m ridge between a mast and a street (no building on the link): the only path is
    the one over the crest, its length the two straight legs through the crest."""
    xs = np.linspace(-600, 600, 121)
    ys = np.linspace(-200, 200, 9)
    z_of = lambda x, y: np.maximum(0.0, 100.0 - 0.5 * np.abs(x)) + 0 * y  # noqa: E731
    v, tri = grid_mesh(xs, ys, z_of)
    scene = _scene(v, tri)
    tx = np.array([-300.0, 0.0, 10.0])
    rx = np.array([[300.0, 0.0, 1.5]])
    geometry = SceneGeometry(scene)
    over = rooftop_paths(geometry.roofs, tx, rx, F_HZ)
    assert list(over.label) == ["D"]  # one crest (a terrain crest is kept even when single)
    expected = np.hypot(300.0, 90.0) + np.hypot(300.0, 98.5)
    assert over.length_m[0] == pytest.approx(expected, abs=1e-6)
    paths = propagation_paths(scene, tx, rx, F_HZ, max_reflections=2, threshold_db=-200.0,
                              n_rays=2000, geometry=geometry)[0]  # (−147 dB: a deep shadow)
    assert "L" not in paths.label  # the ridge blocks the direct path
    assert paths.delay_s[0] * C_M_S == pytest.approx(expected, abs=1e-6)


def test_base_station_height_is_above_the_ground_at_its_site():
    from stages.frames import EnuFrame
    from stages.lte import BaseStations, Ground, place_in_frame

    frame = EnuFrame(45.0, 7.0)
    a, b, c = 0.1, -0.05, 400.0
    v, tri = grid_mesh(np.linspace(-1000, 1000, 11), np.linspace(-1000, 1000, 11),
                        lambda x, y: a * x + b * y + c)
    ground = Ground(_scene(v, tri))
    enu = np.array([[120.0, -80.0], [-300.0, 250.0]])
    lat, lon = [], []
    for e, n in enu:
        lo, la = frame.map_lonlat(e, n)
        lat.append(float(la))
        lon.append(float(lo))
    bs = BaseStations(["s1", "s2"], np.array(lat), np.array(lon), np.array([30.0, 12.0]),
                      np.array([46.0, 46.0]), np.array([F_HZ, F_HZ]), {})
    _, pos = place_in_frame(bs, frame, 3000.0, "cells.csv", ground.height_m)
    assert pos[:, 2] == pytest.approx(a * enu[:, 0] + b * enu[:, 1] + c + [30.0, 12.0],
                                      abs=1e-3)
    far = BaseStations(["far"], np.array([lat[0] + 0.02]), np.array([lon[0]]),
                       np.array([30.0]), np.array([46.0]), np.array([F_HZ]), {})
    with pytest.raises(Exception, match="cells.csv: base stations far lie off the terrain"):
        place_in_frame(far, frame, 3000.0, "cells.csv", ground.height_m)


def test_roof_crossings_against_shapely():
    """Where each ground track crosses each wall: the fraction along the track of the segments'
    intersection, by shapely, for random walls (many bounding boxes overlap a track the wall
    itself misses); parallel overlaps carry no crossing."""
    from stages.lte.roof_index import RoofIndex
    from stages.lte.walls import WallQuads

    rng = np.random.default_rng(4)
    p = rng.uniform(-100, 100, (60, 2))
    q = p + rng.uniform(-30, 30, (60, 2))
    q[0] = p[0] + [0.03, 0.04]  # a 5 cm wall
    p[1], q[1] = [0.5, -0.02], [0.5, 0.03]  # another, half a metre out: track 42 is 1 m long
    p[5] = [0.0, 0.0]  # wall 5 starts at the transmitter; track 41 runs along it
    quads = WallQuads(p, q, np.zeros(60), rng.uniform(5, 40, 60), np.zeros((60, 2)),
                      np.zeros(60), np.zeros(0, np.int64))
    roofs = RoofIndex(quads)
    tx = np.array([0.0, 0.0])
    rx = np.vstack([rng.uniform(-150, 150, (40, 2)), p[0] + [0.035, -0.03], 2 * q[5],
                    [1.0, 0.0]])
    got = sorted(zip(*(a.tolist() for a in roofs.crossings(tx, rx)), strict=True))
    want = []
    for k, r in enumerate(rx):
        track = shapely.LineString([tx, r])
        for j in range(60):
            hit = track.intersection(shapely.LineString([roofs.p[j], roofs.q[j]]))
            if hit.geom_type == "Point" and 0 < hit.distance(shapely.Point(tx)) < track.length:
                want.append((k, hit.distance(shapely.Point(tx)) / track.length, roofs.top_m[j]))
    want.sort()
    assert len(got) == len(want) > 50
    np.testing.assert_allclose(np.array(got), np.array(want), atol=1e-9)
    assert any(k == 40 for k, _, _ in got)  # the 5 cm wall is crossed
    assert (42, 0.5, roofs.top_m[1]) in got  # and by a 1 m track (|u × v| = 0.05 m²)
    assert not any(k == 41 and top == roofs.top_m[5] for k, _, top in got)  # collinear: none


def test_roof_crossings_through_corners_and_across_the_azimuth_seam():
    """Tracks aimed exactly at the shared corners of a closed footprint (both walls meet them,
    as shapely says) and walls straddling the −π/π azimuth seam behind the transmitter, from a
    transmitter off the origin: the crossings are shapely's."""
    from stages.lte.roof_index import RoofIndex
    from stages.lte.walls import WallQuads

    tx = np.array([3.0, 4.0])
    corners = np.array([[-60.0, 1.0], [-20.0, 1.0], [-20.0, 9.0], [-60.0, 9.0]])  # across y = 4
    p, q = corners, np.roll(corners, -1, axis=0)
    quads = WallQuads(p, q, np.zeros(4), np.array([10.0, 20.0, 30.0, 40.0]), np.zeros((4, 2)),
                      np.zeros(4), np.zeros(0, np.int64))
    roofs = RoofIndex(quads)
    rx = np.vstack([tx + 2.0 * (corners - tx), [[-100.0, 4.0], [-100.0, 3.9], [-100.0, 8.99]]])
    got = sorted(zip(*(a.tolist() for a in roofs.crossings(tx, rx)), strict=True))
    want = []
    for k, r in enumerate(rx):
        track = shapely.LineString([tx, r])
        for j in range(4):
            hit = track.intersection(shapely.LineString([p[j], q[j]]))
            if hit.geom_type == "Point" and 0 < hit.distance(shapely.Point(tx)) < track.length:
                want.append((k, hit.distance(shapely.Point(tx)) / track.length, roofs.top_m[j]))
    want.sort()
    assert len(got) == len(want) >= 12  # each corner met by both its walls
    np.testing.assert_allclose(np.array(got), np.array(want), atol=1e-9)


def test_roof_index_keeps_walls_standing_on_the_terrain_and_samples_its_profile():
    """On a 5 % ramp a house standing at its lowest ground is a roof obstacle, one raised 0.5 m
    above the ground is not (a path may pass under it); the terrain profile samples every 30 m
    strictly between the ends, at heights of the ramp."""
    from stages.lte import Ground
    from stages.lte.roof_index import TERRAIN_PROFILE_STEP_M, RoofIndex
    from stages.lte.walls import WallQuads

    xs = ys = np.linspace(-1000, 1000, 11)
    v, tri = grid_mesh(xs, ys, lambda x, y: 0.05 * x + 100.0)
    houses = [shapely.box(200, -10, 220, 10), shapely.box(400, -10, 420, 10),
              shapely.box(-320, -10, -300, 10)]
    scene = scene_from_footprints(houses, [140.0, 140.0, 100.0], base_m=[110.0, 121.5, 84.0],
                                  terrain=(v, tri))
    ground = Ground(scene)
    roofs = RoofIndex(WallQuads.from_scene(scene), ground)
    assert len(roofs.p) == 8 and (roofs.p[:, 0] <= 220).all()  # the raised house is left out
    flat = RoofIndex(WallQuads.from_scene(scene))
    assert len(flat.p) == 0  # on flat ground z = 0 every house stands off it
    tx, rx = np.array([0.0, 0.0]), np.array([[250.0, 0.0], [0.0, -95.0], [20.0, 0.0]])
    k, t, z = roofs.terrain_profile(tx, rx)
    n = np.ceil(np.array([250.0, 95.0, 20.0]) / TERRAIN_PROFILE_STEP_M).astype(int) - 1
    assert k.tolist() == [0] * n[0] + [1] * n[1]  # 8 and 3 samples; none on the 20 m track
    want_t = np.concatenate([np.arange(1, m + 1) / (m + 1) for m in n[:2]])
    np.testing.assert_allclose(t, want_t, rtol=1e-12)
    x = np.where(k == 0, 250.0 * t, 0.0)
    np.testing.assert_allclose(z, 0.05 * x + 100.0, atol=1e-9)
    none = flat.terrain_profile(tx, rx)
    assert [len(a) for a in none] == [0, 0, 0] and none[0].dtype.kind == "i"


def test_bullington_with_the_profile_clear_of_the_line_and_the_knife_edge_floor():
    """Line of sight over a 5 km profile: the edge of largest ν (both below the line, ν > −0.78)
    sets L_uc = J(ν); the P.526 correction adds (1 − e^{−L_uc/6}) (10 + 0.02 d_km). Below
    ν = −0.78 J is 0, and the taut string drops points on a chord."""
    from stages.lte import bullington_loss_db, fresnel_parameter, knife_edge_loss_db
    from stages.lte.rooftop import taut_string

    lam = C_M_S / 1.9e9
    d = np.array([0.0, 1500.0, 3000.0, 5000.0])
    z = np.array([40.0, 33.5, 26.5, 20.0])  # 0.5 m and 1.5 m under the line (34, 28 m)
    line = 40.0 + (20.0 - 40.0) * d[1:3] / 5000.0
    nu = fresnel_parameter(z[1:3] - line, d[1:3], 5000.0 - d[1:3], lam)
    assert (-0.78 < nu).all() and (nu < 0).all() and nu[0] > nu[1]
    j = float(knife_edge_loss_db(nu.max()))
    want = j + (1 - np.exp(-j / 6)) * (10 + 0.02 * 5.0)
    assert bullington_loss_db(d, z, lam) == pytest.approx(want, rel=1e-12)
    # two 5 m obstacles on a level 3 km link: the steepest slopes from either end meet at
    # d_b = 1500 m, 7.5 m above the line (ITU-R P.526-15 §4.5.1)
    d2, z2 = np.array([0.0, 1000.0, 2000.0, 3000.0]), np.array([30.0, 35.0, 35.0, 30.0])
    j2 = float(knife_edge_loss_db(fresnel_parameter(7.5, 1500.0, 1500.0, lam)))
    assert bullington_loss_db(d2, z2, lam) == pytest.approx(
        j2 + (1 - np.exp(-j2 / 6)) * (10 + 0.02 * 3.0), rel=1e-12)
    low = knife_edge_loss_db(np.array([-0.79, -2.0]))
    assert low.dtype == float and (low == 0.0).all()
    assert taut_string(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0, 0.0])).tolist() \
        == [0, 2, 3]  # (1, 1) lies on the chord (0, 0) → (2, 2)


def test_ground_planes_under_points_on_a_terrace_and_off_the_terrain():
    """A terrace: z = 0 for x ≤ 0, z = 10 m for x ≥ 100, a ramp between. Each map point gets
    the plane of the facet under it (off the terrain: z = 0); a point solved in one facet's
    plane lies on the ground only where that facet is under it — a point of the lower plane
    found over the upper terrace (same normal, other offset) does not."""
    from stages.lte import Ground

    xs, ys = np.array([-500.0, 0.0, 100.0, 500.0]), np.array([-500.0, 500.0])
    v, tri = grid_mesh(xs, ys, lambda x, y: np.clip(x / 10.0, 0.0, 10.0))
    ground = Ground(_scene(v, tri))
    xy = np.array([[-200.0, 0.0], [50.0, 0.0], [300.0, 0.0], [900.0, 0.0]])
    normal, offset = ground.plane_under(xy)
    ramp = np.array([-0.1, 0.0, 1.0]) / np.sqrt(1.01)
    np.testing.assert_allclose(normal, [[0, 0, 1], ramp, [0, 0, 1], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(offset, [0.0, 0.0, 10.0, 0.0], atol=1e-9)
    pts = np.array([[-200.0, 0.0, 0.0], [300.0, 0.0, 0.0], [300.0, 0.0, 10.0]])
    flat_n = np.tile([0.0, 0.0, 1.0], (3, 1))
    assert ground.on_plane(pts, flat_n, np.array([0.0, 0.0, 10.0])).tolist() == [True, False,
                                                                               True]
    assert ground.on_plane(pts[1:2], flat_n[:1], np.zeros(1)).tolist() == [False]
    level = Ground(scene_from_footprints([], []))
    on_level = level.on_plane(pts, flat_n, np.zeros(3))
    assert on_level.dtype == bool and on_level.tolist() == [True, True, True]


def test_te_basis_at_normal_incidence_is_a_unit_vector_across_the_ray():
    """k ∥ n: TE is undefined, any unit vector ⊥ k serves (TE and TM coincide); for oblique
    incidence s = k × n / |k × n|."""
    from stages.lte.polarization import te_basis

    k = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 0.6, 0.8],
                  [0.3, -0.2, 0.93]])
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    s = te_basis(k, -k)
    assert np.isfinite(s).all()
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", s, k), 0.0, atol=1e-12)
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    oblique = te_basis(k[1:4], n[1:4])
    want = np.cross(k[1:4], n[1:4])
    np.testing.assert_allclose(oblique, want / np.linalg.norm(want, axis=1, keepdims=True),
                               atol=1e-12)


def test_a_lone_receivers_ground_bounce_off_its_facet_is_dropped():
    """A receiver on the upper terrace of :func:`test_ground_planes_under_points_on_a_terrace…`
    and a low mast on the lower one: the G bounce solved in the receiver's plane z = 10 m
    falls over the ramp, where the ground is lower, so no kept ground bounce is off the
    terrain (the receiver alone in its group: the check is per path)."""
    xs, ys = np.array([-500.0, 0.0, 100.0, 500.0]), np.array([-500.0, 500.0])
    z_of = lambda x, y: np.clip(x / 10.0, 0.0, 10.0)  # noqa: E731
    v, tri = grid_mesh(xs, ys, z_of)
    tx, rx = np.array([-300.0, 0.0, 12.0]), np.array([[300.0, 0.0, 11.5]])
    image = tx * [1, 1, -1] + [0, 0, 20.0]  # the mast imaged in z = 10
    t = (10.0 - image[2]) / (rx[0, 2] - image[2])
    assert 0.0 < image[0] + t * (rx[0, 0] - image[0]) < 100.0  # that bounce is over the ramp
    paths = propagation_paths(_scene(v, tri), tx, rx, F_HZ, max_reflections=1, n_rays=2000)[0]
    for label, pts in zip(paths.label, paths.points_m, strict=True):
        for j in (j for j, letter in enumerate(label) if letter == "G"):
            assert pts[j, 2] == pytest.approx(z_of(pts[j, 0], pts[j, 1]), abs=1e-6), label


def test_plane_under_is_the_facet_under_each_point_on_curved_terrain():
    """On a curved grid (no two facets coplanar) the plane under random points, facet 0's
    corner among them, is the brute-force plane of the grid triangle containing the point."""
    from stages.lte import Ground

    xs, ys = np.linspace(-500, 500, 11), np.linspace(-500, 500, 9)
    z_of = lambda x, y: 1e-4 * x**2 + 0.03 * y + 2e-5 * x * y  # noqa: E731
    v, tri = grid_mesh(xs, ys, z_of)
    ground = Ground(_scene(v, tri))
    xy = np.vstack([[[-480.0, -495.0], [-420.0, -480.0]],
                    np.random.default_rng(5).uniform(-499, 499, (30, 2))])
    normal, offset = ground.plane_under(xy)
    for (x, y), n, c in zip(xy, normal, offset, strict=True):
        want_n, want_c = _facet_plane(xs, ys, z_of, x, y)
        np.testing.assert_allclose(n, want_n, atol=1e-12)
        assert c == pytest.approx(want_c, abs=1e-9)


def test_images_and_crossings_in_a_raised_plane():
    """In the plane z = 10 m: the image of (1, 2, 13) is (1, 2, 7); the segment (0, 0, 20) →
    (10, 0, 0) crosses it at (5, 0, 10)."""
    from stages.lte.ground import crossing, mirror

    n, c = np.array([[0.0, 0.0, 1.0]]), np.array([10.0])
    np.testing.assert_allclose(mirror(np.array([[1.0, 2.0, 13.0]]), n, c), [[1.0, 2.0, 7.0]])
    np.testing.assert_allclose(crossing(np.array([[0.0, 0.0, 20.0]]),
                                        np.array([[10.0, 0.0, 0.0]]), n, c), [[5.0, 0.0, 10.0]])


@pytest.mark.parametrize("slope", [0.0, 0.05])
def test_houses_standing_on_raised_terrain_have_no_edges_at_their_foot(slope):
    """A terrain at 100 m, level or on a 5 % ramp, with a house standing at its lowest ground:
    its wedges are the 4 roof edges and the 4 vertical corners; the floor edges lie on the
    ground (no diffraction there)."""
    xs = ys = np.linspace(-500, 500, 5)
    v, tri = grid_mesh(xs, ys, lambda x, y: 100.0 + slope * x)
    scene = scene_from_footprints([shapely.box(200, 0, 210, 20)], [115.0],
                                  base_m=[100.0 + slope * 200], terrain=(v, tri))
    wedges = SceneGeometry(scene).wedges
    assert len(wedges) == 8
    vertical = np.abs(wedges.e[:, 2]) > 0.99
    assert vertical.sum() == 4
    assert np.allclose(wedges.a_m[~vertical, 2], 115.0)


def test_over_rooftop_paths_of_receivers_in_turn():
    """Receivers around a 30 m mast: beyond one 20 m block (only its far roof edge on the taut
    string: first-order UTD's case, no rooftop path unless asked), in the clear, and beyond a
    26 m then a 20 m block (the far edges of both on the string: a DD path through them)."""
    houses = [shapely.box(-60, -20, -50, 20), shapely.box(50, -20, 60, 20),
              shapely.box(100, -20, 110, 20)]
    scene = scene_from_footprints(houses, [20.0, 26.0, 20.0])
    roofs = SceneGeometry(scene).roofs
    tx = np.array([0.0, 0.0, 30.0])
    rx = np.array([[-150.0, 0.0, 1.5], [0.0, 150.0, 1.5], [150.0, 0.0, 1.5]])
    over = rooftop_paths(roofs, tx, rx, F_HZ)
    assert over.node.tolist() == [2] and over.label.tolist() == ["DD"]
    edges = np.array([[60.0, 0.0, 26.0], [110.0, 0.0, 20.0]])
    np.testing.assert_allclose(over.points_m[0], edges, atol=1e-9)
    route = np.vstack([tx, edges, rx[2]])
    assert over.length_m[0] == pytest.approx(np.linalg.norm(np.diff(route, axis=0), axis=1).sum(),
                                             abs=1e-9)
    every = rooftop_paths(roofs, tx, rx, F_HZ, first_order=False)
    assert every.node.tolist() == [0, 2] and every.label.tolist() == ["D", "DD"]
    assert every.length_m[0] == pytest.approx(np.linalg.norm(tx - [-60, 0, 20])
                                              + np.linalg.norm(rx[0] - [-60, 0, 20]), abs=1e-9)
    assert len(rooftop_paths(roofs, tx, rx, F_HZ, max_diffractions=1).node) == 0


def test_rooftop_paths_through_propagation_paths_threshold_polarisation_and_edge_count():
    """The DD path of the three blocks above, through :func:`propagation_paths`: kept 0.1 dB
    above the threshold, dropped 0.1 dB below it; with horizontal antennas at both ends its
    amplitude is free space × the Bullington loss (φ̂ is the same at both ends of a path in one
    vertical plane). Eight thin blocks whose corners lie on a parabola put 9 roof edges on the
    string: none with the default ``max_diffractions`` (8), all nine with 9."""
    from stages.lte import free_space_gain

    houses = [shapely.box(-60, -20, -50, 20), shapely.box(50, -20, 60, 20),
              shapely.box(100, -20, 110, 20)]
    scene = scene_from_footprints(houses, [20.0, 26.0, 20.0])
    tx, rx = np.array([0.0, 0.0, 30.0]), np.array([[150.0, 0.0, 1.5]])
    every = propagation_paths(scene, tx, rx, F_HZ, threshold_db=-300.0)[0]
    g = every.gain[every.label == "DD"][0]
    power_db = 20 * np.log10(abs(g))
    for shift, kept in ((-0.1, True), (0.1, False)):
        got = propagation_paths(scene, tx, rx, F_HZ, threshold_db=power_db + shift)[0]
        assert ("DD" in got.label) == kept
    hh = propagation_paths(scene, tx, rx, F_HZ, threshold_db=-300.0, tx_polarization="H",
                           rx_polarization="H")[0]
    over = rooftop_paths(SceneGeometry(scene).roofs, tx, rx, F_HZ)
    want = abs(free_space_gain(over.length_m[0], F_HZ)) * 10 ** (-over.loss_db[0] / 20)
    assert abs(hh.gain[hh.label == "DD"][0]) == pytest.approx(want, rel=1e-9)
    assert "DD" not in propagation_paths(scene, tx, rx, F_HZ, max_diffractions=1)[0].label

    p = lambda x: 1.5 + 0.0015 * x * (320.0 - x)  # noqa: E731  (through tx and rx)
    spans = [(20, 26), (55, 61), (90, 96), (125, 131), (157, 163), (189, 195), (224, 230),
             (259, 265)]
    corners = [20, 55, 90, 125, 157, 163, 195, 230, 265]  # rising: near; falling: far
    tops = [p(a) if a < 160 else p(b) for a, b in spans]
    scene = scene_from_footprints([shapely.box(a, -20, b, 20) for a, b in spans], tops)
    tx, rx = np.array([0.0, 0.0, 1.5]), np.array([[320.0, 0.0, 1.5]])
    assert not any(set(lb) == {"D"} and len(lb) > 1 for lb in propagation_paths(
        scene, tx, rx, F_HZ, threshold_db=-300.0)[0].label)
    assert len(rooftop_paths(SceneGeometry(scene).roofs, tx, rx, F_HZ).node) == 0
    nine = propagation_paths(scene, tx, rx, F_HZ, max_diffractions=9, threshold_db=-300.0)[0]
    d9 = nine.points_m[list(nine.label).index("D" * 9)]
    np.testing.assert_allclose(d9[:, 0], corners, atol=1e-9)
    np.testing.assert_allclose(d9[:, 2], p(np.array(corners, float)), atol=1e-9)


def test_a_single_roof_edge_over_sloping_terrain_is_left_to_first_order_diffraction():
    """A 40 m deep house on a 1 % slope (a terrain sample falls under its roof, between its two
    wall crossings): only its far roof edge is on the string, a building edge, so the rooftop
    model leaves it to the first-order D path unless asked for every string."""
    xs = ys = np.linspace(-1000, 1000, 11)
    z_of = lambda x, y: 0.01 * x + 0 * y  # noqa: E731
    v, tri = grid_mesh(xs, ys, z_of)
    scene = scene_from_footprints([shapely.box(100, -20, 140, 20)], [21.0], base_m=[1.0],
                                  terrain=(v, tri))
    roofs = SceneGeometry(scene).roofs
    tx, rx = np.array([0.0, 0.0, 30.0]), np.array([[300.0, 0.0, z_of(300.0, 0.0) + 1.5]])
    k, t, _ = roofs.terrain_profile(tx[:2], rx[:, :2])
    assert ((100 < 300 * t) & (300 * t < 140)).any()  # a sample under the roof
    assert len(rooftop_paths(roofs, tx, rx, F_HZ).node) == 0
    every = rooftop_paths(roofs, tx, rx, F_HZ, first_order=False)
    assert every.label.tolist() == ["D"]
    np.testing.assert_allclose(every.points_m[0], [[140.0, 0.0, 21.0]], atol=1e-9)
