"""Wedges cut to where they are edges of the city, not of one building (stages.lte.wedges):
touching neighbours, a lower neighbour, an overlap and sloping ground, against the edges of
the union of the solids worked out by hand."""

import dataclasses

import numpy as np
import shapely

from stages.lte import WallQuads, Wedges, inside_solid
from stages.lte.wedges import EXPOSURE_STEP_M, VALIDATION_OFFSET_M
from stages.scene import ROOF, scene_from_footprints
from tests.conftest import grid_mesh


def _wedges(scene) -> Wedges:
    return Wedges.from_scene(scene, WallQuads.from_scene(scene).of_triangle)


def _vertical(w: Wedges, x: float, y: float) -> np.ndarray:
    """The vertical stretches standing at (x, y): [K, 2] bottom and top heights."""
    at = (np.abs(w.e[:, 2]) > 0.99) & (np.hypot(w.a_m[:, 0] - x, w.a_m[:, 1] - y) < 1e-9)
    return np.sort(np.column_stack([w.a_m[at, 2], w.b_m[at, 2]]), axis=1)


def test_inside_solid_tells_buildings_structures_and_the_ground_apart():
    """Inside a block and inside a bridge deck; outside beside it, above it, under the deck,
    above sloping ground; inside below the ground's surface."""
    xs = np.linspace(-600.0, 700.0, 14)
    ground = grid_mesh(xs, xs, lambda x, y: 0.01 * x)
    scene = scene_from_footprints([shapely.box(0, 0, 10, 10), shapely.box(30, 0, 60, 5)],
                                  [15.0, 8.0], base_m=[-1.0, 6.0], terrain=ground,
                                  structure=[False, True])
    points = np.array([[5, 5, 7], [45, 2, 7], [5, 15, 7], [5, 5, 16], [45, 2, 3],
                       [100, 50, 1.5], [100, 50, 0.5], [-200, 0, -2.5]], float)
    inside = inside_solid(scene, points)
    assert inside.dtype == bool
    np.testing.assert_array_equal(inside, [True, True, False, False, False, False, True, True])


def test_blocks_touching_at_a_corner_leave_only_the_taller_corner_above_the_lower_roof():
    """A 15 m block and a 12 m block touching at one corner, diagonally: below 12 m the open
    air around that vertical line is two right angles, no convex edge; above it the taller
    block's corner is one (its exterior bisector clears the lower roof)."""
    w = _wedges(scene_from_footprints([shapely.box(0, 0, 10, 10), shapely.box(10, -10, 20, 0)],
                                      [15.0, 12.0]))
    (bottom, top), = _vertical(w, 10.0, 0.0)
    assert abs(bottom - 12.0) <= EXPOSURE_STEP_M / 2 and top == 15.0
    for x, y in ((0, 0), (0, 10), (10, 10)):  # the taller block's free corners, whole
        np.testing.assert_allclose(_vertical(w, x, y), [[0.0, 15.0]])
    for x, y in ((20, 0), (10, -10), (20, -10)):
        np.testing.assert_allclose(_vertical(w, x, y), [[0.0, 12.0]])


def test_a_lower_neighbour_leaves_the_corners_above_its_roof():
    """A 15 m house against a 9 m one: the taller house's corners on the shared wall are edges
    above 9 m only (within half a probe step), its roof edge there is one; the lower house's
    corners and its roof edge there (its roof meets a wall: a re-entrant corner) are none."""
    w = _wedges(scene_from_footprints([shapely.box(0, 0, 10, 10), shapely.box(10, 0, 20, 10)],
                                      [15.0, 9.0]))
    for y in (0.0, 10.0):
        (bottom, top), = _vertical(w, 10.0, y)
        assert abs(bottom - 9.0) <= EXPOSURE_STEP_M / 2 and top == 15.0
    along_joint = (np.abs(w.e[:, 1]) > 0.99) & (np.abs(w.a_m[:, 0] - 10.0) < 1e-9)
    np.testing.assert_allclose(np.sort(w.a_m[along_joint, 2]), [15.0])


