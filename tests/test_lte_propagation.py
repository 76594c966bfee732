"""Truth tests of the LTE channel beyond single specular bounces: wall–ground paths, UTD edge
diffraction, polarimetric reflection, reciprocity, and over-rooftop multiple diffraction."""

from dataclasses import replace

import numpy as np
import pytest
import shapely
from scipy.optimize import minimize_scalar

from stages.frames import C_M_S
from stages.lte import (
    Interaction,
    PathGroup,
    SceneGeometry,
    WallQuads,
    Wedges,
    bullington_loss_db,
    fresnel_parameter,
    knife_edge_loss_db,
    lit_from,
    path_gain,
    propagation_paths,
    reflect_field,
    rooftop_paths,
    taut_string,
    utd_coefficients,
    walls_lit_from,
    walls_seen,
    walls_seen_from_points,
)
from stages.lte.diffraction import diffraction_paths, lit_reach, receiver_boxes
from stages.lte.mirrors import walls_mirroring_edges
from stages.lte.reference import wedge_scattered_field
from stages.lte.rooftop import NU_COMPANION, rooftop_groups
from stages.lte.settings import ChannelSettings
from stages.lte.solver import validation_points
from stages.lte.specular import Planes
from stages.lte.utd import box_gain_clears, diffract_field, gain_bounds
from stages.lte.vogler import vogler_loss_db
from stages.lte.wall_edge import (
    _csr_subset,
    lit_relations,
    near_walls_and_wedges,
    wall_edge_paths,
    walls_crossable,
    walls_seen_from_wedges,
)
from stages.lte.wedges import VALIDATION_OFFSET_M
from stages.materials import fresnel_coefficients, relative_permittivity
from stages.scene import scene_from_footprints

F_HZ = 2.1e9
LAMBDA = C_M_S / F_HZ
K = 2 * np.pi / LAMBDA


def _labelled(paths, label):
    return paths.delay_s[paths.label == label] * C_M_S


def test_wall_then_ground_is_the_double_image():
    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [40.0])
    tx, rx = np.array([-100.0, -200.0, 30.0]), np.array([[0.0, 50.0, 1.5]])
    p = propagation_paths(scene, tx, rx, F_HZ, diffraction=False)[0]
    image = tx * [1, 1, -1]
    image[0] = 40 - tx[0]  # mirrored in x = 20, then in z = 0
    np.testing.assert_allclose(_labelled(p, "WG"), [np.linalg.norm(rx[0] - image)], rtol=1e-12)
    wall_pt, ground_pt = p.points_m[p.label == "WG"][0, :2]
    assert wall_pt[0] == pytest.approx(20.0, abs=1e-9) and ground_pt[2] == pytest.approx(0.0)
    # GW would need its wall point below ground here (receiver 20 m from the wall, 1.5 m up)
    assert "GW" not in p.label


def test_ground_then_wall_when_the_receiver_is_high():
    scene = scene_from_footprints([shapely.box(20, -300, 21, 300)], [60.0])
    tx, rx = np.array([-100.0, -200.0, 10.0]), np.array([[15.0, 50.0, 30.0]])
    p = propagation_paths(scene, tx, rx, F_HZ, diffraction=False)[0]
    image = tx * [1, 1, -1]
    image[0] = 40 - tx[0]
    np.testing.assert_allclose(_labelled(p, "GW"), [np.linalg.norm(rx[0] - image)], rtol=1e-12)


def test_roof_edge_diffraction_follows_fermat():
    scene = scene_from_footprints([shapely.box(-200, -10, 200, 10)], [20.0])
    tx, rx = np.array([0.0, -60.0, 40.0]), np.array([[5.0, 40.0, 1.5]])
    p = propagation_paths(scene, tx, rx, F_HZ)[0]
    assert "L" not in p.label and p.label[0] == "D"
    edge_y, edge_z = 10.0, 20.0  # the roof edge on the receiver's side

    def length(x):
        e = np.array([x, edge_y, edge_z])
        return np.linalg.norm(tx - e) + np.linalg.norm(rx[0] - e)

    best = minimize_scalar(length, bounds=(-200, 200), method="bounded",
                           options={"xatol": 1e-9}).fun
    assert p.delay_s[0] * C_M_S == pytest.approx(best, abs=1e-3)


def test_a_box_ruled_out_holds_no_receiver_whose_diffraction_point_meets_its_edge():
    """Fermat's point found by minimising the path length along the edge line (independent of
    the closed form): wherever it lies inside an edge for some receiver, lit_reach keeps that
    receiver's box, and with a floor wherever the path's gain bound there reaches it; and it
    rules out most boxes (else it would save nothing), more with the floor."""
    rng = np.random.default_rng(7)
    n_w = 60
    a = rng.uniform(-300, 300, (n_w, 3)) * [1, 1, 0.1] + [0, 0, 20]
    e = rng.normal(size=(n_w, 3)) * [1, 1, 0.3]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    t0 = np.cross(e, rng.normal(size=(n_w, 3)))
    t0 /= np.linalg.norm(t0, axis=1, keepdims=True)
    n0, n = np.cross(e, t0), rng.uniform(1.0, 2.0, n_w)
    length = rng.uniform(2, 30, n_w)
    rx = np.column_stack([rng.uniform(-400, 400, (256, 2)), np.full(256, 1.5)])
    src = np.stack([np.broadcast_to([20.0, -30.0, 45.0], rx.shape),
                    rx + [0.0, 0.0, 30.0]])  # a shared source, and one per receiver
    dst = np.stack([rx, rx])
    box = receiver_boxes(rx, 8)
    assert np.bincount(box).tolist() == [8] * 32
    wavenumber = 2 * np.pi * F_HZ / C_M_S
    inside, bound = [], []
    for k in range(len(rx)):
        for w in range(n_w):
            def path(s, k=k, w=w):
                point = a[w] + s * e[w]
                return np.linalg.norm(src[0, k] - point) + np.linalg.norm(point - rx[k])
            s = minimize_scalar(path, bounds=(-5000, 5000), method="bounded",
                                options={"xatol": 1e-10}).x
            if 1e-3 < s < length[w] - 1e-3:
                inside.append((k, w))
                bound.append(gain_bounds(src[0, k:k + 1], rx[k:k + 1], (a[w] + s * e[w])[None],
                                         np.array([w]), e, t0, n0, n, wavenumber)[0])
    floor = float(np.quantile(bound, 0.8))
    passes = {}
    for f in (0.0, floor):
        reach = lit_reach(src, np.array([True, False]), dst, box, 32, np.arange(n_w), a, e,
                          length, t0, n0, n, wavenumber, f)
        assert reach[1].all()
        for (k, w), b in zip(inside, bound, strict=True):
            assert b < f or reach[0, box[k], w], (k, w, f)
        passes[f] = reach[0].mean()
    assert 0.05 < passes[floor] < passes[0.0] < 0.8


@pytest.mark.parametrize("phi_p_deg", [30.0, 75.0, 140.0])
def test_the_box_gain_bound_holds_for_every_observer_in_its_angular_range(phi_p_deg):
    """An edge along z (n = 1.5), a source at φ′ and observers at angles φ within ±Δ of φ_c,
    swept through the shadow and reflection boundaries: box_gain_clears at (φ_c, Δ) and the
    least s, s′, sin β0 over them never refuses a floor just under an observer's exact
    gain_bound, and with the floor 1.5 times over the largest it refuses (the box bound is
    tight near a boundary)."""
    e, t0, n0, n = (np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]),
                    np.array([[0.0, 1.0, 0.0]]), np.array([1.5]))
    k = 2 * np.pi * F_HZ / C_M_S
    phi_p = np.radians(phi_p_deg)
    src = np.array([300.0 * np.cos(phi_p), 300.0 * np.sin(phi_p), 40.0])
    for phi_c in np.radians(np.arange(5.0, 270.0, 2.5)):
        spread = np.radians(1.0)
        phi = phi_c + np.linspace(-spread, spread, 41)
        dst = np.column_stack([80 * np.cos(phi), 80 * np.sin(phi), np.full(len(phi), 2.0)])
        d = np.zeros((len(phi), 3))  # Fermat's point on the z axis: z = zs + (zr − zs) ρ'/(ρ' + ρ)
        d[:, 2] = 40.0 + (2.0 - 40.0) * 300.0 / (300.0 + 80.0)
        bound = gain_bounds(np.broadcast_to(src, dst.shape).copy(), dst, d,
                            np.zeros(len(phi), np.int64), e, t0, n0, n, k)
        s_p, s = np.linalg.norm(d - src, axis=1).min(), np.linalg.norm(dst - d, axis=1).min()
        sin_b0 = 300.0 / np.linalg.norm(d[0] - src)
        for b in bound:
            assert box_gain_clears(phi_p, phi_c, spread, sin_b0, s_p, s, 1.5, k, b * (1 - 1e-6))
        near_boundary = np.min(np.abs(np.degrees(phi) - (180.0 + phi_p_deg))) < 0.05
        if near_boundary:
            assert not box_gain_clears(phi_p, phi_c, 0.0, sin_b0, s_p, s, 1.5, k,
                                       1.5 * bound.max())


@pytest.mark.parametrize("label", ["WD", "DW"])
def test_wall_and_edge_paths_follow_fermat_through_the_image(label):
    """A street canyon lit from its end: every WD / DW path on a roof edge along the street has
    the length of the shortest unfolded path from the imaged transmitter (WD) or to the imaged
    receiver (DW) through that edge, to 1 mm, and its wall point obeys the law of reflection."""
    scene = scene_from_footprints([shapely.box(-25, -300, -10, 300),
                                   shapely.box(10, -300, 25, 300)], [20.0, 24.0])
    tx, rx = np.array([0.0, -330.0, 22.0]), np.array([[6.0, -100.0, 1.5], [-6.0, 40.0, 1.5]])
    checked = 0
    for r, p in enumerate(propagation_paths(scene, tx, rx, F_HZ, threshold_db=-200)):
        for pts, length in zip(p.points_m[p.label == label], _labelled(p, label), strict=True):
            d, q = (pts[1], pts[0]) if label == "WD" else (pts[0], pts[1])
            if abs(abs(q[0]) - 10.0) > 1e-6 or abs(d[2] - round(d[2])) > 1e-6:
                continue  # keep the inner walls and the edges along the street
            mirror = np.array([2 * q[0], 0.0, 0.0])  # x → 2 q_x − x
            a, b = (mirror * [1, 0, 0] + tx * [-1, 1, 1], rx[r]) if label == "WD" else \
                (tx, mirror * [1, 0, 0] + rx[r] * [-1, 1, 1])

            def unfolded(y, a=a, b=b, d=d):
                e = np.array([d[0], y, d[2]])
                return np.linalg.norm(a - e) + np.linalg.norm(e - b)

            best = minimize_scalar(unfolded, bounds=(-300, 300), method="bounded",
                                   options={"xatol": 1e-10}).fun
            assert length == pytest.approx(best, abs=1e-3)
            before, after = (tx, d) if label == "WD" else (d, rx[r])
            k_in, k_out = q - before, after - q
            k_in, k_out = k_in / np.linalg.norm(k_in), k_out / np.linalg.norm(k_out)
            np.testing.assert_allclose(k_out, k_in * [-1, 1, 1], atol=1e-9)  # wall x = const
            checked += 1
    assert checked >= 2


