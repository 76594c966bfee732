"""Vogler's multiple knife-edge attenuation (stages.lte.vogler) against exact values: the
single knife edge (Fresnel integrals), two edges at grazing incidence in closed form, and the
N-fold integral itself by direct quadrature (bench/references/vogler.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import fresnel

from bench.references.vogler import deygout_db, epstein_peterson_db, vogler_by_quadrature
from stages.lte.vogler import edge_geometry, merged_profile, vogler_attenuation, vogler_loss_db

LAMBDA = 299792458.0 / 2.1e9


@pytest.mark.parametrize("nu", [-2.0, -0.6, 0.0, 0.3, 1.0, 2.4, 8.0])
def test_one_edge_is_the_fresnel_knife_edge(nu):
    """|A| of one edge = |(1 + j)/2 ((½ − C(ν)) − j(½ − S(ν)))| (the Fresnel–Kirchhoff knife
    edge), ν = θ √(2 r1 r2 / (λ (r1 + r2)))."""
    r = np.array([1000.0, 500.0])
    theta = nu / np.sqrt(2 * r[0] * r[1] / (LAMBDA * (r[0] + r[1])))
    s, c = fresnel(nu)
    want = abs((1 + 1j) / 2 * ((0.5 - c) - 1j * (0.5 - s)))
    assert abs(vogler_attenuation(r, np.array([theta]), LAMBDA)) == pytest.approx(want,
                                                                                 rel=1e-9)


@pytest.mark.parametrize("r", [[300.0, 200.0, 500.0], [1e5, 100.0, 100.0], [50.0, 10.0, 50.0]])
def test_two_edges_at_grazing_incidence_in_closed_form(r):
    """Both edges on the line of the terminals: A = 1/4 + arcsin(α)/(2π) (Millington, Hewitt &
    Immirzi 1962; Vogler 1982 §3), α = √(r1 r3 / ((r1 + r2)(r2 + r3)))."""
    r = np.array(r)
    alpha = np.sqrt(r[0] * r[2] / ((r[0] + r[1]) * (r[1] + r[2])))
    assert abs(vogler_attenuation(r, np.zeros(2), LAMBDA)) == pytest.approx(
        0.25 + np.arcsin(alpha) / (2 * np.pi), rel=1e-6)  # the series' truncation, SERIES_TOL


def test_two_and_three_edges_equal_the_integral_by_direct_quadrature():
    rng = np.random.default_rng(7)
    for trial in range(8):
        n = 2 + trial % 2
        r, theta = rng.uniform(20, 800, n + 1), rng.uniform(0.0, 0.05, n)
        got = vogler_attenuation(r, theta, LAMBDA)
        want = vogler_by_quadrature(r, theta, LAMBDA, nodes=120)
        assert abs(got - want) <= 1e-6 * abs(want), (r, theta)


def test_a_lit_edge_within_the_series_reach_equals_the_quadrature_too():
    r, theta = np.array([300.0, 40.0, 200.0]), np.array([-0.004, 0.02])  # |β1| ≈ 0.3
    got, want = vogler_attenuation(r, theta, LAMBDA), vogler_by_quadrature(r, theta, LAMBDA)
    assert abs(got - want) <= 1e-6 * abs(want)
    with pytest.raises(ValueError, match="lit edge"):
        vogler_attenuation(r, np.array([-0.05, 0.02]), LAMBDA)


def test_two_equal_screens_lie_between_epstein_peterson_and_deygout():
    """DESIGN.md §3's check of the over-rooftop loss: two knife edges, between the two
    classical estimates (both written out in bench/references/vogler.py)."""
    d, z = np.array([0.0, 400, 600, 1000]), np.array([10.0, 20, 20, 10])
    loss = vogler_loss_db(d, z, LAMBDA)
    assert epstein_peterson_db(d, z, LAMBDA) < loss < deygout_db(d, z, LAMBDA)


def test_a_batch_of_strings_is_each_string_alone():
    rng = np.random.default_rng(3)
    r, theta = rng.uniform(10, 300, (40, 5)), rng.uniform(0.0, 0.3, (40, 4))
    batch = vogler_attenuation(r, theta, LAMBDA)
    alone = np.array([vogler_attenuation(r[i], theta[i], LAMBDA) for i in range(40)])
    np.testing.assert_allclose(batch, alone, rtol=1e-12)


def test_edge_geometry_of_a_profile():
    r, theta = edge_geometry(np.array([0.0, 400, 1000]), np.array([10.0, 30, 1.5]))
    assert r.tolist() == [400.0, 600.0]
    assert theta[0] == pytest.approx(np.arctan(20 / 400) + np.arctan(28.5 / 600), rel=1e-12)


@pytest.mark.parametrize("span, gap", [(500.0, 0.2), (500.0, 1.0), (500.0, 2.0), (100.0, 0.2),
                                       (100.0, 0.5)])
def test_two_edges_closer_than_the_series_resolves_stay_near_the_quadrature(span, gap):
    """Two edges of one height a gap apart (α up to 0.9996, where 400 terms of the series err
    by up to 6 dB): the product's loss (merged into one edge beyond α = 0.998) is within
    0.7 dB of the direct quadrature, both edges obstructing and nearly grazing."""
    for top in (11.0, 14.0):
        d = np.array([0.0, span - gap / 2, span + gap / 2, 2 * span])
        z = np.array([10.0, top, top, 10.0])
        r, theta = edge_geometry(d, z)
        want = -20 * np.log10(abs(vogler_by_quadrature(r, theta, LAMBDA, nodes=400)))
        assert vogler_loss_db(d, z, LAMBDA) == pytest.approx(want, abs=0.7)


def test_a_merged_pair_is_one_edge_where_its_outer_legs_meet():
    """Edges at (499.9, 14) and (500.1, 14) between terminals at 10 m: one edge at x = 500, at
    the height where the legs into and out of the pair meet; pairs farther apart are kept."""
    d, z = merged_profile(np.array([0.0, 499.9, 500.1, 1000.0]), np.array([10.0, 14, 14, 10]))
    np.testing.assert_allclose(d, [0.0, 500.0, 1000.0])
    np.testing.assert_allclose(z, [10.0, 14.0 + 4.0 / 499.9 * 0.1, 10.0])
    far = (np.array([0.0, 300.0, 310.0, 1000.0]), np.array([10.0, 14, 14, 10]))
    assert len(merged_profile(*far)[0]) == 4


def test_an_edge_lit_beyond_the_series_reach_is_left_out_not_an_error():
    """Under a string from 40 m at 10 m to 40 m at 356 m, an edge 1.4 m under it 0.15 m
    before another 0.5 m under it: the first is lit by θ = −1.41 rad against its neighbours
    (|β| ≈ 2.5, where the series cancels). The loss is the series' over the profile without
    it — the 102k city's lte stage once stopped on such a profile with a ValueError."""
    d = np.array([0.0, 10.0, 320.262, 320.414, 355.911, 405.911])
    z = np.array([20.0, 40.0, 38.577, 39.532, 40.0, 1.5])
    keep = [0, 1, 3, 4, 5]
    r, theta = edge_geometry(d[keep], z[keep])
    want = -20 * np.log10(abs(vogler_attenuation(r, theta, LAMBDA)))
    assert vogler_loss_db(d, z, LAMBDA) == pytest.approx(want, abs=1e-9)
    with pytest.raises(ValueError, match="lit edge"):
        vogler_attenuation(*edge_geometry(d, z), LAMBDA)
