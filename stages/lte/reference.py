"""Exact reference solutions for validating the ray-traced channel (not used by the pipeline).

:func:`wedge_scattered_field`: a plane wave on a perfectly conducting wedge, by the
eigenfunction series (J. J. Bowman, T. B. A. Senior, P. L. E. Uslenghi, *Electromagnetic and
Acoustic Scattering by Simple Shapes*, 1969, §6.2), minus its geometrical-optics part — what
the UTD diffracted field (:func:`stages.lte.utd_coefficients`) approximates.
"""

from __future__ import annotations

import numpy as np
from scipy.special import jv


def wedge_scattered_field(phi: float, phi_prime: float, n: float, k_rho: float,
                          hard: bool) -> complex:
    """Exact total field minus the GO field around a perfectly conducting wedge.

    Plane wave of unit amplitude at the edge, arriving from ``phi_prime``; e^{jωt} convention.
    Total field u = (2/n) Σ_m ε_m j^ν J_ν(kρ) cos νφ cos νφ' (hard, Neumann) or
    (4/n) Σ_{m≥1} j^ν J_ν(kρ) sin νφ sin νφ' (soft, Dirichlet), ν = m/n, ε_0 = 1, ε_m = 2; the
    incident and the two faces' reflected plane waves are subtracted where strictly lit.

    Parameters
    ----------
    phi, phi_prime : float
        Observer and incidence angles from the 0-face, in (0, nπ), rad.
    n : float
        Exterior angle / π.
    k_rho : float
        Wavenumber × distance from the edge (the series is summed to ν ≈ kρ + 80).
    hard : bool
        Neumann (E across the edge) rather than Dirichlet (E along it).

    Returns
    -------
    complex
    """
    m = np.arange(int(n * (k_rho + 80)))
    nu = m / n
    w = 1j**nu * jv(nu, k_rho)
    if hard:
        u = 2 / n * np.sum(np.where(m == 0, 1.0, 2.0) * w * np.cos(nu * phi)
                           * np.cos(nu * phi_prime))
    else:
        u = 4 / n * np.sum(w[1:] * np.sin(nu[1:] * phi) * np.sin(nu[1:] * phi_prime))
    r = 1.0 if hard else -1.0
    if abs(phi - phi_prime) < np.pi:
        u -= np.exp(1j * k_rho * np.cos(phi - phi_prime))
    if phi + phi_prime < np.pi:
        u -= r * np.exp(1j * k_rho * np.cos(phi + phi_prime))
    if phi + phi_prime > (2 * n - 1) * np.pi:
        u -= r * np.exp(1j * k_rho * np.cos(phi + phi_prime - 2 * n * np.pi))
    return complex(u)