def test_edges_of_lit_walls_are_candidates_when_the_receiver_sees_no_wall():
    """A receiver whose wall fan saw nothing still gets the diffraction around the corner of a
    wall the transmitter lights, at the Fermat length through that vertical edge."""
    scene = scene_from_footprints([shapely.box(-100, 0, 100, 10)], [20.0])
    geometry = SceneGeometry(scene)
    tx, rx = np.array([0.0, -60.0, 25.0]), np.array([[140.0, 30.0, 1.5]])
    lit = np.flatnonzero(geometry.quads.n[:, 1] < -0.5)  # the wall facing the transmitter
    seen_nothing = (np.zeros(2, np.int64), np.zeros(0, np.int64))
    ground = geometry.ground.plane_under(rx[:, :2])
    assert len(diffraction_paths(tx, rx, geometry.wedges, seen_nothing, False, ground)[0]) == 0
    d = diffraction_paths(tx, rx, geometry.wedges, seen_nothing, False, ground, lit=lit)[0]
    corner = np.all(np.isclose(d.points_m[:, 1, :2], [100.0, 0.0]), axis=1)
    best = minimize_scalar(lambda z: np.linalg.norm(tx - [100, 0, z]) +
                           np.linalg.norm(rx[0] - [100, 0, z]), bounds=(0, 20),
                           method="bounded", options={"xatol": 1e-10}).fun
    assert corner.sum() == 1
    assert d.length_m[corner][0] == pytest.approx(best, abs=1e-6)
    w = geometry.wedges
    own = {int(x) for q in lit for x in w.quad_wedges[w.quad_offsets[q]:w.quad_offsets[q + 1]]}
    assert set(d.wedge[:, 0].tolist()) <= own  # only the lit wall's edges are candidates


def _half_plane_ratio_db(h_m: float, d1: float = 500.0, d2: float = 500.0):
    """UTD field of a perfectly conducting half-plane x = 0, z < h (edge along y) relative to
    free space, for terminals 10 m up on either side: (soft, hard) in dB, and ν."""
    s_prime = np.hypot(d1, h_m - 10.0)
    s = np.hypot(d2, h_m - 10.0)
    angle = np.arctan2(h_m - 10.0, d1)  # below the horizontal through the edge, both sides
    phi_p, phi = np.pi / 2 - angle, 3 * np.pi / 2 + angle  # from the 0-face (−z side, n0 = −x)
    dist_l = s * s_prime / (s + s_prime)
    d_s, d_h = utd_coefficients(phi, phi_p, 1.0, 2.0, dist_l, K, -1.0, 1.0, -1.0, 1.0)
    spread = 1 / np.sqrt(s * s_prime * (s + s_prime))
    nu = fresnel_parameter(h_m - 10.0, d1, d2, LAMBDA)
    return (20 * np.log10(np.abs(d_s) * spread * (d1 + d2)),
            20 * np.log10(np.abs(d_h) * spread * (d1 + d2)), nu)


@pytest.mark.parametrize("h_m", [14.0, 19.0, 26.0])
def test_utd_half_plane_equals_knife_edge_in_the_shadow(h_m):
    soft, hard, nu = _half_plane_ratio_db(h_m)
    assert nu > 0.9
    assert soft == pytest.approx(-knife_edge_loss_db(nu), abs=1.0)
    assert hard == pytest.approx(-knife_edge_loss_db(nu), abs=1.0)


@pytest.mark.parametrize("phi_p_deg", [7.0, 30.0, 100.0])
def test_utd_equals_the_exact_wedge_series(phi_p_deg):
    """A perfectly conducting 90° wedge (n = 1.5) under a plane wave, kρ ≈ 350: the UTD
    diffracted field equals the exact eigenfunction series minus GO
    (:func:`stages.lte.reference.wedge_scattered_field`) in amplitude and phase, both
    polarisations, lit and shadowed, off the boundaries (the boundary limit: next test)."""
    rho, n = 8.0, 1.5
    phi_p = np.radians(phi_p_deg)
    for phi in np.radians(np.arange(15.0, 270.0, 10.0)):
        d_s, d_h = utd_coefficients(phi, phi_p, 1.0, n, rho, K, -1.0, 1.0, -1.0, 1.0)
        for d, hard in ((d_s, False), (d_h, True)):
            utd = d * np.exp(-1j * K * rho) / np.sqrt(rho)
            exact = wedge_scattered_field(phi, phi_p, n, K * rho, hard)
            assert abs(utd - exact) <= 0.02 * abs(exact) + 1e-4, (phi_p_deg, np.degrees(phi))

@pytest.mark.parametrize(("n", "phi_p_deg"), [(1.5, 5.0), (1.5, 265.0), (4 / 3, 30.0),
                                              (4 / 3, 200.0)])
def test_utd_equals_the_exact_series_at_grazing_incidence_and_on_an_obtuse_corner(n, phi_p_deg):
    """A wave grazing either face of a 90° wedge (both faces' reflection terms near their
    limits), and a 120° building corner (n = 4/3: 2nπN^± no longer a multiple of π): UTD
    equals the exact series within 0.2 % every 4° around the wedge (0.07 % is the worst
    seen), boundaries excepted."""
    rho, phi_p = 8.0, np.radians(phi_p_deg)
    phi = np.radians(np.arange(3.5, n * 180.0 - 2.0, 4.0))
    d_s, d_h = utd_coefficients(phi, np.full_like(phi, phi_p), 1.0, n, rho, K,
                                -1.0, 1.0, -1.0, 1.0)
    for d, hard in ((d_s, False), (d_h, True)):
        exact = np.array([wedge_scattered_field(p, phi_p, n, K * rho, hard) for p in phi])
        utd = d * np.exp(-1j * K * rho) / np.sqrt(rho)
        np.testing.assert_array_less(np.abs(utd - exact), 2e-3 * np.maximum(np.abs(exact), 1e-3))


def test_utd_on_a_boundary_is_its_limit_not_zero():
    """Exactly on the 0-face reflection boundary the diffracted field is half the reflected
    field's jump (the exact series says so too), not the 0 of F(0)."""
    rho, n, phi_p = 8.0, 1.5, np.radians(60.0)
    phi = np.pi - phi_p
    d_s, d_h = utd_coefficients(phi, phi_p, 1.0, n, rho, K, -1.0, 1.0, -1.0, 1.0)
    for d, hard in ((d_s, False), (d_h, True)):
        exact = wedge_scattered_field(phi, phi_p, n, K * rho, hard)
        assert abs(d) / np.sqrt(rho) == pytest.approx(0.5, rel=0.06)
        assert abs(exact) == pytest.approx(0.5, rel=0.06)

# (φ′, boundary φ) of a 90° wedge: incident shadow boundaries φ = φ′ ± π (the terms t2, t1),
# the 0-face reflection boundary φ = π − φ′ (t3), the n-face one φ = (2n − 1)π − φ′ (t4)
BOUNDARIES_DEG = [(30.0, 210.0), (230.0, 50.0), (30.0, 150.0), (100.0, 260.0), (200.0, 160.0)]


@pytest.mark.parametrize(("phi_p_deg", "boundary_deg"), BOUNDARIES_DEG)
def test_utd_beside_and_on_every_boundary(phi_p_deg, boundary_deg):
    """1° and 2° either side of each shadow and reflection boundary, where F(kLa) is in its
    transition, the UTD field equals the exact series within 0.1 % (a^± picks the right N^±);
    exactly on it, the limit from one side (about half the jump there), not the 0 of F(0)."""
    rho, n, phi_p = 8.0, 1.5, np.radians(phi_p_deg)

    def utd(off_deg):
        d = utd_coefficients(np.radians(boundary_deg + off_deg), phi_p, 1.0, n, rho, K,
                             -1.0, 1.0, -1.0, 1.0)
        return np.array(d) * np.exp(-1j * K * rho) / np.sqrt(rho)

    for off in (-2.0, -1.0, 1.0, 2.0):
        exact = [wedge_scattered_field(np.radians(boundary_deg + off), phi_p, n, K * rho, hard)
                 for hard in (False, True)]
        np.testing.assert_array_less(np.abs(utd(off) - exact), 1e-3 * np.abs(exact))
    on = utd(0.0)
    assert ((0.4 < np.abs(on)) & (np.abs(on) < 0.6)).all()
    assert min(np.abs(on - utd(side)).max() for side in (-1e-3, 1e-3)) < 0.01 * np.abs(on).min()


@pytest.mark.parametrize(("phi_p_deg", "boundary_deg"), BOUNDARIES_DEG)
def test_the_gain_bound_holds_on_and_beside_every_boundary(phi_p_deg, boundary_deg):
    """:func:`stages.lte.utd.gain_bound` over the exact gain of a diffracted path around a
    concrete 90° wedge, both polarisations, at and within 0.001°–5° of each shadow and
    reflection boundary (where F and the cotangent cancel) and at oblique incidence."""
    wedge, s_p, s = _square_wedge(), 300.0, 40.0
    offsets = np.array([0.0, 1e-3, -1e-3, 0.05, -0.05, 0.5, -0.5, 5.0, -5.0])
    phi = np.radians(boundary_deg + offsets)
    phi_p = np.full_like(phi, np.radians(phi_p_deg))
    for along in (0.0, 0.7):  # the ends' run along the edge per metre from it (Keller's cone)
        src = s_p * (wedge.direction(np.zeros(len(phi), int), phi_p) + [0.0, -along, 0.0])
        dst = s * (wedge.direction(np.zeros(len(phi), int), phi) + [0.0, along, 0.0])
        group = PathGroup(np.arange(len(phi)), np.stack([src, np.zeros_like(src), dst], 1),
                          np.full((len(phi), 1), Interaction.EDGE), np.full((len(phi), 1, 3),
                                                                            np.nan),
                          np.zeros((len(phi), 1), int))
        bound = gain_bounds(src, dst, np.zeros_like(src), np.zeros(len(phi), int), wedge.e,
                            wedge.t0, wedge.n0, wedge.n, K)
        for pol in ("V", "H"):
            gain = np.abs(path_gain(group, F_HZ, wedge, pol, pol))
            np.testing.assert_array_less(gain, bound * (1 + 1e-9))