def test_an_overlapping_footprint_hides_the_edges_inside_its_neighbour():
    """A 12 m block whose footprint reaches 2 m into a 20 m one: its corners and roof edges
    inside the taller block are gone, and its walls' edges stop at the taller block's wall."""
    w = _wedges(scene_from_footprints([shapely.box(0, 0, 10, 10), shapely.box(8, 2, 30, 8)],
                                      [20.0, 12.0]))
    inside = (w.a_m[:, 0] < 10 - 0.01) & (w.b_m[:, 0] < 10 - 0.01) & (w.a_m[:, 0] > 8 - 1e-9) \
        & (w.a_m[:, 1] > 2 - 1e-9) & (w.a_m[:, 1] < 8 + 1e-9) & (w.a_m[:, 2] < 20 - 1e-9)
    assert not inside.any()
    roof_long = (np.abs(w.e[:, 0]) > 0.99) & np.isclose(w.a_m[:, 2], 12.0)
    spans = np.sort(np.column_stack([w.a_m[roof_long, 0], w.b_m[roof_long, 0]]), axis=1)
    np.testing.assert_allclose(spans[:, 0], 10.0, atol=EXPOSURE_STEP_M / 2)
    np.testing.assert_allclose(spans[:, 1], 30.0)


def test_a_corner_on_a_slope_starts_at_the_ground():
    """On ground rising 0.1 m per m eastward a 10 m wide house stands at its lowest ground (its
    west foot, z = 0): its east corners are buried up to the ground there (z = 1 m at x = 20)
    and are edges from there to the roof; the west corners from the ground up."""
    xs = np.linspace(-600.0, 600.0, 25)
    slope = grid_mesh(xs, xs, lambda x, y: 0.1 * (x - 10.0))
    scene = scene_from_footprints([shapely.box(10, 0, 20, 10)], [15.0], base_m=[0.0],
                                  terrain=slope)
    w = _wedges(scene)
    for y in (0.0, 10.0):
        (bottom, top), = _vertical(w, 20.0, y)
        assert abs(bottom - 1.0) <= EXPOSURE_STEP_M / 2 + 1e-9 and top == 15.0
        (bottom, top), = _vertical(w, 10.0, y)
        assert bottom == 0.0 and top == 15.0


def test_points_along_a_box_s_edges_are_piece_centres_and_end_points():
    """A 10 × 20 × 15 m box: its 8 wedges (4 roof edges, 4 corners; the bottom edges rest on
    the ground) are 10, 20 and 15 m long. Every point lies
    VALIDATION_OFFSET_M out along its edge's bisector; along the edge, at the centres of
    ceil(length / spacing) equal pieces (one piece where the edge is shorter than the
    spacing), plus the two points ``ends_m`` inside its ends (both at the middle where
    ``ends_m`` exceeds half the edge), in order from a to b."""
    w = _wedges(scene_from_footprints([shapely.box(0, 0, 10, 20)], [15.0]))
    assert len(w) == 8
    for spacing, ends in ((4.0, None), (4.0, 0.05), (25.0, 0.0), (25.0, 0.05), (4.0, 100.0)):
        points, edge = w.points_along(spacing) if ends is None else w.points_along(spacing, ends)
        ends = ends or 0.0  # by default, no end points
        assert np.all(np.diff(edge) >= 0)
        for k in range(len(w)):
            n = int(np.ceil(w.length_m[k] / spacing))
            want = (np.arange(n) + 0.5) / n * w.length_m[k]
            if ends > 0:
                near = min(ends, 0.5 * w.length_m[k])
                want = np.sort(np.r_[want, near, w.length_m[k] - near])
            rel = points[edge == k] - w.a_m[k]
            np.testing.assert_allclose(rel @ w.e[k], want, atol=1e-9)
            off = rel - np.outer(rel @ w.e[k], w.e[k])
            np.testing.assert_allclose(off, np.tile(VALIDATION_OFFSET_M * w.bisector(
                np.array([k]))[0], (len(want), 1)), atol=1e-9)


def _cover_t(w: Wedges, k: int, coord: int, lo: float, hi: float) -> tuple[float, float]:
    """The stretch of wedge ``k`` (as distance from its end a_m) where coordinate ``coord``
    lies in [lo, hi]."""
    t = np.sort([(lo - w.a_m[k, coord]) / w.e[k, coord], (hi - w.a_m[k, coord]) / w.e[k, coord]])
    return max(t[0], 0.0), min(t[1], w.length_m[k])


