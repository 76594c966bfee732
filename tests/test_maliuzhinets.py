"""The exact impedance-wedge reference (bench/references/maliuzhinets.py) against truths it does
not build on: Maliuzhinets' functional equation, the flat impedance plane (no edge, no
diffracted wave), each face's impedance-plane reflection coefficient as the residue of its pole,
reciprocity, the perfectly conducting wedge's eigenfunction series, and — for the total field
on the steepest-descent paths — the Leontovich condition on both faces."""

from __future__ import annotations

import numpy as np
import pytest

from bench.references.maliuzhinets import (
    face_reflection,
    impedance_wedge_coefficient,
    impedance_wedge_field,
    maliuzhinets_psi,
)
from stages.frames import C_M_S
from stages.lte.reference import wedge_scattered_field
from stages.materials import relative_permittivity

K = 2 * np.pi * 2.1e9 / C_M_S
ETA = 1 / np.sqrt(relative_permittivity(2.1e9))  # concrete's surface impedance (Leontovich)


@pytest.mark.parametrize("big_phi", [0.75 * np.pi, 0.95 * np.pi])
@pytest.mark.parametrize("z", [0.3 + 0.2j, 1.1 - 0.7j, 0.05 + 1.4j, 2.5 + 0.4j])
def test_psi_obeys_the_functional_equation(big_phi, z):
    """ψ(z + 2Φ)/ψ(z − 2Φ) = cot(z/2 + π/4), also where z + 2Φ lies outside the integral's
    strip (there the continuation answers); ψ is even with ψ(0) = 1."""
    ratio = maliuzhinets_psi(z + 2 * big_phi, big_phi) / maliuzhinets_psi(z - 2 * big_phi,
                                                                           big_phi)
    assert ratio == pytest.approx(1 / np.tan(z / 2 + np.pi / 4), rel=1e-9)
    assert maliuzhinets_psi(-z, big_phi) == pytest.approx(maliuzhinets_psi(z, big_phi),
                                                           rel=1e-12)
    assert maliuzhinets_psi(0, big_phi) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("hard", [False, True])
def test_a_flat_impedance_plane_diffracts_nothing(hard):
    """n = 1 with equal faces: the 'wedge' is a plane, and the exact solution has no
    diffracted wave (unequal faces would be a junction, which does diffract)."""
    for phi in (0.3, 1.2, 2.5):
        d = impedance_wedge_coefficient(phi, 0.7, 1.0, ETA, ETA, K, hard)
        assert abs(d) < 1e-12


@pytest.mark.parametrize("hard", [False, True])
@pytest.mark.parametrize("phi_prime_deg", [100.0, 130.0, 160.0, 200.0])
def test_each_face_reflects_by_its_impedance_plane_coefficient(hard, phi_prime_deg):
    """The residue at the n-face's reflected pole is Γ = (sin γ − sin θ)/(sin γ + sin θ), γ the
    grazing angle on that face, sin θ = 1/η (E along the edge) or η (H): Leontovich's plane."""
    n, eta_0, eta_n = 1.5, ETA, 1.7 * ETA
    big_phi = n * np.pi / 2
    phi_p = np.deg2rad(phi_prime_deg)
    gamma = n * np.pi - phi_p
    s_n, s_0 = (eta_n, eta_0) if hard else (1 / eta_n, 1 / eta_0)
    want = (np.sin(gamma) - s_n) / (np.sin(gamma) + s_n)
    assert face_reflection(phi_p - big_phi, big_phi, s_n, s_0) == pytest.approx(want,
                                                                               rel=1e-9)


@pytest.mark.parametrize("hard", [False, True])
def test_the_exact_coefficient_is_reciprocal(hard):
    """D(φ, φ′) = D(φ′, φ), with unequal faces."""
    for phi, phi_p in ((3.0, 0.6), (4.4, 1.9), (0.4, 2.2)):
        a = impedance_wedge_coefficient(phi, phi_p, 1.5, ETA, 2 * ETA, K, hard)
        b = impedance_wedge_coefficient(phi_p, phi, 1.5, ETA, 2 * ETA, K, hard)
        assert a == pytest.approx(b, rel=1e-9)


@pytest.mark.parametrize("hard", [False, True])
@pytest.mark.parametrize("phi, phi_prime", [(3.3, 1.2), (2.0, 0.3), (4.5, 0.9), (1.0, 2.6)])
def test_a_perfect_conductor_matches_the_eigenfunction_series(hard, phi, phi_prime):
    """η = 0: soft (E along the edge) is Dirichlet, hard Neumann; far from every boundary the
    series' field minus GO, at kρ = 1500, is D e^{−jkρ}/√ρ to O(1/kρ)."""
    n, k_rho = 1.5, 1500.0
    rho = k_rho / K
    series = wedge_scattered_field(phi, phi_prime, n, k_rho, hard)
    d = impedance_wedge_coefficient(phi, phi_prime, n, 0.0, 0.0, K, hard)
    assert series / (d * np.exp(-1j * k_rho) / np.sqrt(rho)) == pytest.approx(1.0, abs=0.01)


def _series_total(phi: float, phi_prime: float, n: float, k_rho: float, hard: bool) -> complex:
    """The eigenfunction series' total field (its scattered part plus GO)."""
    u = wedge_scattered_field(phi, phi_prime, n, k_rho, hard)
    r = 1.0 if hard else -1.0
    if abs(phi - phi_prime) < np.pi:
        u += np.exp(1j * k_rho * np.cos(phi - phi_prime))
    if phi + phi_prime < np.pi:
        u += r * np.exp(1j * k_rho * np.cos(phi + phi_prime))
    if phi + phi_prime > (2 * n - 1) * np.pi:
        u += r * np.exp(1j * k_rho * np.cos(phi + phi_prime - 2 * n * np.pi))
    return u


@pytest.mark.parametrize("hard", [False, True])
def test_the_total_field_matches_the_series_across_every_boundary(hard):
    """η = 0, kρ = 200: on either side of the reflection and the shadow boundary (0.02 rad off)
    and in the deep shadow, the steepest-descent field is the series' to 1e-9."""
    n, phi_p, k_rho = 1.5, 0.6, 200.0
    for phi in (0.3, np.pi - phi_p - 0.02, np.pi - phi_p + 0.02, np.pi + phi_p - 0.02,
                np.pi + phi_p + 0.02, 4.6):
        want = _series_total(phi, phi_p, n, k_rho, hard)
        assert abs(impedance_wedge_field(phi, phi_p, n, 0.0, 0.0, k_rho, hard) - want) < 1e-9


@pytest.mark.parametrize("hard", [False, True])
def test_the_total_field_meets_the_impedance_condition_on_both_faces(hard):
    """(1/jkρ) ∂u/∂n = sin θ u on each face (n the inward normal; the residues' condition),
    by a one-sided difference of the concrete wedge's exact field, incidence 0.6 rad."""
    n, k_rho, h = 1.5, 200.0, 1e-4
    sin_theta = ETA if hard else 1 / ETA
    for face, inward in ((0.0, 1.0), (n * np.pi, -1.0)):
        u = [impedance_wedge_field(face + inward * i * h, 0.6, n, ETA, ETA, k_rho, hard)
             for i in range(3)]
        du = (-3 * u[0] + 4 * u[1] - u[2]) / (2 * h)
        assert du / (1j * k_rho) / u[0] == pytest.approx(sin_theta, rel=1e-3)