@pytest.mark.parametrize("n", [0.5, 1.0, 1.25, 1.5, 2.0])
def test_each_term_cap_bounds_its_uniform_term(n):
    """The trigonometry-free cap of :func:`stages.lte.utd.gain_clears` (min(1/|δ|, n√(2πkL)))
    is at least each term's bound (:func:`stages.lte.utd._term_bound`), over β every 0.01°
    through ±4π, on and beside every boundary, from kL = 0.01 to 10⁶, and equals it on a
    boundary."""
    from stages.lte.utd import _term_bound, _term_cap

    beta = np.radians(np.r_[np.arange(-720.0, 720.0, 0.01), 180.0 * np.arange(-4, 5)])
    for kl in (0.01, 1.0, 300.0, 1e6):
        c = np.sqrt(2 * np.pi * kl)
        for sign in (1, -1):
            arg = (np.pi + sign * beta) / (2 * n)
            term = np.array([_term_bound(x, b, sign, n, kl)
                             for x, b in zip(arg, beta, strict=True)])
            cap = np.array([_term_cap(x, n, c) for x in arg])
            assert (term <= cap * (1 + 1e-9)).all(), (kl, sign)
            on = np.abs(np.sin(arg)) < 1e-9
            np.testing.assert_allclose(term[on], cap[on], rtol=1e-12)


def test_the_screen_decides_as_the_exact_bound():
    """:func:`stages.lte.utd.gain_clears` says exactly whether :func:`gain_bound` reaches the
    floor, for 20,000 random paths over a 90° wedge (ends 1 m – 3 km away, anywhere in its
    exterior, oblique) at floors through the bounds' own range."""
    from stages.lte.utd import gain_bound, gain_clears

    wedge, rng = _square_wedge(), np.random.default_rng(7)
    m = 20_000
    idx = np.zeros(m, int)
    ends = [rng.uniform(0.0, 1.5 * np.pi, m), rng.uniform(0.0, 1.5 * np.pi, m)]
    src = 10 ** rng.uniform(0, 3.5, m)[:, None] * wedge.direction(idx, ends[0]) \
        + rng.uniform(-50, 50, m)[:, None] * wedge.e
    dst = 10 ** rng.uniform(0, 3.5, m)[:, None] * wedge.direction(idx, ends[1]) \
        + rng.uniform(-50, 50, m)[:, None] * wedge.e
    d = np.zeros(3)
    bound = np.array([gain_bound(a, b, *d, 0, wedge.e, wedge.t0, wedge.n0, wedge.n, K)
                      for a, b in zip(src, dst, strict=True)])
    for floor in np.quantile(bound, [0.05, 0.5, 0.95]):
        clears = np.array([gain_clears(a, b, *d, 0, wedge.e, wedge.t0, wedge.n0, wedge.n, K,
                                       floor) for a, b in zip(src, dst, strict=True)])
        np.testing.assert_array_equal(clears, bound >= floor)


def _square_wedge() -> Wedges:
    """A 90° concrete wedge along y at the origin: 0-face the roof (z = 0, x < 0), n-face the
    wall (x = 0, z < 0)."""
    return Wedges(a_m=np.array([[0.0, -100, 0]]), b_m=np.array([[0.0, 100, 0]]),
                  e=np.array([[0.0, 1.0, 0]]), t0=np.array([[-1.0, 0, 0]]),
                  n0=np.array([[0.0, 0, 1]]), nn=np.array([[1.0, 0, 0]]), n=np.array([1.5]),
                  quad_offsets=np.zeros(1, int), quad_wedges=np.zeros(0, int))


def test_square_wedge_frame_is_consistent():
    w = _square_wedge()
    np.testing.assert_allclose(np.cross(w.t0, w.n0), w.e)  # ê = t̂0 × n̂0
    tn = np.cos(1.5 * np.pi) * w.t0 + np.sin(1.5 * np.pi) * w.n0  # direction(nπ) = n-face
    np.testing.assert_allclose(tn, [[0.0, 0.0, -1.0]], atol=1e-12)

@pytest.mark.parametrize("phi_p_deg", [30.0, 100.0])
def test_oblique_incidence_is_the_exact_wedge_series_at_the_transverse_wavenumber(phi_p_deg):
    """A plane wave at β0 = 53° to the edge of a perfectly conducting 90° wedge: the problem
    separates, so the field along the edge (soft) and the magnetic field along it (hard) are
    the exact 2D series at k sin β0, ρ = s sin β0, times the phase e^{−jk cos β0 z} along the
    edge. Checks the 1/sin β0 of D, L = s sin²β0 and the edge-fixed unit vectors."""
    w, idx = _square_wedge(), np.zeros(1, int)
    cos_b, sin_b = 0.6, 0.8
    phi_p, s, n = np.radians(phi_p_deg), 10.0, 1.5

    def direction(phi):  # from the edge, on the Keller cone
        return sin_b * (np.cos(phi) * w.t0[0] + np.sin(phi) * w.n0[0]) + cos_b * w.e[0]

    k_in = -direction(phi_p) + 2 * cos_b * w.e[0]  # arrives from φ′, moving along +ê
    e_inc = np.cross(k_in, [0.3, 0.5, 0.8]).astype(complex)
    e_inc /= np.linalg.norm(e_inc)
    pec = lambda c: (np.full(len(c), -1.0), np.full(len(c), 1.0))  # noqa: E731
    for phi in np.radians(np.arange(15.0, 270.0, 10.0)):
        k_out = direction(phi)
        e_d = diffract_field(e_inc[None], k_in[None], k_out[None], w, idx, np.array([1e12]),
                             np.array([s]), K, pec)[0] * np.exp(-1j * K * s) / np.sqrt(s)
        along = np.exp(-1j * K * cos_b * s * cos_b)  # phase of the observer's z = s cos β0
        for got, amp, hard in ((e_d @ w.e[0], e_inc @ w.e[0], False),
                               (np.cross(k_out, e_d) @ w.e[0], np.cross(k_in, e_inc) @ w.e[0],
                                True)):
            exact = amp * along * wedge_scattered_field(phi, phi_p, n, K * sin_b * s * sin_b,
                                                        hard)
            assert abs(got - exact) <= 0.02 * abs(exact) + 1e-4 * abs(amp), (
                phi_p_deg, np.degrees(phi), hard)


@pytest.mark.parametrize("pol", [np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])])
def test_total_field_is_continuous_across_the_shadow_boundary(pol):
    """GO field + UTD field of a concrete 90° wedge, just lit and just shadowed: equal."""
    w = _square_wedge()
    eta = relative_permittivity(F_HZ)
    src = np.array([-300.0, 0.0, 40.0])
    k_in = -src / np.linalg.norm(src)
    s_prime = np.linalg.norm(src)
    field_in = pol - (pol @ k_in) * k_in  # transverse incident field
    totals = []
    for delta in (-1e-6, 1e-6):  # rotate the observer about the edge past the boundary
        c, s_ = np.cos(delta), np.sin(delta)
        k_out = np.array([k_in[0] * c - k_in[2] * s_, 0.0, k_in[0] * s_ + k_in[2] * c])
        s = 200.0
        e_d = diffract_field(field_in[None].astype(complex), k_in[None], k_out[None], w,
                             np.zeros(1, int), np.array([s_prime]), np.array([s]), K,
                             lambda cos: fresnel_coefficients(cos, eta))[0]
        e_d = e_d * np.sqrt(s_prime / (s * (s + s_prime))) * np.exp(-1j * K * s)
        lit = delta > 0  # rotating up, away from the wall face, leaves the shadow
        go = field_in * np.exp(-1j * K * s) * s_prime / (s + s_prime) if lit else 0
        totals.append(go + e_d)
    np.testing.assert_allclose(totals[0], totals[1], rtol=1e-3, atol=1e-6)


def test_polarimetric_reflection_reduces_to_te_and_tm():
    eta = relative_permittivity(F_HZ)
    k_in = np.array([[np.cos(0.4), np.sin(0.4), 0.0]])  # horizontal, onto the wall x = const
    wall = np.array([[-1.0, 0.0, 0.0]])
    vertical = np.array([[0.0, 0.0, 1.0]], complex)  # E ⊥ plane of incidence: TE
    out, _ = reflect_field(vertical, k_in, wall, eta)
    te, tm = fresnel_coefficients(np.cos(0.4), eta)
    np.testing.assert_allclose(out[0], te * vertical[0], atol=1e-12)
    # a descending ray onto the ground with E in the plane of incidence: TM, |E_r| = |Γ_TM|
    k_g = np.array([[np.cos(0.3), 0.0, -np.sin(0.3)]])
    e_p = np.array([[np.sin(0.3), 0.0, np.cos(0.3)]], complex)
    out, k_r = reflect_field(e_p, k_g, np.array([[0.0, 0.0, 1.0]]), eta)
    tm_g = fresnel_coefficients(np.sin(0.3), eta)[1]
    assert np.linalg.norm(out[0]) == pytest.approx(abs(tm_g), rel=1e-12)
    assert abs(out[0] @ k_r[0]) < 1e-12  # still transverse
    # perfect conductor at normal incidence reverses the field whatever its polarisation
    out, _ = reflect_field(np.array([[0.3, 0.7j, 0.0]]), np.array([[0.0, 0.0, -1.0]]),
                           np.array([[0.0, 0.0, 1.0]]), 1e12 - 1e12j)
    np.testing.assert_allclose(out[0], [-0.3, -0.7j, 0.0], atol=1e-5)


def test_utd_is_reciprocal_for_a_perfect_conductor():
    rng = np.random.default_rng(3)
    n = rng.uniform(1.2, 2.0, 50)
    phi, phi_p = rng.uniform(0.05, 1, (2, 50)) * n * np.pi
    args = (np.ones(50), n, rng.uniform(5, 500, 50), K, -1.0, 1.0, -1.0, 1.0)
    np.testing.assert_allclose(utd_coefficients(phi, phi_p, *args),
                               utd_coefficients(phi_p, phi, *args), rtol=1e-9)


def _reciprocal_pairs(scene, geometry, a, b):
    """The paths a → b and b → a, each paired with the reverse path of the same interactions
    (label read backwards, delay within 1 mm, same interaction points in reverse order)."""
    ab = propagation_paths(scene, a, b[None], F_HZ, geometry=geometry)[0]
    ba = propagation_paths(scene, b, a[None], F_HZ, geometry=geometry)[0]
    pairs = []
    for i, label in enumerate(ab.label.astype(str)):
        n = len(label) if label != "L" else 0
        same = [j for j in np.flatnonzero(ba.label.astype(str) == label[::-1])
                if abs(ab.delay_s[i] - ba.delay_s[j]) * C_M_S < 1e-3
                and np.allclose(ab.points_m[i][:n], ba.points_m[j][:n][::-1], atol=1e-6)]
        pairs.append(same)
    return ab, ba, pairs


