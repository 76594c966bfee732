"""The exact diffraction of a plane wave by a wedge with impedance faces (Maliuzhinets): the
reference the lossy-wedge UTD coefficient of :mod:`stages.lte.utd` is held to.

G. D. Maliuzhinets, "Excitation, reflection and emission of surface waves from a wedge with
given face impedances", Sov. Phys. Doklady 3, 1958; the notation of M. A. Lyalinov & N. Y. Zhu
(*Scattering in Wedge-Shaped Regions*, 2012) and A. V. Osipov & A. N. Norris (Wave Motion 29,
1999). Free space fills |ϕ| ≤ Φ (ϕ = φ − Φ, φ from the 0-face, Φ = nπ/2); on the faces ϕ = ∓Φ
the Leontovich condition holds with sin θ∓ = 1/η∓ (E along the edge) or η∓ (H along it), η the
face's surface impedance over free space's. e^{jωt}; the incident wave e^{jkρ cos(ϕ − ϕ0)}.

Sommerfeld's integral u = (1/2πj) ∫_γ s(α + ϕ) e^{jkρ cos α} dα with

    s(α) = μ cos(μϕ0) / (sin μα − sin μϕ0) · Ψ(α) / Ψ(ϕ0),   μ = π / (2Φ),
    Ψ(α) = ψ(α + Φ + π/2 − θ+) ψ(α + Φ − π/2 + θ+) ψ(α − Φ − π/2 + θ−) ψ(α − Φ + π/2 − θ−),

and Maliuzhinets' function, the even solution of ψ(z + 2Φ) / ψ(z − 2Φ) = cot(z/2 + π/4) with
ψ(0) = 1 and no zero or pole in |Re z| < Φ + π/2:

    ψ(z) = exp(−½ ∫_0^∞ (cosh zt − 1) / (t cosh(πt/2) sinh(2Φt)) dt),   |Re z| < 2Φ + π/2

(the functional equation follows from ∫_0^∞ sinh(at) / (t cosh(πt/2)) dt = ln tan(π/4 + a/2);
outside the strip the equation itself continues it). The poles of s at ϕ0 and at ±2Φ − ϕ0 are
the incident and the two faces' reflected waves (residues 1 and −Ψ(±2Φ − ϕ0)/Ψ(ϕ0): each face's
impedance-plane reflection coefficient, which the tests check); the saddle points α = ±π give
the diffracted cylindrical wave, away from the shadow and reflection boundaries

    u_d ≈ e^{−jkρ} / √ρ · e^{−jπ/4} / √(2πk) · (s(ϕ − π) − s(ϕ + π)),

which for Ψ ≡ 1 (a perfectly conducting wedge, E along the edge) is Keller's coefficient, and
which the tests check against the eigenfunction series (:mod:`stages.lte.reference`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.integrate import quad

STRIP_MARGIN = 0.25  # rad inside |Re z| < 2Φ + π/2, where the integral decays as e^{−0.25 t}


def _log_psi_in_strip(z: complex, big_phi: float) -> complex:
    """−½ ∫_0^∞ (cosh zt − 1) / (t cosh(πt/2) sinh(2Φt)) dt for |Re z| < 2Φ + π/2."""
    c = np.pi / 2 + 2 * big_phi

    def near(t: float) -> complex:  # cosh zt − 1 = 2 sinh²(zt/2): no cancellation at small t
        if t == 0.0:
            return z * z / (4 * big_phi)
        return 2 * np.sinh(z * t / 2) ** 2 / (t * np.cosh(np.pi * t / 2)
                                             * np.sinh(2 * big_phi * t))

    def far(t: float) -> complex:  # the exponentials over e^{ct}, overflow-free
        num = np.exp((z - c) * t) + np.exp((-z - c) * t) - 2 * np.exp(-c * t)
        return 2 * num / (t * (1 + np.exp(-np.pi * t)) * (1 - np.exp(-4 * big_phi * t)))

    total = sum(quad(f, a, b, complex_func=True, limit=400, epsabs=1e-13, epsrel=1e-11)[0]
                for f, a, b in ((near, 0.0, 1.0), (far, 1.0, np.inf)))
    return -0.5 * total


def maliuzhinets_psi(z: complex, big_phi: float) -> complex:
    """Maliuzhinets' function ψ_Φ(z) (module docstring), any complex z.

    Parameters
    ----------
    z : complex
        Argument.
    big_phi : float
        Half the wedge's exterior angle, Φ = nπ/2, rad.

    Returns
    -------
    complex
    """
    z = complex(z)
    if z.real < 0:  # even
        z = -z
    if z.real < 2 * big_phi + np.pi / 2 - STRIP_MARGIN:
        return complex(np.exp(_log_psi_in_strip(z, big_phi)))
    # ψ(z) = ψ(z − 4Φ) cot((z − 2Φ)/2 + π/4): the functional equation at w = z − 2Φ
    w = z - 2 * big_phi
    return maliuzhinets_psi(z - 4 * big_phi, big_phi) / np.tan(w / 2 + np.pi / 4)


def _theta(sin_theta: complex) -> complex:
    """θ of sin θ on the principal branch (Ψ is unchanged by θ → π − θ)."""
    return complex(np.arcsin(complex(sin_theta)))


@lru_cache(maxsize=4096)
def _big_psi(alpha: complex, big_phi: float, th_plus: complex, th_minus: complex) -> complex:
    """Ψ(α) of the module docstring (cached: Ψ(ϕ0) recurs in every s(α) of one wave)."""
    psi = maliuzhinets_psi
    return (psi(alpha + big_phi + np.pi / 2 - th_plus, big_phi)
            * psi(alpha + big_phi - np.pi / 2 + th_plus, big_phi)
            * psi(alpha - big_phi - np.pi / 2 + th_minus, big_phi)
            * psi(alpha - big_phi + np.pi / 2 - th_minus, big_phi))


def spectral_function(alpha: complex, phi0: float, big_phi: float, sin_theta_plus: complex,
                      sin_theta_minus: complex) -> complex:
    """s(α) of the module docstring (symmetric angles ϕ: the faces at ±Φ).

    ``sin_theta_plus`` belongs to the face ϕ = +Φ (the project's n-face), ``sin_theta_minus``
    to ϕ = −Φ (its 0-face); ∞ (``np.inf``) is a perfectly soft face (u = 0): its factors of Ψ
    are then 1 (the Dirichlet limit)."""
    mu = np.pi / (2 * big_phi)
    th = [None if np.isinf(abs(s)) else _theta(s) for s in (sin_theta_plus, sin_theta_minus)]

    def big_psi(a: complex) -> complex:
        if th[0] is None and th[1] is None:
            return 1.0 + 0j
        if th[0] is None or th[1] is None:
            raise ValueError("one soft face and one impedance face are not supported")
        return _big_psi(a, big_phi, th[0], th[1])

    pole = mu * np.cos(mu * phi0) / (np.sin(mu * alpha) - np.sin(mu * phi0))
    return complex(pole * big_psi(alpha) / big_psi(phi0))


def face_reflection(phi0: float, big_phi: float, sin_theta_plus: complex,
                    sin_theta_minus: complex) -> complex:
    """The residue of s at the pole α = 2Φ − ϕ0: the +Φ face's reflected wave amplitude,
    −Ψ(2Φ − ϕ0) / Ψ(ϕ0) (module docstring)."""
    th_p, th_m = _theta(sin_theta_plus), _theta(sin_theta_minus)
    return -(_big_psi(2 * big_phi - phi0, big_phi, th_p, th_m)
             / _big_psi(phi0, big_phi, th_p, th_m))


def _face_sines(eta: complex, hard: bool) -> complex:
    """sin θ of a face of normalised impedance η: η with H along the edge, 1/η with E along it
    (∞: a perfect conductor's soft face)."""
    if hard:
        return complex(eta)
    return complex(np.inf) if eta == 0 else 1.0 / complex(eta)


def impedance_wedge_coefficient(phi: float, phi_prime: float, n: float, eta_0: complex,
                                eta_n: complex, wavenumber: float, hard: bool) -> complex:
    """The exact far-zone diffraction coefficient of an impedance wedge at normal incidence.

    u_d = D e^{−jkρ}/√ρ for a unit plane wave at the edge, valid away from the shadow and
    reflection boundaries (module docstring).

    Parameters
    ----------
    phi, phi_prime : float
        Observer and incidence angles from the 0-face, in (0, nπ), rad.
    n : float
        Exterior angle / π.
    eta_0, eta_n : complex
        Normalised surface impedances of the 0-face and the n-face (e^{jωt}: Im ≥ 0 for a
        lossy face); 0 is a perfect conductor.
    wavenumber : float
        k, rad/m.
    hard : bool
        H along the edge (sin θ = η) rather than E along it (sin θ = 1/η).

    Returns
    -------
    complex
        D, √m.
    """
    big_phi = n * np.pi / 2
    s_p, s_m = _face_sines(eta_n, hard), _face_sines(eta_0, hard)
    ph, ph0 = phi - big_phi, phi_prime - big_phi
    spread = np.exp(-1j * np.pi / 4) / np.sqrt(2 * np.pi * wavenumber)
    return complex(spread * (spectral_function(ph - np.pi, ph0, big_phi, s_p, s_m)
                             - spectral_function(ph + np.pi, ph0, big_phi, s_p, s_m)))


def _sdp_angle(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """β(u) on the steepest-descent path through a saddle, cos β = 1 − j u² (so that
    e^{jkρ cos(±π + β)} = e^{−jkρ} e^{−kρu²}), odd in u, β ≈ (1 + j) u; and dβ/du."""
    z = 1 - 1j * u * u
    beta = np.sign(u) * np.arccos(z)
    root = np.sqrt(1 - z * z)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where(u == 0, 1 + 1j, np.sign(u) * 2j * u / np.where(u == 0, 1, root))
    return beta, slope


def impedance_wedge_field(phi: float, phi_prime: float, n: float, eta_0: complex,
                          eta_n: complex, k_rho: float, hard: bool) -> complex:
    """The exact total field at kρ around an impedance wedge (incident plane wave of unit
    amplitude at the edge), uniform across every shadow and reflection boundary.

    The Sommerfeld contour deformed onto the steepest-descent paths through α = ±π: the poles
    of s left between them are the geometrical-optics waves (the incident one where
    |ϕ − ϕ0| < π, each face's reflection where its pole lies inside (−π, π)), and

        u_d = (1/2πj) (I(−π) − I(π)),  I(±π) = e^{−jkρ} ∫ s(ϕ ± π + β(u)) e^{−kρu²} β′(u) du,

    the far-zone limit of which is :func:`impedance_wedge_coefficient`'s D e^{−jkρ}/√ρ.
    Arguments as there, with ``k_rho`` = kρ. Surface waves (poles of Ψ) are not collected:
    none is excited on a lossy dielectric's faces.
    """
    big_phi = n * np.pi / 2
    s_p, s_m = _face_sines(eta_n, hard), _face_sines(eta_0, hard)
    ph, ph0 = phi - big_phi, phi_prime - big_phi

    def integral(centre: float) -> complex:
        def f(u: float) -> complex:
            beta, slope = _sdp_angle(np.array(u))
            return complex(spectral_function(ph + centre + complex(beta), ph0, big_phi, s_p,
                                             s_m) * np.exp(-k_rho * u * u) * complex(slope))
        span = 12.0 / np.sqrt(k_rho)  # e^{−144} beyond
        return np.exp(-1j * k_rho) * sum(
            quad(f, a, b, complex_func=True, limit=400, epsabs=1e-14, epsrel=1e-10)[0]
            for a, b in ((-span, 0.0), (0.0, span)))

    u_d = (integral(-np.pi) - integral(np.pi)) / (2j * np.pi)
    go = 0j
    if abs(ph - ph0) < np.pi:
        go += np.exp(1j * k_rho * np.cos(ph - ph0))
    for sign, faces in ((1, (s_p, s_m)), (-1, (s_m, s_p))):
        pole = sign * 2 * big_phi - ph0 - ph  # the face's reflected pole of s(α + ϕ)
        if abs(pole) < np.pi:
            r = (-1.0 if np.isinf(abs(faces[0]))  # a soft perfect conductor
                 else face_reflection(sign * ph0, big_phi, *faces))
            go += r * np.exp(1j * k_rho * np.cos(pole))
    return complex(go + u_d)
