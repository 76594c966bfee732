"""The compiled candidate searches of the LTE channel against brute force: every sequence of
walls (and edges) tried in plain numpy by its definition, on a small city where every wall
is seen and lit, so that no pair is left out by the ray-shooting rules and only the kernels'
own pruning can lose (or invent) a path."""

import numpy as np
import pytest
import shapely

from stages.frames import C_M_S
from stages.lte import Interaction, SceneGeometry, path_gain
from stages.lte.diffraction import diffraction_paths
from stages.lte.mirrors import edges_seen_in_walls
from stages.lte.settings import ChannelSettings
from stages.lte.specular import specular_paths
from stages.lte.utd import gain_bounds
from stages.lte.wall_edge import near_walls_and_wedges
from stages.scene import scene_from_footprints

MARGIN_M = 1e-3  # decisions this close to a wall's or an edge's end may go either way
F_HZ = 2.1e9


@pytest.fixture(scope="module")
def city():
    """Two rows of four blocks of different heights facing each other across a street, with
    cross streets between them; a transmitter over the street and 26 receivers in it (two by
    a wall); every wall seen by every receiver and lit by the transmitter."""
    xs = ((0, 25), (32, 55), (62, 90), (97, 120))
    boxes = [shapely.box(x0, y0, x1, y0 + 20) for y0 in (0, 36) for x0, x1 in xs]
    heights = [18.0, 31.0, 12.0, 24.0, 15.0, 40.0, 22.0, 9.0]
    geometry = SceneGeometry(scene_from_footprints(boxes, heights),
                             ChannelSettings(wall_edge_view_rays=0))
    rng = np.random.default_rng(7)
    rx = np.column_stack([rng.uniform(0, 120, 24), rng.uniform(22, 34, 24), np.full(24, 1.5)])
    rx = np.vstack([rx, [[10.0, 20.4, 1.5], [70.0, 35.7, 1.5]]])  # by a wall: GW paths
    tx = np.array([58.5, 28.0, 35.0])
    n_walls = len(geometry.quads)
    seen = (np.arange(len(rx) + 1) * n_walls, np.tile(np.arange(n_walls), len(rx)))
    ground = (np.tile([0.0, 0.0, 1.0], (len(rx), 1)), np.zeros(len(rx)))
    return geometry, tx, rx, seen, np.arange(n_walls), ground


def _side(planes, i, x):
    return x @ planes.normal[i] - planes.offset[i]


def _image(planes, i, x):
    return x - 2 * _side(planes, i, x) * planes.normal[i]


def _crossing(planes, i, a, b):
    da, db = _side(planes, i, a), _side(planes, i, b)
    return a + da / (da - db) * (b - a)


def _on_wall(planes, i, x, margin):
    """Point x on the finite plane i (the ground, the last plane, is unbounded), ``margin``
    inside (> 0) or outside (< 0) its bounds."""
    if i == planes.ground:
        return True
    u = planes.q[i] - planes.p[i]
    s = (x[:2] - planes.p[i]) @ u / (u @ u)
    tol = margin / np.linalg.norm(u)
    return tol <= s <= 1 - tol and planes.z0[i] + margin <= x[2] <= planes.z1[i] - margin


def test_two_bounce_paths_equal_every_pair_by_the_double_image(city):
    """WW, WG and GW: the kernel's paths are exactly the plane pairs (i ≠ j, walls and the
    ground) whose double image gives both bounce points on their finite planes, tx in front
    of i and rx in front of j; ambiguous pairs (a point within 1 mm of a plane's bounds) are
    allowed either way."""
    geometry, tx, rx, seen, lit, ground = city
    planes = geometry.planes
    group = specular_paths(tx, rx, planes, seen, lit, 2, ground)[2]
    got = {(int(k), tuple(np.round(p[1:3].ravel(), 6))) for k, p in
           zip(group.node, group.points_m, strict=True)}
    assert len(got) == len(group)
    sure, maybe = set(), set()
    for k in range(len(rx)):
        for i in range(len(planes.offset)):
            for j in range(len(planes.offset)):
                if i == j or _side(planes, i, tx) <= 0 or _side(planes, j, rx[k]) <= 0:
                    continue
                t1 = _image(planes, i, tx)
                if _side(planes, j, t1) <= 0:
                    continue
                q2 = _crossing(planes, j, rx[k], _image(planes, j, t1))
                if _side(planes, i, q2) <= 0:
                    continue
                q1 = _crossing(planes, i, q2, t1)
                if _on_wall(planes, i, q1, -MARGIN_M) and _on_wall(planes, j, q2, -MARGIN_M):
                    key = (k, tuple(np.round(np.concatenate([q1, q2]), 6)))
                    maybe.add(key)
                    if _on_wall(planes, i, q1, MARGIN_M) and _on_wall(planes, j, q2, MARGIN_M):
                        sure.add(key)
    assert set(group.label) == {"WW", "WG", "GW"} and len(sure) > 40
    assert sure <= got <= maybe