@pytest.mark.parametrize("city", ["two blocks", "street grid"])
def test_channel_is_reciprocal(city):
    """Lorentz reciprocity (isotropic V antennas at both ends, reciprocal materials): swapping
    the ends keeps every path — its delay, interaction points (in reverse order) and complex
    gain — specular and diffracted alike, concrete wedges included (each face's Fresnel
    coefficient taken at both rays' angles; Luebbers' choice of one ray per face moves them
    by up to 42 dB on the validation patches)."""
    if city == "two blocks":
        scene = scene_from_footprints([shapely.box(20, -300, 21, 300),
                                       shapely.box(-40, -20, -10, 10)], [40.0, 25.0])
        ends = [(np.array([-100.0, -150.0, 3.0]), np.array([5.0, 60.0, 2.0]))]
    else:
        xs = ((0, 25), (32, 55), (62, 90), (97, 120))
        boxes = [shapely.box(x0, y0, x1, y0 + 20) for y0 in (0, 36, 72) for x0, x1 in xs]
        scene = scene_from_footprints(boxes, [18.0, 31.0, 12.0, 24.0, 15.0, 40.0, 22.0, 9.0,
                                              27.0, 14.0, 33.0, 20.0])
        tx = np.array([58.5, 28.0, 45.0])
        ends = [(tx, np.array([x, y, 1.5])) for x, y in ((10, 28), (80, 64), (115, 28))]
    geometry = SceneGeometry(scene)
    diffracted = 0
    for a, b in ends:
        ab, ba, pairs = _reciprocal_pairs(scene, geometry, a, b)
        assert len(ab.delay_s) == len(ba.delay_s) >= 4
        for i, same in enumerate(pairs):
            assert same, f"{ab.label[i]} at {ab.delay_s[i] * C_M_S:.3f} m has no reverse path"
            # coincident wedges can carry two paths of one delay: the gain matches one of them
            assert min(abs(ab.gain[i] - ba.gain[j]) for j in same) <= 1e-9 * abs(ab.gain[i])
        diffracted += int(np.sum(np.char.find(ab.label.astype(str), "D") >= 0))
    assert diffracted >= 3


# --------------------------------------------------------------------------- over the roofs

def test_taut_string_and_two_screen_delay():
    scene = scene_from_footprints([shapely.box(300, -50, 310, 50), shapely.box(600, -50, 610, 50)],
                                  [25.0, 18.0])
    tx, rx = np.array([0.0, 0.0, 12.0]), np.array([[1000.0, 0.0, 1.5]])
    geometry = SceneGeometry(scene)
    over = rooftop_paths(geometry.roofs, tx, rx, F_HZ)
    # the string: tx → both roof edges of screen 1 (x = 300, 310; 25 m) → far edge of
    # screen 2 (x = 610, 18 m) → rx; the near edge of screen 2 lies under it
    corners = np.array([[0.0, 12.0], [300.0, 25.0], [310.0, 25.0], [610.0, 18.0],
                        [1000.0, 1.5]])
    expect = np.hypot(*np.diff(corners, axis=0).T).sum()
    assert over.label.tolist() == ["DDD"]
    assert over.length_m[0] == pytest.approx(expect, abs=1e-3)
    d = np.array([0.0, 300, 310, 600, 610, 1000])
    z = np.array([12.0, 25, 25, 18, 18, 1.5])
    assert taut_string(d, z).tolist() == [0, 1, 2, 4, 5]
    # the loss: Vogler's over the string's three edges and the one under it, 0.233 m below
    # the string 290 m and 10 m from its neighbours: ν = −0.233 √(2·300/(λ·290·10)) = −0.28,
    # inside the first Fresnel zone (its geometry is the string's; without it: 0.8 dB less)
    hull = [0, 1, 2, 4, 5]
    chord = 25.0 - 7.0 * 290.0 / 300.0
    nu = -(chord - 18.0) * np.sqrt(2 * 300.0 / (LAMBDA * 290.0 * 10.0))
    assert nu == pytest.approx(-0.28, abs=0.01) and nu > NU_COMPANION
    assert over.loss_db[0] == pytest.approx(vogler_loss_db(d, z, LAMBDA), abs=1e-12)
    assert over.loss_db[0] > vogler_loss_db(d[hull], z[hull], LAMBDA) + 0.5
    bare = rooftop_paths(geometry.roofs, tx, rx, F_HZ, max_fresnel_edges=0)
    assert bare.loss_db[0] == pytest.approx(vogler_loss_db(d[hull], z[hull], LAMBDA),
                                            abs=1e-12)
    # gain: Friis over the string's length × the loss × the V–V projection of the first and
    # last legs (cos of the angle between them, both in the vertical plane) × the knife-edge
    # phase e^{−jπ/4} per edge
    a, b = np.arctan(13.0 / 300.0), np.arctan(16.5 / 390.0)
    want = (LAMBDA / (4 * np.pi * expect) * 10 ** (-over.loss_db[0] / 20) * np.cos(a + b)
            * np.exp(-2j * np.pi * expect / LAMBDA - 3j * np.pi / 4))
    assert abs(over.gain[0] - want) < 1e-6 * abs(want)
    assert over.node.tolist() == [0] and over.points_m.shape == (1, 3, 3)
    assert len(rooftop_paths(geometry.roofs, tx, rx, F_HZ, max_diffractions=2).node) == 0
    assert len(rooftop_paths(geometry.roofs, tx, rx, F_HZ, max_diffractions=3).node) == 1
    # two receivers at once: each path its own legs (the same gain for the same receiver);
    # H–H: the φ̂ vectors of the legs are antiparallel (−1, the convention of every H–H path)
    pair = rooftop_paths(geometry.roofs, tx, np.vstack([rx, [[1000.0, 3.0, 1.5]]]), F_HZ)
    assert pair.node.tolist() == [0, 1] and pair.gain[0] == pytest.approx(over.gain[0])
    hh = rooftop_paths(geometry.roofs, tx, rx, F_HZ, tx_polarization="H", rx_polarization="H")
    assert hh.gain[0] / over.gain[0] == pytest.approx(-1 / np.cos(a + b), rel=1e-9)
    np.testing.assert_allclose(over.points_m[0][:, [0, 2]], corners[1:4], atol=1e-6)


def test_rows_of_equal_roofs_count_every_edge_under_the_string():
    """Two to four equal blocks (10 m deep, 50 m apart, 20 m tall) seen at grazing from a
    transmitter 19 m up, a street receiver 25 m past the last: the string touches the first
    and the last roof edge, every other one lies on it (ν = 0); the loss is Vogler's over all
    of them (Walfisch–Bertoni's regime), not over the two the string touches."""
    for n in (2, 3, 4):
        xs = 100.0 + 50.0 * np.arange(n)
        scene = scene_from_footprints([shapely.box(x, -200, x + 10, 200) for x in xs],
                                      [20.0] * n)
        tx, rx = np.array([0.0, 0.0, 19.0]), np.array([[xs[-1] + 35.0, 0.0, 1.5]])
        over = rooftop_paths(SceneGeometry(scene).roofs, tx, rx, F_HZ)
        d = np.r_[0.0, np.ravel([[x, x + 10.0] for x in xs]), rx[0, 0]]
        z = np.r_[19.0, np.full(2 * n, 20.0), 1.5]
        assert over.label.tolist() == ["DD"]
        assert over.loss_db[0] == pytest.approx(vogler_loss_db(d, z, LAMBDA), abs=1e-9)
        two = vogler_loss_db(d[[0, 1, -2, -1]], z[[0, 1, -2, -1]], LAMBDA)
        assert over.loss_db[0] > two + 3.0


def test_edges_under_a_string_stay_within_the_series_reach():
    """Two low roofs under a string between two towers (40 m, 600 m apart): 39.3 m over
    395–403 m and 39.0 m over 404–412 m, all four edges inside the first Fresnel zone of the
    string's segment (ν from −0.22 to −0.31), and the towers' inner corners on it (ν = 0). The
    edge at 404 m, 1 m past one 0.3 m higher, is lit far beyond Vogler's series (|β| ≈ 1.3),
    and without it the one at 412 m is just past it (|β| = 0.51 between 403 and 700 m): both
    are left out, every lit edge the loss counts has |β| ≤ 0.5 (checked here from the path's
    profile), and the loss is reciprocal."""
    boxes = [shapely.box(100, -100, 110, 100), shapely.box(700, -100, 710, 100),
             shapely.box(395, -100, 403, 100), shapely.box(404, -100, 412, 100)]
    roofs = SceneGeometry(scene_from_footprints(boxes, [40.0, 40.0, 39.3, 39.0])).roofs
    a, b = np.array([0.0, 0.0, 30.0]), np.array([800.0, 0.0, 1.5])
    (g,) = rooftop_groups(roofs, a, b[None], wavelength_m=LAMBDA)
    d_all = np.r_[g.profile_m[0, :, 0], g.fresnel_m[0, :, 0]]
    order = np.argsort(d_all)
    d, z = d_all[order], np.r_[g.profile_m[0, :, 1], g.fresnel_m[0, :, 1]][order]
    np.testing.assert_allclose(g.fresnel_m[0, :, 0], [110.0, 395.0, 403.0, 700.0])
    r = np.diff(d)
    theta = np.arctan(np.diff(z)[:-1] / r[:-1]) - np.arctan(np.diff(z)[1:] / r[1:])
    beta = np.abs(theta) * np.sqrt(K * r[:-1] * r[1:] / (2 * (r[:-1] + r[1:])))
    assert np.all(beta[theta < 0] <= 0.5)
    ab, ba = rooftop_paths(roofs, a, b[None], F_HZ), rooftop_paths(roofs, b, a[None], F_HZ)
    assert np.isfinite(ab.loss_db[0]) and ba.loss_db[0] == pytest.approx(ab.loss_db[0],
                                                                         abs=1e-9)


def test_rooftop_path_is_reciprocal():
    """Swapping the ends of a three-edge string keeps its length, its loss and its gain."""
    scene = scene_from_footprints([shapely.box(300, -50, 310, 50), shapely.box(600, -50, 610, 50)],
                                  [25.0, 18.0])
    a, b = np.array([0.0, 0.0, 12.0]), np.array([1000.0, 0.0, 1.5])
    roofs = SceneGeometry(scene).roofs
    ab, ba = rooftop_paths(roofs, a, b[None], F_HZ), rooftop_paths(roofs, b, a[None], F_HZ)
    assert ab.label.tolist() == ba.label.tolist() == ["DDD"]
    assert ba.length_m[0] == pytest.approx(ab.length_m[0], abs=1e-9)
    assert ba.loss_db[0] == pytest.approx(ab.loss_db[0], abs=1e-9)
    assert abs(ba.gain[0]) == pytest.approx(abs(ab.gain[0]), rel=1e-9)