def test_exposure_cuts_an_edge_into_stretches_that_keep_its_faces_angles_and_walls():
    """A lone 10 × 20 × 15 m box's 8 wedges, all in open air, then exposed among four
    neighbours: a 6 m block against the east wall at the south-east corner covers that corner
    up to 6 m; a 20 m block against the north wall at x = 3–7 m cuts the north roof edge in
    two; a 0.25 m block touching the south-west corner diagonally covers that corner's first
    probe piece, and a deck at 14.75–16 m touching the north-east corner its last. Every
    stretch keeps its edge's direction, face vectors, exterior angle, mesh faces and wall
    quads; the rest stay whole, edge by edge in the original order (stretches from a to b);
    a stretch ends where its probe pieces (0.25 m, here on the cover's ends) do."""
    box = shapely.box(0, 0, 10, 20)
    w0 = _wedges(scene_from_footprints([box], [15.0]))
    assert len(w0) == 8
    scene = scene_from_footprints(
        [box, shapely.box(10, -5, 20, 5), shapely.box(3, 20, 7, 25), shapely.box(-5, -5, 0, 0),
         shapely.box(10, 20, 15, 25)], [15.0, 6.0, 20.0, 0.25, 16.0],
        base_m=[0.0, 0.0, 0.0, 0.0, 14.75], structure=[False, False, False, False, True])
    w = w0.exposed(scene)
    corner_cover = {(10, 0): (0.0, 6.0), (0, 0): (0.0, 0.25), (10, 20): (14.75, 15.0)}
    want_old, want_a, want_b = [], [], []
    for k in range(len(w0)):
        at = tuple(np.round(w0.a_m[k, :2]).astype(int))
        if abs(w0.e[k, 2]) > 0.99 and at in corner_cover:
            covered = [_cover_t(w0, k, 2, *corner_cover[at])]
        elif np.isclose(w0.a_m[k, 1], 20) and np.isclose(w0.a_m[k, 2], 15) \
                and abs(w0.e[k, 0]) > 0.99:  # the north roof edge
            covered = [_cover_t(w0, k, 0, 3.0, 7.0)]
        else:
            covered = []
        edges = np.r_[0.0, np.ravel(covered), w0.length_m[k]].reshape(-1, 2)
        for t0, t1 in edges[edges[:, 1] > edges[:, 0] + 1e-9]:
            want_old.append(k)
            want_a.append(w0.a_m[k] + t0 * w0.e[k])
            want_b.append(w0.a_m[k] + t1 * w0.e[k])
    assert len(w) == len(want_old) == 9  # one edge in two, three shortened
    old = np.array(want_old)
    np.testing.assert_allclose(w.a_m, want_a, atol=1e-9)
    np.testing.assert_allclose(w.b_m, want_b, atol=1e-9)
    for name in ("e", "t0", "n0", "nn", "n", "faces"):
        np.testing.assert_array_equal(getattr(w, name), getattr(w0, name)[old], err_msg=name)
    np.testing.assert_array_equal(w.walls, w0.walls[old])
    assert len(w.quad_offsets) == len(w0.quad_offsets)
    assert dataclasses.replace(w0, faces=None).exposed(scene).faces is None  # built by hand


def test_a_footprint_thinner_than_a_wavelength_is_a_screen_of_knife_edges():
    """A 0.1 m slab (under λ at 2.1 GHz) is two back-to-back wall quads with opposite
    normals, no roof or floor; its top and its two ends are knife edges (n = 2, the faces'
    normals opposite, both faces on one side), its foot none. A 0.2 m slab, a thin L (it fills
    too little of its rectangle) and ``screen_width_m = 0`` keep the prism."""
    slab = shapely.box(-0.05, -20, 0.05, 20)
    scene = scene_from_footprints([slab], [30.0])
    quads = WallQuads.from_scene(scene)
    assert scene.n_triangles == 6 and len(quads) == 2  # 4 wall triangles + the ground's 2
    np.testing.assert_allclose(quads.n, [[1.0, 0.0], [-1.0, 0.0]], atol=1e-12)
    w = Wedges.from_scene(scene, quads.of_triangle)
    np.testing.assert_allclose(w.n, 2.0)
    np.testing.assert_allclose(np.einsum("ij,ij->i", w.n0, w.nn), -1.0)
    ends = {tuple(np.round(np.r_[w.a_m[i], w.b_m[i]], 6)) for i in range(len(w))}
    assert ends == {(0, -20, 0, 0, -20, 30), (0, -20, 30, 0, 20, 30), (0, 20, 0, 0, 20, 30)}
    thin_l = shapely.Polygon([(0, 0), (20, 0), (20, 0.1), (0.1, 0.1), (0.1, 20), (0, 20)])
    for prism in (scene_from_footprints([shapely.box(-0.1, -20, 0.1, 20)], [30.0]),
                  scene_from_footprints([thin_l], [30.0]),
                  scene_from_footprints([slab], [30.0], screen_width_m=0.0)):
        assert (prism.kind == ROOF).any()