def _fermat_points(wedges, w, src, dst):
    """Points of edges w [M] on the shortest paths src → edge → dst [M, 3], by golden-section
    search of the (convex) path length along each edge, not the closed form the kernel uses:
    (points [M, 3], their positions along the edges [M], m)."""
    a, e = wedges.a_m[w], wedges.e[w]
    lo, hi = np.zeros(len(w)), wedges.length_m[w].copy()

    def length(t):
        x = a + t[:, None] * e
        return np.linalg.norm(src - x, axis=1) + np.linalg.norm(dst - x, axis=1)

    ratio = (np.sqrt(5) - 1) / 2
    for _ in range(80):  # 0.618⁸⁰ of a 50 m edge: far below a micrometre
        t1, t2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        left = length(t1) < length(t2)
        hi, lo = np.where(left, t2, hi), np.where(left, lo, t1)
    s = 0.5 * (lo + hi)
    return a + s[:, None] * e, s


def _rows_side(planes, i, x):
    return np.einsum("ij,ij->i", x, planes.normal[i]) - planes.offset[i]


def test_wall_and_edge_paths_equal_every_pair_by_fermat(city):
    """WD and DW: with every wall seen and lit, the kernel's paths are exactly the (wall,
    edge) pairs whose unfolded path (transmitter or receiver imaged in the wall) has its
    shortest point inside the edge, both ends outside the wedge, and its bounce on the
    finite wall; the edge points agree with a numerical minimisation to 1 mm."""
    geometry, tx, rx, seen, lit, ground = city
    planes, wedges = geometry.planes, geometry.wedges
    groups = diffraction_paths(tx, rx, wedges, seen, True, ground, planes, lit,
                               near_walls_and_wedges(planes, wedges, 0.0))
    got = {}
    for g in groups:
        if g.label[0] in ("WD", "DW"):
            bounce = 1 if g.label[0] == "WD" else 2
            for k, w, pts in zip(g.node, g.wedge.max(1), g.points_m, strict=True):
                got[(g.label[0], int(k), int(w), tuple(np.round(pts[bounce], 2)))] = \
                    pts[3 - bounce]
    k, i, w = (x.ravel() for x in np.meshgrid(np.arange(len(rx)), np.arange(len(geometry.quads)),
                                              np.arange(len(wedges)), indexing="ij"))
    sure, maybe = {}, set()
    for label in ("WD", "DW"):
        end = np.broadcast_to(tx, rx[k].shape) if label == "WD" else rx[k]  # imaged in i
        front = _rows_side(planes, i, end) > 0
        img = end - 2 * _rows_side(planes, i, end)[:, None] * planes.normal[i]
        src, dst = (img, rx[k]) if label == "WD" else (np.broadcast_to(tx, img.shape), img)
        d, s = _fermat_points(wedges, w, src, dst)
        outside = [(((x - d) * wedges.n0[w]).sum(1) > 0) | (((x - d) * wedges.nn[w]).sum(1) > 0)
                   for x in (src, dst)]
        on_edge = (s > MARGIN_M / 10) & (s < wedges.length_m[w] - MARGIN_M / 10)
        for m in np.flatnonzero(front & on_edge & outside[0] & outside[1]
                                & (_rows_side(planes, i, d) > 1e-6)):
            q = _crossing(planes, i[m], d[m], img[m])
            if not _on_wall(planes, i[m], q, -MARGIN_M):
                continue
            key = (label, int(k[m]), int(w[m]), tuple(np.round(q, 2)))
            maybe.add(key)
            if MARGIN_M < s[m] < wedges.length_m[w[m]] - MARGIN_M and \
                    _on_wall(planes, i[m], q, MARGIN_M):
                sure[key] = d[m]
    assert {key[0] for key in sure} == {"WD", "DW"} and len(sure) > 100
    assert set(sure) <= set(got) and set(got) <= maybe
    for key, d in sure.items():
        np.testing.assert_allclose(got[key], d, atol=1e-3)