def test_line_of_sight_gets_no_rooftop_path():
    scene = scene_from_footprints([shapely.box(300, -50, 310, 50)], [10.0])
    geometry = SceneGeometry(scene)
    over = rooftop_paths(geometry.roofs, np.array([0.0, 0.0, 30.0]),
                         np.array([[1000.0, 0.0, 20.0]]), F_HZ, first_order=False)
    assert len(over.node) == 0 and over.node.dtype.kind == "i"  # an index into the receivers
    assert over.gain.shape == (0,) and over.points_m.shape[0] == 0


def test_single_edge_bullington_is_the_knife_edge():
    d, z = np.array([0.0, 400.0, 1000.0]), np.array([10.0, 30.0, 1.5])
    h = z[1] - (z[0] + (z[2] - z[0]) * 0.4)
    j = knife_edge_loss_db(fresnel_parameter(h, 400.0, 600.0, LAMBDA))
    # one edge: the equivalent edge is that edge; P.526's correction adds its 10 + 0.02 d term
    assert bullington_loss_db(d, z, LAMBDA) == pytest.approx(j + (1 - np.exp(-j / 6)) * 10.02)
    # J(ν) itself: ITU-R P.526-15 eq. 31 values (ν = 0 → 6.0 dB, ν = 1 → 13.9 dB)
    assert knife_edge_loss_db(0.0) == pytest.approx(6.03, abs=0.01)
    assert knife_edge_loss_db(1.0) == pytest.approx(13.93, abs=0.02)


def _ep_and_deygout(d, z):
    """Epstein–Peterson and Deygout losses of a profile, written out independently."""
    ep = sum(knife_edge_loss_db(fresnel_parameter(
        z[i] - (z[i - 1] + (z[i + 1] - z[i - 1]) * (d[i] - d[i - 1]) / (d[i + 1] - d[i - 1])),
        d[i] - d[i - 1], d[i + 1] - d[i], LAMBDA)) for i in range(1, len(d) - 1))

    def dey(i, j):
        if j - i < 2:
            return 0.0
        mid = np.arange(i + 1, j)
        nu = fresnel_parameter(z[mid] - (z[i] + (z[j] - z[i]) * (d[mid] - d[i]) / (d[j] - d[i])),
                               d[mid] - d[i], d[j] - d[mid], LAMBDA)
        m = mid[np.argmax(nu)]
        return float(knife_edge_loss_db(nu.max())) + dey(i, m) + dey(m, j)

    return float(ep), dey(0, len(d) - 1)


def test_two_equal_screens_lie_in_the_epstein_peterson_deygout_bracket():
    d, z = np.array([0.0, 400, 600, 1000]), np.array([10.0, 20, 20, 10])
    ep, dey = _ep_and_deygout(d, z)
    assert ep < bullington_loss_db(d, z, LAMBDA) < dey


def test_near_walls_and_wedges_equals_brute_force():
    """The wall–wedge relation against every pair by its definition (plan gap between the
    bounding circles of the wall base and the edge below the radius); both CSRs one relation."""
    boxes = [shapely.box(x, y, x + 12, y + 8) for x in range(0, 120, 30) for y in (0, 40)]
    geometry = SceneGeometry(scene_from_footprints(boxes, [10.0 + 2 * k for k in range(8)]))
    planes, wedges = geometry.planes, geometry.wedges
    n_walls = len(wedges.quad_offsets) - 1
    wall_mid = 0.5 * (planes.p[:n_walls] + planes.q[:n_walls])
    wall_half = 0.5 * np.linalg.norm(planes.q[:n_walls] - planes.p[:n_walls], axis=1)
    edge_mid = 0.5 * (wedges.a_m + wedges.b_m)[:, :2]
    edge_half = 0.5 * np.linalg.norm((wedges.b_m - wedges.a_m)[:, :2], axis=1)
    for radius in (5.0, 35.0):
        expect = {(i, w) for i in range(n_walls) for w in range(len(wedges))
                  if np.linalg.norm(wall_mid[i] - edge_mid[w]) - wall_half[i] - edge_half[w]
                  < radius}
        w_off, w_ids, e_off, e_ids = near_walls_and_wedges(planes, wedges, radius)
        by_wall = {(i, int(w)) for i in range(n_walls) for w in w_ids[w_off[i]:w_off[i + 1]]}
        by_wedge = {(int(i), w) for w in range(len(wedges)) for i in e_ids[e_off[w]:e_off[w + 1]]}
        assert by_wall == expect == by_wedge and 0 < len(expect) < n_walls * len(wedges)
    assert len(near_walls_and_wedges(planes, wedges, 0.0)[1]) == 0
    pairs = np.array(sorted(expect))  # the seen pairs alone: as given, or repeated and shuffled
    twice = np.concatenate([pairs, pairs])[np.random.default_rng(0).permutation(2 * len(pairs))]
    for seen in ((pairs[:, 0], pairs[:, 1]), (twice[:, 0], twice[:, 1])):
        w_off, w_ids, _, _ = near_walls_and_wedges(planes, wedges, 0.0, seen)
        assert {(i, int(w)) for i in range(n_walls) for w in w_ids[w_off[i]:w_off[i + 1]]} \
            == expect


@pytest.mark.parametrize(("radius_m", "view_rays", "mirror_grid"),
                         [(120.0, 0, 0), (0.0, 1000, 0), (0.0, 0, 6)])
def test_near_view_and_mirror_rules_add_to_the_seen_and_lit_paths(radius_m, view_rays,
                                                                  mirror_grid):
    """WD/DW with the near rule (walls and edges within a radius), the view rule (walls an
    edge sees) or the mirror rule (edges seen in a wall's mirror) keep every path of the
    seen-and-lit rule alone (seen walls from the fan and over the skyline, no edges in sight),
    and add to them."""
    boxes = [shapely.box(-25, -300, -10, 300), shapely.box(10, -300, 25, -20),
             shapely.box(10, 0, 25, 300), shapely.box(-60, -60, -40, -40)]
    scene = scene_from_footprints(boxes, [20.0, 24.0, 30.0, 28.0])
    tx = np.array([40.0, -10.0, 3.0])  # in the side street: it lights the gap's walls
    rx = np.array([[0.0, y, 1.5] for y in (-120.0, -10.0, 60.0)])
    no_sight = (np.zeros(len(rx) + 1, np.int64), np.zeros(0, np.int64))
    alone, more = (
        [sorted(np.round(p.delay_s[np.isin(p.label, ["WD", "DW"])] * 1e9, 4)) for p in
         propagation_paths(scene, tx, rx, F_HZ, threshold_db=-200, geometry=geometry,
                           seen=walls_seen(scene, geometry.quads, rx),
                           edges_in_sight=no_sight)]
        for geometry in (SceneGeometry(scene, ChannelSettings(wall_edge_radius_m=0.0,
                                                              wall_edge_view_rays=0,
                                                              mirror_grid=0)),
                         SceneGeometry(scene, ChannelSettings(wall_edge_radius_m=radius_m,
                                                      wall_edge_view_rays=view_rays,
                                                      mirror_grid=mirror_grid))))
    for few, many in zip(alone, more, strict=True):
        assert set(few) <= set(many)
    assert sum(map(len, more)) > sum(map(len, alone)) > 0


def test_wd_pairs_narrowed_per_transmitter_leave_the_wall_edge_paths_unchanged():
    """The WD candidates dropped once per transmitter (:func:`walls_crossable`, near and mirror
    pairs) are those the kernel drops receiver by receiver: down a street with a mast in a
    side street (the near, view and mirror rules on), the WD/DW paths from the narrowed and the
    full relations are the same, in the same order, and the narrowing drops most pairs."""
    boxes = [shapely.box(-25, -300, -10, 300), shapely.box(10, -300, 25, -20),
             shapely.box(10, 0, 25, 300), shapely.box(-60, -60, -40, -40)]
    scene = scene_from_footprints(boxes, [20.0, 24.0, 30.0, 28.0])
    geometry = SceneGeometry(scene, ChannelSettings(wall_edge_radius_m=80.0, mirror_grid=6))
    g = geometry
    tx = np.array([40.0, -10.0, 3.0])
    rx = np.array([[0.0, y, 1.5] for y in np.linspace(-150.0, 150.0, 31)])
    lit, lit_wedges = lit_from(scene, geometry, tx, 20_000)
    seen = walls_seen(scene, g.quads, rx)
    lit_mask = np.zeros(len(g.planes.offset), bool)
    lit_mask[lit] = True
    wd_full = walls_mirroring_edges(scene, g.quads, g.wedges, tx, lit, 6)
    wd_narrow = walls_crossable(tx, g.planes, g.wedges, wd_full, lit_mask)
    full = lit_relations(g.planes, g.wedges, lit, lit_wedges, g.near)
    narrow = lit_relations(g.planes, g.wedges, lit, lit_wedges, g.near, tx)
    dw = (np.zeros(len(seen[1]) + 1, np.int64), np.zeros(0, np.int64))
    out = [wall_edge_paths(tx, rx, g.wedges, g.planes, seen, lit, lit_wedges, g.near,
                           (*dw, *wd), relations=rel)
           for rel, wd in ((full, wd_full), (narrow, wd_narrow))]
    assert len(out[0][0]) > 100  # WD paths, most by the near and mirror rules
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a.node, b.node)
        np.testing.assert_array_equal(a.wedge, b.wedge)
        np.testing.assert_array_equal(a.points_m, b.points_m)
    assert len(narrow[2][3]) < 0.5 * len(full[2][3])
    assert len(wd_narrow[1]) < len(wd_full[1])


def _wedge_set(w):
    """The wedges as a set of rounded (start, end) point pairs, direction ignored."""
    return {tuple(sorted((tuple(np.round(a, 6)), tuple(np.round(b, 6)))))
            for a, b in zip(w.a_m, w.b_m, strict=True)}


def _box_edges(x0, y0, x1, y1, z0, z1, base=False):
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    out = {tuple(sorted(((x, y, z0), (x, y, z1)))) for x, y in corners}
    for (xa, ya), (xb, yb) in zip(corners, corners[1:] + corners[:1], strict=True):
        out.add(tuple(sorted(((xa, ya, z1), (xb, yb, z1)))))
        if base:
            out.add(tuple(sorted(((xa, ya, z0), (xb, yb, z0)))))
    return {tuple(tuple(float(c) for c in p) for p in e) for e in out}


