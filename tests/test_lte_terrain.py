"""The LTE channel over terrain: ground bounces on tilted facets, diffraction over a ridge, base
stations above the ground at their site."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from stages.frames import C_M_S
from stages.lte import SceneGeometry, propagation_paths, rooftop_paths
from stages.scene import scene_from_footprints

F_HZ = 2.1e9


def _grid_mesh(xs, ys, z_of):
    """A regular-grid terrain: vertices [V, 3] and CCW triangles (diagonal from (i, j) to
    (i + 1, j + 1) of each cell)."""
    xx, yy = np.meshgrid(xs, ys)
    v = np.column_stack([xx.ravel(), yy.ravel(), z_of(xx, yy).ravel()])
    nx = len(xs)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(len(ys) - 1))
    q = (j * nx + i).ravel()
    tri = np.concatenate([np.column_stack([q, q + 1, q + nx + 1]),
                          np.column_stack([q, q + nx + 1, q + nx])])
    return v, tri.astype(np.int32)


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
    v, tri = _grid_mesh(xs, ys, lambda x, y: a * x + b * y + c)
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
    v, tri = _grid_mesh(xs, ys, z_of)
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
    v, tri = _grid_mesh(xs, ys, z_of)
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
    v, tri = _grid_mesh(np.linspace(-1000, 1000, 11), np.linspace(-1000, 1000, 11),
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
