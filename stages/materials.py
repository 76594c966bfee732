"""Building materials: ITU-R P.2040 permittivity, Fresnel and circular reflection coefficients.

ITU-R P.2040-1 (2015) Table 3, concrete: ε_r' = a·f^b with a = 5.24, b = 0; σ = c·f^d S/m with
c = 0.0462, d = 0.7822 (f in GHz, valid 1–100 GHz); complex relative permittivity
η = ε_r' − j·17.98·σ/f (eq. 9b).
"""

from __future__ import annotations

import numpy as np

CONCRETE = {"a": 5.24, "b": 0.0, "c": 0.0462, "d": 0.7822}  # ITU-R P.2040-1 Table 3


def relative_permittivity(frequency_hz: float, material: dict = CONCRETE) -> complex:
    """Complex relative permittivity η = ε' − j 17.98 σ / f_GHz (ITU-R P.2040-1 eqs. 9a, 9b).

    Parameters
    ----------
    frequency_hz : float
        Carrier frequency, Hz (Table 3 holds for 1–100 GHz; L1 and LTE band 1 are extrapolated
        slightly below, as ITU-R P.2040 practice).
    material : dict
        Table 3 coefficients ``a``, ``b`` (ε' = a f^b) and ``c``, ``d`` (σ = c f^d S/m).

    Returns
    -------
    complex
        η, the e^{jωt} convention's negative imaginary part for loss.
    """
    f_ghz = frequency_hz / 1e9
    eps_real = material["a"] * f_ghz ** material["b"]
    sigma_s_m = material["c"] * f_ghz ** material["d"]
    return complex(eps_real, -17.98 * sigma_s_m / f_ghz)


def fresnel_coefficients(cos_incidence, eta: complex) -> tuple[np.ndarray, np.ndarray]:
    """(Γ_TE, Γ_TM) amplitude reflection coefficients at incidence cos θ (ITU-R P.2040 eqs. 31).

    TE (perpendicular, E normal to the plane of incidence): (cos θ − √(η − sin²θ)) /
    (cos θ + √(η − sin²θ)); TM (parallel): (η cos θ − √(η − sin²θ)) / (η cos θ + √(η − sin²θ)).
    At normal incidence Γ_TE = (1 − √η)/(1 + √η) = −Γ_TM; both tend to −1 at grazing incidence.

    Parameters
    ----------
    cos_incidence : array_like
        cos θ, θ from the surface normal, in [0, 1].
    eta : complex
        Complex relative permittivity (:func:`relative_permittivity`).

    Returns
    -------
    (te, tm) : tuple of ndarray of complex
        Same shape as ``cos_incidence``.
    """
    c = np.asarray(cos_incidence, dtype=float)
    root = np.sqrt(eta - (1.0 - c**2) + 0j)
    te = (c - root) / (c + root)
    tm = (eta * c - root) / (eta * c + root)
    return te, tm


def circular_reflection(cos_incidence, eta: complex) -> tuple[np.ndarray, np.ndarray]:
    """(co, cross) amplitude coefficients of a circularly polarised wave off a half-space.

    Writing the incident circular wave as (ê_TE ± j ê_TM)/√2 and reflecting each component
    with its Fresnel coefficient, the reflected wave splits into the same handedness with
    amplitude ``co = (Γ_TE + Γ_TM)/2`` and the opposite with ``cross = (Γ_TE − Γ_TM)/2``
    (DESIGN.md §3 "atlas": the TE/TM decomposition of a circular wave, in the convention of
    :func:`fresnel_coefficients`, where Γ_TM = −Γ_TE at normal incidence). Normal incidence:
    co = 0, |cross| = |Γ|, the handedness flips (RHCP → LHCP); grazing: co → −1, cross → 0.

    Parameters
    ----------
    cos_incidence : array_like
        cos θ of the angle between the incident ray and the surface normal, in [0, 1].
    eta : complex
        Complex relative permittivity of the surface (:func:`relative_permittivity`).

    Returns
    -------
    co, cross : ndarray of complex
        Amplitude coefficients, same shape as ``cos_incidence``; |co|² + |cross|² equals the
        mean TE/TM power coefficient (|Γ_TE|² + |Γ_TM|²)/2.
    """
    te, tm = fresnel_coefficients(cos_incidence, eta)
    return 0.5 * (te + tm), 0.5 * (te - tm)


def circular_losses_db(cos_incidence, frequency_hz: float, material: dict = CONCRETE
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Co- and cross-polar power losses of one reflection of a circular wave.

    Parameters
    ----------
    cos_incidence : array_like
        cos θ of the incidence angle, in [0, 1].
    frequency_hz : float
        Carrier frequency, Hz.
    material : dict
        ITU-R P.2040 Table 3 coefficients (:func:`relative_permittivity`).

    Returns
    -------
    (co_db, cross_db) : tuple of ndarray
        −20 log10 |co| and −20 log10 |cross| of :func:`circular_reflection` (dB, ≥ 0; +inf where
        that part vanishes: co at normal, cross at grazing incidence).
    """
    co, cross = circular_reflection(cos_incidence, relative_permittivity(frequency_hz, material))
    with np.errstate(divide="ignore"):
        return -20.0 * np.log10(np.abs(co)), -20.0 * np.log10(np.abs(cross))


def reflection_loss_db(cos_incidence, frequency_hz: float, material: dict = CONCRETE):
    """Power loss of one specular reflection of a circularly polarised wave.

    The reflected power fraction of a circular wave, co- plus cross-polar, is the mean of the
    TE and TM power coefficients: (|Γ_TE|² + |Γ_TM|²) / 2.

    Parameters
    ----------
    cos_incidence : array_like
        cos θ of the incidence angle, in [0, 1].
    frequency_hz : float
        Carrier frequency, Hz.
    material : dict
        ITU-R P.2040 Table 3 coefficients.

    Returns
    -------
    ndarray
        Loss in dB (≥ 0), same shape as ``cos_incidence``.
    """
    te, tm = fresnel_coefficients(cos_incidence, relative_permittivity(frequency_hz, material))
    return -10.0 * np.log10(0.5 * (np.abs(te) ** 2 + np.abs(tm) ** 2))