def test_wedges_of_a_box_an_l_and_a_raised_block():
    """The convex edges shared by two faces of different planes: a box's 4 corners and 4 roof
    edges (exterior angle 270°, n = 1.5); an L's reflex corner is no wedge; a block raised 5 m
    adds its 4 base edges, unless the ground under it is at 5 m (its floor then rests on it).
    Each wedge's frame is right-handed (ê = t0 × n0) and ê runs from a to b; each wall quad lists
    the wedges on its outline."""
    from stages.lte import WallQuads, Wedges

    box = scene_from_footprints([shapely.box(0, 0, 10, 20)], [15.0])
    quads = WallQuads.from_scene(box)
    w = Wedges.from_scene(box, quads.of_triangle)
    assert _wedge_set(w) == _box_edges(0, 0, 10, 20, 0.0, 15.0)
    np.testing.assert_allclose(w.n, 1.5, atol=1e-12)
    np.testing.assert_allclose(np.cross(w.t0, w.n0), w.e, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", w.b_m - w.a_m, w.e), w.length_m,
                               rtol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", w.nn, w.n0), 0.0, atol=1e-12)
    assert len(w.quad_offsets) == len(quads.p) + 1 and w.quad_offsets[0] == 0
    for q in range(len(quads.p)):
        on = w.quad_wedges[w.quad_offsets[q]:w.quad_offsets[q + 1]]
        seg = shapely.LineString([quads.p[q], quads.q[q]])
        touching = [k for k in range(len(w))
                    if seg.distance(shapely.Point(w.a_m[k][:2])) < 1e-9
                    and seg.distance(shapely.Point(w.b_m[k][:2])) < 1e-9]
        assert sorted(on.tolist()) == touching, q  # 2 corners and the roof edge
    ell = shapely.Polygon([(0, 0), (20, 0), (20, 10), (10, 10), (10, 20), (0, 20)])
    scene = scene_from_footprints([ell], [12.0])
    w = Wedges.from_scene(scene, WallQuads.from_scene(scene).of_triangle)
    vertical = {tuple(np.round(a[:2], 6)) for a, b in zip(w.a_m, w.b_m, strict=True)
                if abs(a[2] - b[2]) > 1}
    assert vertical == {(0.0, 0.0), (20.0, 0.0), (20.0, 10.0), (10.0, 20.0), (0.0, 20.0)}
    assert len(w) == 5 + 6
    raised = scene_from_footprints([shapely.box(0, 0, 10, 20)], [15.0], base_m=[5.0])
    rq = WallQuads.from_scene(raised)
    assert _wedge_set(Wedges.from_scene(raised, rq.of_triangle)) == _box_edges(
        0, 0, 10, 20, 5.0, 15.0, base=True)
    rests = Wedges.from_scene(raised, rq.of_triangle, lambda xy: np.full(len(xy), 5.0))
    assert _wedge_set(rests) == _box_edges(0, 0, 10, 20, 5.0, 15.0)
    stilts = scene_from_footprints([shapely.box(0, 0, 10, 20)], [15.0], base_m=[0.5])
    assert _wedge_set(Wedges.from_scene(stilts, WallQuads.from_scene(stilts).of_triangle)) \
        == _box_edges(0, 0, 10, 20, 0.5, 15.0, base=True)  # 0.5 m up: it does not rest
    flat = scene_from_footprints([], [])
    empty = Wedges.from_scene(flat, WallQuads.from_scene(flat).of_triangle)
    assert len(empty) == 0 and empty.quad_offsets.tolist() == [0]
    kiosk = scene_from_footprints([shapely.box(0, 0, 0.5, 0.6)], [0.8])  # every edge < 1 m
    small = Wedges.from_scene(kiosk, WallQuads.from_scene(kiosk).of_triangle)
    assert _wedge_set(small) == _box_edges(0, 0, 0.5, 0.6, 0.0, 0.8)
    for w in (small, Wedges.from_scene(scene, WallQuads.from_scene(scene).of_triangle)):
        np.testing.assert_allclose(w.b_m - w.a_m, w.e * w.length_m[:, None], atol=1e-9)


@pytest.mark.parametrize("x_rx", [360.0, 400.0])
def test_roof_edge_path_in_the_deep_shadow_is_near_the_knife_edge(x_rx):
    """A 20 m block 300–320 m from a 60 m transmitter, the receiver low behind it (ν = 7.5 and
    3.2 at the far roof edge): the first-order D path has the exact Fermat length over that
    edge, and its amplitude is free space × the ITU-R P.526 knife-edge loss J(ν) within 2 dB
    (a 90° concrete wedge is not a half-plane: 1.5 and 1.1 dB here)."""
    scene = scene_from_footprints([shapely.box(300, -300, 320, 300)], [20.0])
    tx, rx = np.array([0.0, 0.0, 60.0]), np.array([[x_rx, 0.0, 1.5]])
    paths = propagation_paths(scene, tx, rx, F_HZ)[0]
    d = list(paths.label).index("D")
    s1, s2 = np.hypot(320.0, 40.0), np.hypot(x_rx - 320.0, 18.5)
    assert paths.delay_s[d] * C_M_S == pytest.approx(s1 + s2, abs=1e-6)
    h = 20.0 - (60.0 + (1.5 - 60.0) * 320.0 / x_rx)  # the edge above the tx–rx line
    nu = fresnel_parameter(h, 320.0, x_rx - 320.0, LAMBDA)
    assert nu > 3
    free = LAMBDA / (4 * np.pi * (s1 + s2))
    loss_db = -20 * np.log10(abs(paths.gain[d]) / free)
    assert loss_db == pytest.approx(float(knife_edge_loss_db(nu)), abs=2.0)


def test_subcarrier_sum_is_the_geometric_series():
    """The closed form of Σ_{b<B} e^{−j2π b x/B} against the sum itself, integer x included."""
    from stages.lte.discriminator import _subcarrier_sum

    x = np.concatenate([np.random.default_rng(9).uniform(-40, 40, 200), [0.0, 3.0, -12.0]])
    for n_sub in (12, 600):
        want = np.exp(-2j * np.pi * np.outer(x, np.arange(n_sub)) / n_sub).sum(1)
        np.testing.assert_allclose(_subcarrier_sum(x, n_sub), want, atol=1e-8 * n_sub)


def test_fibonacci_sphere_is_the_golden_spiral():
    """Unit vectors at z_k = 1 − (2k + 1)/n (equal-area bands), azimuth stepping by the golden
    angle π (3 − √5) (mod 2π), centred on the origin."""
    from stages.lte.walls import fibonacci_sphere

    n = 1000
    p = fibonacci_sphere(n)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(p[:, 2], 1 - (2 * np.arange(n) + 1) / n, atol=1e-12)
    step = np.diff(np.unwrap(np.arctan2(p[:, 1], p[:, 0])))
    np.testing.assert_allclose(np.angle(np.exp(1j * (step + np.pi * (3 - 5**0.5)))), 0.0,
                               atol=1e-9)
    assert np.abs(p.mean(0)).max() < 2e-3


def test_cot_f_on_a_boundary_is_the_limit_from_beside_it():
    """cot(arg)·F(x) with x = 2 k L n² (arg − mπ)² (the a of Kouyoumjian–Pathak near the
    boundary): just beside a boundary the product tends to the value the function uses on it,
    n √(2π k L) e^{jπ/4}."""
    from stages.lte.utd import _cot_f

    n, kl = np.array([1.5]), np.array([400.0])
    on = _cot_f(np.array([np.pi]), np.array([0.0]), n, kl)[0]
    assert on == pytest.approx(1.5 * np.sqrt(2 * np.pi * 400.0) * np.exp(1j * np.pi / 4))
    eps = 1e-5
    near = _cot_f(np.array([np.pi + eps]), 2 * kl * n**2 * eps**2, n, kl)[0]
    assert near == pytest.approx(on, rel=1e-3)


CANYON = [shapely.box(-150, 10, 150, 30), shapely.box(-150, -30, 150, -10)]


def test_one_bounce_depth_is_the_two_bounce_channel_less_its_double_bounces():
    """With ``max_reflections = 1`` a street canyon lit from outside gets exactly the paths of
    ``max_reflections = 2`` with at most one bounce: D with a ground or wall bounce (DG, DW)
    included, the lit walls found for them, and no WW, WG or GW."""
    scene = scene_from_footprints(CANYON, [20.0, 25.0])
    tx = np.array([-250.0, 0.0, 30.0])
    rx = np.array([[0.0, 0.0, 1.5], [50.0, 5.0, 1.5], [100.0, -5.0, 1.5]])
    one, two = (propagation_paths(scene, tx, rx, F_HZ, max_reflections=m) for m in (1, 2))
    for p1, p2 in zip(one, two, strict=True):
        bounces = np.array([sum(c in "WG" for c in label) for label in p2.label])
        assert set(p1.label) >= {"DG", "DW"} and max(bounces) == 2
        np.testing.assert_allclose(p1.delay_s, p2.delay_s[bounces <= 1], rtol=1e-12)
        np.testing.assert_allclose(p1.gain, p2.gain[bounces <= 1], rtol=1e-9)


def test_wall_edge_paths_only_with_a_bounce_allowed():
    """The canyon's candidates: D alone without ``with_ground``, though walls and the lit set
    are given; with it, GD/DG and WD/DW as well."""
    scene = scene_from_footprints(CANYON, [20.0, 25.0])
    geometry = SceneGeometry(scene)
    tx, rx = np.array([-250.0, 0.0, 30.0]), np.array([[0.0, 0.0, 1.5], [50.0, 5.0, 1.5]])
    args = (walls_seen_from_points(scene, geometry.quads, rx),)
    extra = (geometry.ground.plane_under(rx[:, :2]), geometry.planes,
             walls_lit_from(scene, geometry.quads, tx, 20_000))
    labels = [{g.label[0] for g in diffraction_paths(tx, rx, geometry.wedges, *args, bounce,
                                                      *extra) if len(g)}
              for bounce in (False, True)]
    assert labels[0] == {"D"} and labels[1] >= {"D", "DG", "DW"}


def test_a_paths_gain_and_validation_points_follow_its_wedge_not_the_wedges_number():
    """The canyon's diffracted paths (D, DG, DW) with the wedge table renumbered — the wedge of
    the first D path becoming number 0 — have the same gains and the same validation points
    (each moved off its own edge)."""
    scene = scene_from_footprints(CANYON, [20.0, 25.0])
    geometry = SceneGeometry(scene)
    tx, rx = np.array([-250.0, 0.0, 30.0]), np.array([[0.0, 0.0, 1.5], [50.0, 5.0, 1.5]])
    groups = [g for g in diffraction_paths(
        tx, rx, geometry.wedges, walls_seen_from_points(scene, geometry.quads, rx), True,
        geometry.ground.plane_under(rx[:, :2]), geometry.planes,
        walls_lit_from(scene, geometry.quads, tx, 20_000)) if len(g)]
    assert {g.label[0] for g in groups} >= {"D", "DG", "DW"}
    w = geometry.wedges
    old_of_new = (np.arange(len(w)) + groups[0].wedge[0, 0]) % len(w)
    new_of_old = np.argsort(old_of_new)
    renumbered = replace(w, **{f: getattr(w, f)[old_of_new]
                               for f in ("a_m", "b_m", "e", "t0", "n0", "nn", "n")},
                         quad_wedges=new_of_old[w.quad_wedges])
    for g in groups:
        g2 = replace(g, wedge=np.where(g.wedge >= 0, new_of_old[np.maximum(g.wedge, 0)], -1))
        np.testing.assert_allclose(path_gain(g2, F_HZ, renumbered), path_gain(g, F_HZ, w),
                                   rtol=1e-12)
        np.testing.assert_allclose(validation_points(g2, renumbered),
                                   validation_points(g, w), atol=1e-12)
    assert (groups[0].wedge[0, 0] != 0) and (new_of_old[groups[0].wedge[0, 0]] == 0)


def _crosses_box(p, q, lo, hi) -> bool:
    """Whether the segment p → q enters the box [lo, hi] shrunk by 1 mm (slab clipping)."""
    lo, hi = np.asarray(lo) + 1e-3, np.asarray(hi) - 1e-3
    d = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - p) / d, (hi - p) / d
    inside = (p > lo) & (p < hi)
    t_in = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1)).max()
    t_out = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1)).min()
    return bool(max(t_in, 0.0) < min(t_out, 1.0))