def test_edges_seen_in_a_walls_mirror():
    """A receiver 10 m in front of a long wall (x = 0, facing east): in its mirror it sees, as
    from its image at x = −10 through the wall's window, the west face of a block 20 m east of
    the wall, and so every wedge on that face — not a block 200 m north, outside the window;
    a point behind the wall sees nothing in it."""
    blocks = [shapely.box(-20, -15, 0, 15), shapely.box(20, -30, 30, 30),
              shapely.box(20, 200, 30, 210)]
    scene = scene_from_footprints(blocks, [20.0, 10.0, 10.0])
    geometry = SceneGeometry(scene, ChannelSettings(wall_edge_view_rays=0))
    quads, wedges = geometry.quads, geometry.wedges

    def wall(normal_x, x):  # the wall facing normal_x at that x, by the origin
        mid_y = 0.5 * (quads.p[:, 1] + quads.q[:, 1])
        return int(np.flatnonzero(np.isclose(quads.n[:, 0], normal_x)
                                  & np.isclose(quads.offset, normal_x * x)
                                  & (np.abs(mid_y) < 100))[0])

    mirror, west_face = wall(1.0, 0.0), wall(-1.0, 20.0)
    offsets, found = edges_seen_in_walls(scene, quads, wedges, np.array([[10.0, 0.0, 1.5]]),
                                         np.array([mirror]))
    expect = set(wedges.quad_wedges[wedges.quad_offsets[west_face]:
                                    wedges.quad_offsets[west_face + 1]].tolist())
    assert offsets.tolist() == [0, len(found)] and set(found.tolist()) == expect
    assert len(expect) >= 3
    behind = edges_seen_in_walls(scene, quads, wedges, np.array([[-10.0, 0.0, 1.5]]),
                                 np.array([mirror]))
    assert behind[0].tolist() == [0, 0] and len(behind[1]) == 0


@pytest.mark.parametrize("floor_db", [-200.0, -95.0])
def test_the_diffraction_gain_bound_holds_and_loses_no_path_over_the_floor(city, floor_db):
    """Every D, GD, DG, WD and DW candidate's exact gain (both polarisations, concrete faces)
    lies under :func:`stages.lte.utd.gain_bounds` of its unfolded path, and screening the
    candidates by it at a floor leaves exactly the unscreened candidates whose gain reaches the
    floor in either polarisation, and more (the bound is not exact, it must not be loose
    either: the largest exact-to-bound ratio is over one half)."""
    geometry, tx, rx, seen, lit, ground = city
    wedges = geometry.wedges
    near = near_walls_and_wedges(geometry.planes, wedges, 0.0)
    args = (tx, rx, wedges, seen, True, ground, geometry.planes, lit, near)
    plain = diffraction_paths(*args)
    screened = diffraction_paths(*args, frequency_hz=F_HZ, floor_db=floor_db)
    k = 2 * np.pi * F_HZ / C_M_S
    worst = 0.0
    for every, kept in zip(plain, screened, strict=True):
        gain = np.max([np.abs(path_gain(every, F_HZ, wedges, p, p)) for p in ("V", "H")], 0)
        b = int(np.flatnonzero(every.interaction[0] == Interaction.EDGE)[0])
        src, dst = _unfolded_ends(every, b, tx, rx[every.node], geometry.planes, ground)
        bound = gain_bounds(src, dst, np.ascontiguousarray(every.points_m[:, b + 1]),
                            every.wedge[:, b], wedges.e, wedges.t0, wedges.n0, wedges.n, k)
        assert (gain <= bound * (1 + 1e-9)).all(), every.label[0]
        worst = max(worst, (gain / bound).max())
        over = 20 * np.log10(gain) >= floor_db
        keys = {(int(n), int(w), tuple(np.round(p.ravel(), 6)))
                for n, w, p in zip(kept.node, kept.wedge[:, b], kept.points_m, strict=True)}
        wanted = {(int(n), int(w), tuple(np.round(p.ravel(), 6))) for n, w, p in
                  zip(every.node[over], every.wedge[over, b], every.points_m[over], strict=True)}
        assert wanted <= keys and len(kept) <= len(every)
    assert worst > 0.5
    assert floor_db < -150 or sum(map(len, screened)) < 0.5 * sum(map(len, plain))


def _unfolded_ends(group, b, tx, rx, planes, ground):
    """The unfolded ends of a one-edge path: the transmitter, or its image in the bounce
    before the edge; the receiver, or its image in the bounce after it."""
    src, dst = np.broadcast_to(tx, rx.shape).copy(), rx.copy()
    for c in range(group.interaction.shape[1]):
        kind = group.interaction[0, c]
        if kind == Interaction.EDGE:
            continue
        normal = group.normal[:, c]
        point = group.points_m[:, c + 1]
        end = src if c < b else dst
        end -= 2 * np.einsum("ij,ij->i", end - point, normal)[:, None] * normal
    return np.ascontiguousarray(src), np.ascontiguousarray(dst)