def test_no_kept_path_runs_through_a_building():
    """Behind the 20 m block of the deep-shadow test, a 30 m one hides the receiver from the
    first block's edges, and a 55 m slab near the mast hides the second block's far roof edge
    from the mast (that edge is still a candidate: the receiver sees its wall). Every kept
    path, diffracted ones checked through their true edge points, stays outside all three
    blocks by slab clipping of each leg: no first-order edge path survives."""
    blocks = [((300, -300, 0), (320, 300, 20)), ((340, -300, 0), (360, 300, 30)),
              ((150, -300, 0), (160, 300, 55))]
    scene = scene_from_footprints([shapely.box(lo[0], lo[1], hi[0], hi[1]) for lo, hi in blocks],
                                  [hi[2] for _, hi in blocks])
    tx, rx = np.array([0.0, 0.0, 60.0]), np.array([[400.0, 0.0, 1.5]])
    geometry = SceneGeometry(scene)
    far_b = np.array([360.0, 0.0, 30.0])
    candidates = diffraction_paths(tx, rx, geometry.wedges,
                                   walls_seen_from_points(scene, geometry.quads, rx), False,
                                   geometry.ground.plane_under(rx[:, :2]))[0]
    assert np.isclose(candidates.points_m[:, 1], far_b, atol=1e-6).all(1).any()
    assert _crosses_box(tx, far_b, *blocks[2])
    without_slab = scene_from_footprints([shapely.box(300, -300, 320, 300),
                                          shapely.box(340, -300, 360, 300)], [20.0, 30.0])
    open_d = propagation_paths(without_slab, tx, rx, F_HZ)[0]
    assert np.isclose(open_d.points_m[open_d.label == "D", 0], far_b, atol=1e-6).all(1).any()
    paths = propagation_paths(scene, tx, rx, F_HZ, geometry=geometry)[0]
    assert "D" not in paths.label  # the slab blocks it
    for label, pts in zip(paths.label, paths.points_m, strict=True):
        route = np.vstack([tx, pts[np.isfinite(pts[:, 0])], rx[0]])
        for a, b in zip(route[:-1], route[1:], strict=True):
            assert not any(_crosses_box(a, b, lo, hi) for lo, hi in blocks), label


@pytest.mark.parametrize("order", ["reversed", "random", "roof edges first and last"])
def test_wedges_do_not_depend_on_how_the_mesh_numbers_its_vertices(order):
    """The box-and-L scene with its vertices renumbered (in the last case two roof edges are
    the first and the last of the sorted edge list): the same wedges, with the same exterior
    angles."""
    scene = scene_from_footprints([shapely.box(0, 0, 10, 20), shapely.Polygon(
        [(30, 0), (60, 0), (60, 10), (40, 10), (40, 30), (30, 30)])], [15.0, 9.0])
    v = len(scene.vertices_m)
    perm = (np.arange(v)[::-1] if order == "reversed"
            else np.random.default_rng(2).permutation(v))  # new vertex i is old perm[i]
    if order.startswith("roof"):
        top = np.flatnonzero(np.isclose(scene.vertices_m[:, 2], 15.0))
        (a, b), (c, d) = top[:2], top[2:4]  # consecutive roof corners: one roof edge each
        rest = [i for i in range(v) if i not in (a, b, c, d)]
        perm = np.array([a, b, *rest, c, d])
    new_of_old = np.argsort(perm)
    renumbered = replace(scene, vertices_m=scene.vertices_m[perm],
                         triangles=new_of_old[scene.triangles].astype(np.int32), _raycasting=None)
    want = Wedges.from_scene(scene, WallQuads.from_scene(scene).of_triangle)
    got = Wedges.from_scene(renumbered, WallQuads.from_scene(renumbered).of_triangle)
    assert _wedge_set(got) == _wedge_set(want) and len(got) == len(want) == 8 + 11
    np.testing.assert_allclose(got.b_m - got.a_m, got.e * got.length_m[:, None], atol=1e-9)
    key = lambda w: np.lexsort(np.round(np.hstack([w.a_m + w.b_m, w.n[:, None]]), 6).T)  # noqa
    np.testing.assert_allclose(got.n[key(got)], want.n[key(want)], atol=1e-12)


def test_bisector_of_the_square_wedge_points_out_over_its_corner():
    np.testing.assert_allclose(_square_wedge().bisector(np.zeros(1, int)),
                               [[np.sqrt(0.5), 0.0, np.sqrt(0.5)]], atol=1e-12)


def test_near_walls_and_wedges_and_csr_subsets_against_brute_force():
    """Pairs whose bounding circles (base segment, edge in plan) are less than r apart, both
    ways, against a double loop; r = 0 gives none; one wall with one edge is a pair; a CSR
    row subset keeps, row by row, the ids asked for."""
    scene = scene_from_footprints([shapely.box(0, 0, 10, 20), shapely.box(40, 0, 50, 10)],
                                  [15.0, 9.0])
    geometry = SceneGeometry(scene)
    planes, w = geometry.planes, geometry.wedges
    n_walls = len(w.quad_offsets) - 1
    mid_q, half_q = 0.5 * (planes.p + planes.q), 0.5 * np.linalg.norm(planes.q - planes.p, axis=1)
    mid_e = 0.5 * (w.a_m + w.b_m)[:, :2]
    half_e = 0.5 * np.linalg.norm((w.b_m - w.a_m)[:, :2], axis=1)
    for r in (0.0, 1.0, 25.0):
        pairs = {(i, j) for i in range(n_walls) for j in range(len(w))
                 if r > 0 and np.linalg.norm(mid_q[i] - mid_e[j]) - half_q[i] - half_e[j] < r}
        wo, we, eo, ew = near_walls_and_wedges(planes, w, r)
        assert len(wo) == n_walls + 1 and len(eo) == len(w) + 1
        assert {(i, int(j)) for i in range(n_walls) for j in we[wo[i]:wo[i + 1]]} == pairs
        assert {(int(i), j) for j in range(len(w)) for i in ew[eo[j]:eo[j + 1]]} == pairs
        assert (len(pairs) > 0) == (r > 0)
    quads = WallQuads(np.array([[0.0, 0.0]]), np.array([[10.0, 0.0]]), np.zeros(1),
                      np.array([5.0]), np.array([[0.0, -1.0]]), np.zeros(1), np.zeros(0, int))
    one = replace(_square_wedge(), quad_offsets=np.array([0, 1]), quad_wedges=np.array([0]))
    assert [a.tolist() for a in near_walls_and_wedges(Planes.from_quads(quads), one, 200.0)] \
        == [[0, 1], [0], [0, 1], [0]]
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 5, 7)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    ids, keep = rng.integers(0, 10, offsets[-1]), rng.uniform(size=10) < 0.5
    got_offsets, got_ids = _csr_subset(offsets, ids, keep)
    rows = [[i for i in ids[a:b] if keep[i]]
            for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
    assert got_offsets.tolist() == [0, *np.cumsum([len(x) for x in rows]).tolist()]
    assert got_ids.tolist() == [i for row in rows for i in row]


def test_validation_points_move_each_edge_point_off_its_edge_and_nothing_else():
    """A DW path over the square wedge: the diffraction point is tested 2 cm out along the
    wedge's exterior bisector (1, 0, 1)/√2; transmitter, bounce point and receiver stay."""
    pts = np.array([[[-50.0, 0.0, 30.0], [0.0, 3.0, 0.0], [40.0, 5.0, -8.0], [20.0, 9.0, -19.0]]])
    group = PathGroup(np.zeros(1, int), pts, np.array([[Interaction.EDGE, Interaction.WALL]]),
                      np.full((1, 2, 3), np.nan), np.array([[0, -1]]))
    want = pts.copy()
    want[0, 1] += VALIDATION_OFFSET_M * np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
    np.testing.assert_allclose(validation_points(group, _square_wedge()), want, atol=1e-12)


def test_edge_then_ground_is_the_edge_path_to_the_receivers_image_times_the_tm_coefficient():
    """A DG path in the plane across a long roof edge (vertical antennas): unfolded, it is the
    D path to the receiver's image in the ground, and the field it carries lies in the plane
    of incidence, so its amplitude is that D path's × |Γ_TM| of concrete at the bounce."""
    scene = scene_from_footprints([shapely.box(300, -300, 320, 300)], [20.0])
    geometry = SceneGeometry(scene)
    tx, rx = np.array([0.0, 0.0, 60.0]), np.array([[400.0, 0.0, 1.5]])
    groups = diffraction_paths(tx, rx, geometry.wedges,
                               walls_seen_from_points(scene, geometry.quads, rx), True,
                               geometry.ground.plane_under(rx[:, :2]))
    dg = next(g for g in groups if len(g) and g.label[0] == "DG")
    far = np.flatnonzero(np.isclose(dg.points_m[:, 1, 0], 320.0))[0]  # over the far edge
    dg = dg.subset([far])
    image = rx * [1, 1, -1]
    d = PathGroup(dg.node, np.stack([tx, dg.points_m[0, 1], image[0]])[None],
                  np.array([[Interaction.EDGE]]), np.full((1, 1, 3), np.nan), dg.wedge[:, :1])
    k = dg.points_m[0, 2] - dg.points_m[0, 1]
    _, gamma_tm = fresnel_coefficients(np.array([abs(k[2]) / np.linalg.norm(k)]),
                                       relative_permittivity(F_HZ))
    assert abs(path_gain(dg, F_HZ, geometry.wedges)[0]) == pytest.approx(
        abs(path_gain(d, F_HZ, geometry.wedges)[0]) * abs(gamma_tm[0]), rel=1e-9)


def test_a_roof_edge_lit_through_its_roof_pairs_with_the_wall_across_the_street():
    """A mast beyond one block of a canyon lights that block's roof but not its canyon-side
    wall: the roof edge over that wall is lit all the same (:func:`lit_from`), so the DW path
    over it and off the opposite wall is found, at the Fermat length through the edge to the
    receiver's image in that wall (x = 10 m)."""
    scene = scene_from_footprints([shapely.box(-25, -300, -10, 300),
                                   shapely.box(10, -300, 25, 300)], [20.0, 24.0])
    geometry = SceneGeometry(scene)
    tx, rx = np.array([-100.0, 0.0, 60.0]), np.array([[0.0, 30.0, 1.5]])
    walls, wedges = lit_from(scene, geometry, tx, 200_000)
    np.testing.assert_array_equal(walls, walls_lit_from(scene, geometry.quads, tx, 200_000))
    east_wall = np.flatnonzero(np.isclose(geometry.quads.p[:, 0], -10.0)
                               & np.isclose(geometry.quads.q[:, 0], -10.0))
    roof_edge = np.flatnonzero(np.isclose(geometry.wedges.a_m[:, 0], -10.0)
                               & np.isclose(geometry.wedges.b_m[:, 0], -10.0)
                               & np.isclose(geometry.wedges.a_m[:, 2], 20.0))
    assert len(east_wall) == len(roof_edge) == 1 and east_wall[0] not in walls
    assert roof_edge[0] in wedges
    image = rx[0] * [-1, 1, 1] + [20.0, 0, 0]
    best = minimize_scalar(lambda y: np.linalg.norm(tx - [-10, y, 20]) +
                           np.linalg.norm(image - [-10, y, 20]), bounds=(-300, 300),
                           method="bounded", options={"xatol": 1e-10})
    paths = propagation_paths(scene, tx, rx, F_HZ, geometry=geometry)[0]
    dw = (paths.label == "DW") & np.isclose(paths.points_m[:, 0, 0], -10.0)
    assert dw.sum() == 1
    assert paths.delay_s[dw][0] * C_M_S == pytest.approx(best.fun, abs=1e-6)
    np.testing.assert_allclose(paths.points_m[dw][0, 0], [-10.0, best.x, 20.0], atol=1e-4)
    walls_only = propagation_paths(scene, tx, rx, F_HZ, geometry=geometry, lit=walls)[0]
    assert not ((walls_only.label == "DW") & np.isclose(walls_only.points_m[:, 0, 0], -10)).any()


def _wall_at(quads, x: float) -> int:
    """The one wall quad whose base lies on the plane x = ``x``."""
    ids = np.flatnonzero(np.isclose(quads.p[:, 0], x) & np.isclose(quads.q[:, 0], x))
    assert len(ids) == 1
    return int(ids[0])


def test_what_a_roof_edge_sees():
    """Three blocks in a row, 24 m, 30 m and 10 m tall, along the x axis: the first block's east
    roof edge sees the second's west wall across the street, not its east wall (facing away),
    nor the third's west wall (lower than the second block, behind it); the second block's
    east roof edge sees the third's west wall."""
    scene = scene_from_footprints([shapely.box(-60, -50, -40, 50), shapely.box(0, -50, 20, 50),
                                   shapely.box(60, -50, 80, 50)], [24.0, 30.0, 10.0])
    geometry = SceneGeometry(scene, ChannelSettings(wall_edge_radius_m=0.0, wall_edge_view_rays=0))
    quads, wedges = geometry.quads, geometry.wedges

    def roof_edge(x, z):
        ids = np.flatnonzero(np.isclose(wedges.a_m[:, 0], x) & np.isclose(wedges.b_m[:, 0], x)
                             & np.isclose(wedges.a_m[:, 2], z) & np.isclose(wedges.b_m[:, 2], z))
        assert len(ids) == 1
        return int(ids[0])

    walls, edges = walls_seen_from_wedges(scene, quads, wedges)
    pairs = set(zip(walls.tolist(), edges.tolist(), strict=True))
    first, second = roof_edge(-40.0, 24.0), roof_edge(20.0, 30.0)
    assert (_wall_at(quads, 0.0), first) in pairs
    assert (_wall_at(quads, 20.0), first) not in pairs
    assert (_wall_at(quads, 60.0), first) not in pairs
    assert (_wall_at(quads, 60.0), second) in pairs
    assert len(walls_seen_from_wedges(scene, quads, wedges, 0)[0]) == 0
    near = near_walls_and_wedges(geometry.planes, wedges, 0.0, (walls, edges))
    for wall, edge in pairs:  # both ways in the CSR
        assert edge in near[1][near[0][wall]:near[0][wall + 1]]
        assert wall in near[3][near[2][edge]:near[2][edge + 1]]
    assert len(near[1]) == len(near[3]) == len(pairs)


def test_a_roof_edge_pairs_with_a_wall_it_sees_across_a_wide_street():
    """DW over a roof edge lit through its roof, off a wall 200 m across the street: 100 m
    blocks lie farther apart than the 60 m near radius, and the edge's own wall faces away from
    the mast, so only the edge's view of the wall pairs them, or the receiver's aimed sight of
    the edge (seen and lit, with a seen and lit wall); the path is at the Fermat length through
    the edge to the receiver's image in the wall (x = 10 m)."""
    scene = scene_from_footprints([shapely.box(-205, -50, -190, 50),
                                   shapely.box(10, -50, 25, 50)], [20.0, 24.0])
    tx, rx = np.array([-280.0, 0.0, 60.0]), np.array([[0.0, 30.0, 1.5]])
    image = rx[0] * [-1, 1, 1] + [20.0, 0, 0]
    best = minimize_scalar(lambda y: np.linalg.norm(tx - [-190, y, 20]) +
                           np.linalg.norm(image - [-190, y, 20]), bounds=(-50, 50),
                           method="bounded", options={"xatol": 1e-10})

    def dw_over_the_edge(view_rays, sight):
        geometry = SceneGeometry(scene, ChannelSettings(wall_edge_radius_m=60.0,
                                                         wall_edge_view_rays=view_rays))
        seen = None if sight else walls_seen(scene, geometry.quads, rx)
        paths = propagation_paths(scene, tx, rx, F_HZ, threshold_db=-200, geometry=geometry,
                                  seen=seen, edges_in_sight=None if sight else
                                  (np.zeros(2, np.int64), np.zeros(0, np.int64)))[0]
        return paths, (paths.label == "DW") & np.isclose(paths.points_m[:, 0, 0], -190.0)

    edge_point = np.array([-190.0, best.x, 20.0])
    bounce = edge_point + (10.0 + 190.0) / (image[0] + 190.0) * (image - edge_point)
    for view_rays, sight in ((1000, False), (0, True)):
        paths, dw = dw_over_the_edge(view_rays, sight)
        assert dw.sum() == 1
        assert paths.delay_s[dw][0] * C_M_S == pytest.approx(best.fun, abs=1e-6)
        np.testing.assert_allclose(paths.points_m[dw][0], [edge_point, bounce], atol=1e-4)
    assert not dw_over_the_edge(0, False)[1].any()


def _over_screens_db(xs_m, tops_m, tx_m, rx_m) -> float:
    """The strongest D path's gain over free space along its unfolded length, dB, behind
    zero-thickness screens (0.1 m footprints) across the x axis (path floor −170 dB)."""
    boxes = [shapely.box(x - 0.05, -300, x + 0.05, 300) for x in xs_m]
    paths = propagation_paths(scene_from_footprints(boxes, tops_m), tx_m, rx_m[None], F_HZ,
                              threshold_db=-170.0)[0]
    d = [i for i, lab in enumerate(paths.label) if lab == "D"]
    assert len(d) >= 1, paths.label
    i = d[int(np.argmax(np.abs(paths.gain[d])))]
    return float(20 * np.log10(abs(paths.gain[i]) * 4 * np.pi * paths.delay_s[i] * C_M_S
                               / LAMBDA))


@pytest.mark.parametrize("top_m", [14.0, 19.0, 26.0])
def test_a_thin_screen_diffracts_as_the_fresnel_knife_edge(top_m):
    """Behind a 0.1 m screen (a knife edge, not two 90° wedges 0.1 m apart) the D path is the
    exact knife edge of Fresnel's integrals (Vogler N = 1) within 0.3 dB: paraxial, 500 m to
    either end."""
    got = _over_screens_db([500.0], [top_m], np.array([0.0, 0.0, 10.0]),
                           np.array([1000.0, 0.0, 10.0]))
    want = -vogler_loss_db(np.array([0.0, 500.0, 1000.0]), np.array([10.0, top_m, 10.0]),
                           LAMBDA)
    assert got == pytest.approx(want, abs=0.3)


def test_a_thin_screen_under_grazing_incidence():
    """The issue's grazing case: tx 35 m, a screen at 800 m (top 28 m), rx 1.5 m at 1.2 km: the
    D path is the Fresnel knife edge within 0.3 dB (as a 0.1 m prism its lit face is the roof,
    at grazing, and the path fell 6 dB short)."""
    tx, rx = np.array([0.0, 0.0, 35.0]), np.array([1200.0, 0.0, 1.5])
    want = -vogler_loss_db(np.array([0.0, 800.0, 1200.0]), np.array([35.0, 28.0, 1.5]), LAMBDA)
    assert _over_screens_db([800.0], [28.0], tx, rx) == pytest.approx(want, abs=0.3)


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_screens_under_a_single_edge_string_attenuate_its_d_path_as_vogler(n):
    """The bench's paraxial rows: n screens from 400 to 800 m, tops sloping 30 → 28 m, tx 35 m,
    rx 1.5 m at 1.2 km. The string touches only the last screen (a single edge: first-order
    UTD); the others lie under it within its first Fresnel zone (ν ≥ −0.40). The D path is
    Vogler's attenuation over every screen within 0.3 dB (it was the last screen's alone: 2.6,
    4.9, 7.3, 10.0 dB optimistic), the same both ways. (The first row is also where the WD
    bound once divided by zero: the transmitter's image as far behind one screen as another's
    edge is in front of it.)"""
    tx, rx = np.array([0.0, 0.0, 35.0]), np.array([1200.0, 0.0, 1.5])
    xs, tops = np.linspace(400.0, 800.0, n), np.linspace(30.0, 28.0, n)
    want = -vogler_loss_db(np.r_[0.0, xs, 1200.0], np.r_[35.0, tops, 1.5], LAMBDA)
    got = _over_screens_db(xs, list(tops), tx, rx)
    assert got == pytest.approx(want, abs=0.3)
    assert _over_screens_db(xs, list(tops), rx, tx) == pytest.approx(got, abs=1e-9)
