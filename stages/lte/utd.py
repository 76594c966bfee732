"""The uniform theory of diffraction (UTD) coefficient of a finitely conducting wedge, and the
diffracted field at an edge.

Coefficient: R. G. Kouyoumjian, P. H. Pathak, "A uniform geometrical theory of diffraction for
an edge in a perfectly conducting surface", Proc. IEEE 62(11), 1974, eqs. (25)–(27), with the
reflection terms weighted by the faces' Fresnel coefficients as in R. J. Luebbers, "Finite
conductivity uniform GTD versus knife edge diffraction in prediction of propagation path loss",
IEEE Trans. AP 32(1), 1984, eq. (5): soft (E along β̂) with Γ_TE, hard (E along φ̂) with Γ_TM.
Luebbers takes the 0-face's Γ at the incident ray's angle and the n-face's at the diffracted
ray's, which is not reciprocal (swapping the ends moved the diffracted paths' gains on the three
Helsinki validation patches by 1.1–2.0 dB in the median, 9–11 dB at the 90th percentile and up
to 42 dB; the family's non-reciprocity: D. N. Schettino et al., IEEE Trans. Magn. 43(4),
2007); here each face's Γ is the mean of its values at both rays' angles — Luebbers' own on
both reflection boundaries, where the two rays meet that face at one angle, and reciprocal.
For a perfect conductor (Γ_TE = −1, Γ_TM = +1) it is Kouyoumjian–Pathak's.

Wedges, their faces and the angles φ: :mod:`stages.lte.wedges`.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.special import fresnel

from stages.frames import C_M_S
from stages.lte.wedges import Wedges


def transition_function(x) -> np.ndarray:
    """UTD transition function F(x) = 2j √x e^{jx} ∫_{√x}^∞ e^{−jτ²} dτ (Kouyoumjian–Pathak eq. 27).

    Through the Fresnel integrals: ∫_u^∞ e^{−jτ²} dτ = √(π/2) [(½ − C(z)) − j(½ − S(z))],
    z = u √(2/π).

    Parameters
    ----------
    x : array_like
        Argument, ≥ 0.

    Returns
    -------
    ndarray of complex
        F(x) → 1 for large x.
    """
    x = np.asarray(x, dtype=float)
    u = np.sqrt(x)
    s, c = fresnel(u * np.sqrt(2.0 / np.pi))
    tail = np.sqrt(np.pi / 2.0) * ((0.5 - c) - 1j * (0.5 - s))
    return 2j * u * np.exp(1j * x) * tail


def _a(beta: np.ndarray, n: np.ndarray, sign: int) -> np.ndarray:
    """a^±(β) = 2 cos²((2nπN^± − β)/2), N^± the integer nearest to (β ± π)/(2nπ) (K–P eq. 26)."""
    big_n = np.round((beta + sign * np.pi) / (2 * np.pi * n))
    return 2.0 * np.cos((2 * np.pi * n * big_n - beta) / 2.0) ** 2


def _cot_f(arg: np.ndarray, x: np.ndarray, n: np.ndarray, kl: np.ndarray) -> np.ndarray:
    """cot(arg)·F(x). On a shadow or reflection boundary (sin arg → 0 and F → 0 together) the
    product's one-sided limit from arg + 0, n·√(2πkL)·e^{jπ/4} (Kouyoumjian–Pathak's
    small-argument form F(x) ≈ √(πx) e^{jπ/4}, with a ≈ 2n²(arg − mπ)² there)."""
    x, n, kl = np.broadcast_arrays(x, n, kl)
    on_boundary = np.abs(np.sin(arg)) < 1e-9
    product = np.empty(np.broadcast(arg, x).shape, complex)
    off = ~on_boundary
    product[off] = transition_function(x[off]) / np.tan(arg[off])
    product[on_boundary] = n[on_boundary] * np.sqrt(2 * np.pi * kl[on_boundary]) \
        * np.exp(1j * np.pi / 4)
    return product


def utd_terms(phi, phi_prime, sin_beta0, n, distance_l_m, wavenumber: float) -> np.ndarray:
    """The four terms of the UTD wedge diffraction coefficient (Kouyoumjian–Pathak eq. 25),
    each with its factor −e^{−jπ/4} / (2n √(2πk) sin β0).

    Parameters
    ----------
    phi, phi_prime, sin_beta0, n, distance_l_m, wavenumber
        As for :func:`utd_coefficients`.

    Returns
    -------
    ndarray of complex [4, M]
        cot((π ± (φ − φ′))/2n) F(kLa^±(φ − φ′)) (the incident shadow boundaries), then
        cot((π ∓ (φ + φ′))/2n) F(kLa^∓(φ + φ′)) (the 0-face and n-face reflection boundaries).
    """
    phi, phi_p, n = (np.asarray(a, dtype=float) for a in (phi, phi_prime, n))
    kl = wavenumber * np.asarray(distance_l_m, dtype=float)
    dif, tot = phi - phi_p, phi + phi_p
    factor = -np.exp(-1j * np.pi / 4) / (2 * n * np.sqrt(2 * np.pi * wavenumber) * sin_beta0)
    return factor * np.stack(np.broadcast_arrays(
        _cot_f((np.pi + dif) / (2 * n), kl * _a(dif, n, +1), n, kl),
        _cot_f((np.pi - dif) / (2 * n), kl * _a(dif, n, -1), n, kl),
        _cot_f((np.pi - tot) / (2 * n), kl * _a(tot, n, -1), n, kl),
        _cot_f((np.pi + tot) / (2 * n), kl * _a(tot, n, +1), n, kl)))


def utd_coefficients(phi, phi_prime, sin_beta0, n, distance_l_m, wavenumber: float,
                     r0_soft, r0_hard, rn_soft, rn_hard) -> tuple[np.ndarray, np.ndarray]:
    """Soft and hard UTD diffraction coefficients of a wedge (Kouyoumjian–Pathak eq. 25,
    Luebbers' face coefficients): D = t1 + t2 + R_0 t3 + R_n t4 (:func:`utd_terms`).

    Parameters
    ----------
    phi, phi_prime : ndarray [M]
        Observer and source angles from the 0-face, rad.
    sin_beta0 : ndarray [M]
        Sine of the angle between the incident ray and the edge.
    n : ndarray [M]
        Exterior wedge angle / π.
    distance_l_m : ndarray [M]
        Distance parameter L = s s′ sin²β0 / (s + s′) (spherical waves), m.
    wavenumber : float
        k = 2π/λ, rad/m.
    r0_soft, r0_hard, rn_soft, rn_hard : ndarray [M]
        0-face and n-face reflection coefficients (−1 / +1 for a perfect conductor;
        :func:`face_coefficients_of_both_rays` for a finite conductor).

    Returns
    -------
    (d_soft, d_hard) : tuple of ndarray of complex [M]
        √m.
    """
    t1, t2, t3, t4 = utd_terms(phi, phi_prime, sin_beta0, n, distance_l_m, wavenumber)
    return t1 + t2 + r0_soft * t3 + rn_soft * t4, t1 + t2 + r0_hard * t3 + rn_hard * t4


def face_coefficients_of_both_rays(face_coefficients, k_in: np.ndarray, k_out: np.ndarray,
                                   normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A wedge face's (Γ_TE, Γ_TM) [M] for the UTD's reflection terms: the mean of the Fresnel
    coefficients at the incident and at the diffracted ray's angle of incidence on the face
    (module docstring: Luebbers' on the reflection boundaries, and reciprocal).

    Parameters
    ----------
    face_coefficients : callable
        ``cos_incidence -> (Γ_TE, Γ_TM)``, the face material's Fresnel law.
    k_in, k_out : ndarray [M, 3]
        Unit directions of the incident and diffracted rays.
    normal : ndarray [M, 3]
        The face's outward unit normal.

    Returns
    -------
    (gamma_te, gamma_tm) : tuple of ndarray of complex [M]
    """
    at_in = face_coefficients(np.abs(np.einsum("ij,ij->i", k_in, normal)))
    at_out = face_coefficients(np.abs(np.einsum("ij,ij->i", k_out, normal)))
    return tuple(0.5 * (a + b) for a, b in zip(at_in, at_out, strict=True))


def diffract_field(field: np.ndarray, k_in: np.ndarray, k_out: np.ndarray, wedges: Wedges,
                   idx: np.ndarray, s_prime_m: np.ndarray, s_m: np.ndarray, wavenumber: float,
                   face_coefficients) -> np.ndarray:
    """Diffracted field at unit distance scale, without the spreading factor.

    E_d = −D_s (E·β̂0′) β̂0 − D_h (E·φ̂′) φ̂ (Kouyoumjian–Pathak eq. 24, edge-fixed unit
    vectors).

    Parameters
    ----------
    field : ndarray of complex [M, 3]
        Incident field at the edge.
    k_in, k_out : ndarray [M, 3]
        Unit directions of the incident and diffracted rays.
    wedges : Wedges
        The scene's wedges; ``idx`` [M] which.
    s_prime_m, s_m : ndarray [M]
        Unfolded distances source → edge and edge → observer, m.
    wavenumber : float
        k, rad/m.
    face_coefficients : callable
        ``cos_incidence -> (Γ_TE, Γ_TM)``, the wedge material's Fresnel law (taken at both
        rays' angles: :func:`face_coefficients_of_both_rays`).

    Returns
    -------
    ndarray of complex [M, 3]
    """
    e = wedges.e[idx]
    phi_p = wedges.phi(idx, -k_in)
    phi = wedges.phi(idx, k_out)
    sin_b0 = np.linalg.norm(np.cross(k_in, e), axis=1)
    dist_l = s_m * s_prime_m * sin_b0**2 / (s_m + s_prime_m)
    r0s, r0h = face_coefficients_of_both_rays(face_coefficients, k_in, k_out, wedges.n0[idx])
    rns, rnh = face_coefficients_of_both_rays(face_coefficients, k_in, k_out, wedges.nn[idx])
    d_s, d_h = utd_coefficients(phi, phi_p, sin_b0, wedges.n[idx], dist_l, wavenumber,
                                r0s, r0h, rns, rnh)
    phi_hat_p = -np.cross(e, k_in)
    phi_hat_p /= np.linalg.norm(phi_hat_p, axis=1, keepdims=True)
    phi_hat = np.cross(e, k_out)
    phi_hat /= np.linalg.norm(phi_hat, axis=1, keepdims=True)
    beta_p, beta = np.cross(phi_hat_p, k_in), np.cross(phi_hat, k_out)
    e_beta = np.einsum("ij,ij->i", field, beta_p)
    e_phi = np.einsum("ij,ij->i", field, phi_hat_p)
    return -(d_s * e_beta)[:, None] * beta - (d_h * e_phi)[:, None] * phi_hat


@numba.njit(cache=True, nogil=True, inline="always")
def _term_bound(arg, beta, sign, n, kl):  # pragma: no cover (compiled)
    """|cot(arg) F(kL a^±(β))| ≤ |cot arg| · min(1, √(π kL a)) (|F(x)| ≤ 1 and ≤ √(πx) for
    x ≥ 0: F rises monotonically from its small-argument form √(πx) e^{jπ/4}); on a boundary
    its limit n √(2πkL) (:func:`_cot_f`)."""
    sin_arg = np.sin(arg)
    if abs(sin_arg) < 1e-9:
        return n * np.sqrt(2 * np.pi * kl)
    big_n = np.round((beta + sign * np.pi) / (2 * np.pi * n))
    a = 2.0 * np.cos((2 * np.pi * n * big_n - beta) / 2.0) ** 2
    return abs(np.cos(arg) / sin_arg) * min(1.0, np.sqrt(np.pi * kl * a))


@numba.njit(cache=True, nogil=True, inline="always")
def _cot_arguments(dif, tot, n):  # pragma: no cover (compiled)
    """The four UTD terms' cotangent arguments (π ± (φ − φ′))/2n, (π ± (φ + φ′))/2n, in the
    order of :func:`_terms_bound`, for ``dif`` = φ − φ′ and ``tot`` = φ + φ′."""
    return ((np.pi + dif) / (2 * n), (np.pi - dif) / (2 * n), (np.pi - tot) / (2 * n),
            (np.pi + tot) / (2 * n))


@numba.njit(cache=True, nogil=True, inline="always")
def _term_cap(arg, n, c):  # pragma: no cover (compiled)
    """An upper bound of :func:`_term_bound` without its trigonometry, c = √(2πkL):
    min(1/|δ|, n c), δ = arg − π·round(arg/π) ∈ [−π/2, π/2]. With that δ each term is
    |cot δ| · min(1, c |sin nδ|) (K–P eq. 26: a^± = 2 sin² nδ); |cot δ| ≤ 1/|δ|, and
    |sin nδ| ≤ n |δ| with |δ cot δ| ≤ 1 bound it by n c (its boundary limit)."""
    d = abs(arg - np.pi * np.round(arg / np.pi))
    return min(1.0 / d, n * c) if d > 0.0 else n * c


@numba.njit(cache=True, nogil=True, inline="always")
def _bound_geometry(src, dst, dx, dy, dz, w, e, t0, n0):  # pragma: no cover (compiled)
    """(s′, s, sin β0, φ′, φ) of a path with one edge diffraction at (dx, dy, dz) on wedge
    ``w`` from ``src`` to ``dst``; s′ or s zero, or sin β0 < 1e-9: sin β0 is returned 0."""
    s_p = np.sqrt((dx - src[0]) ** 2 + (dy - src[1]) ** 2 + (dz - src[2]) ** 2)
    s = np.sqrt((dst[0] - dx) ** 2 + (dst[1] - dy) ** 2 + (dst[2] - dz) ** 2)
    if s_p <= 0.0 or s <= 0.0:
        return s_p, s, 0.0, 0.0, 0.0
    ki = ((dx - src[0]) / s_p, (dy - src[1]) / s_p, (dz - src[2]) / s_p)
    ko = ((dst[0] - dx) / s, (dst[1] - dy) / s, (dst[2] - dz) / s)
    cx = ki[1] * e[w, 2] - ki[2] * e[w, 1]
    cy = ki[2] * e[w, 0] - ki[0] * e[w, 2]
    cz = ki[0] * e[w, 1] - ki[1] * e[w, 0]
    sin_b0 = np.sqrt(cx * cx + cy * cy + cz * cz)
    if sin_b0 < 1e-9:
        return s_p, s, 0.0, 0.0, 0.0
    phi_p = _angle(-(ki[0] * n0[w, 0] + ki[1] * n0[w, 1] + ki[2] * n0[w, 2]),
                   -(ki[0] * t0[w, 0] + ki[1] * t0[w, 1] + ki[2] * t0[w, 2]))
    phi = _angle(ko[0] * n0[w, 0] + ko[1] * n0[w, 1] + ko[2] * n0[w, 2],
                 ko[0] * t0[w, 0] + ko[1] * t0[w, 1] + ko[2] * t0[w, 2])
    return s_p, s, sin_b0, phi_p, phi


@numba.njit(cache=True, nogil=True, inline="always")
def _angle(y, x):  # pragma: no cover (compiled)
    """arctan2(y, x) % 2π, in [0, 2π), without the float modulo (18 ns a call, as long as the
    rest of the screen): below 0 it adds 2π, as the modulo does there (−0.0 stays −0.0, where
    the modulo gives +0.0: the sums and differences of angles it enters are the same)."""
    angle = np.arctan2(y, x)
    return angle + 2 * np.pi if angle < 0.0 else angle


@numba.njit(cache=True, nogil=True, inline="always")
def _terms_bound(phi_p, phi, nw, kl):  # pragma: no cover (compiled)
    """Σ of the four terms' moduli (:func:`_term_bound`) at angles φ′, φ, n and kL."""
    dif, tot = phi - phi_p, phi + phi_p
    a0, a1, a2, a3 = _cot_arguments(dif, tot, nw)
    return (_term_bound(a0, dif, 1, nw, kl) + _term_bound(a1, dif, -1, nw, kl)
            + _term_bound(a2, tot, -1, nw, kl) + _term_bound(a3, tot, 1, nw, kl))


@numba.njit(cache=True, nogil=True, inline="always")
def _bound_of_terms(terms, nw, sin_b0, s_p, s, wavenumber):  # pragma: no cover (compiled)
    """λ/(4π) |D|max / √(s s′(s + s′)) with |D|max = ``terms`` / (2n √(2πk) sin β0)."""
    d_max = terms / (2 * nw * np.sqrt(2 * np.pi * wavenumber) * sin_b0)
    return (0.5 / wavenumber) * d_max / np.sqrt(s * s_p * (s + s_p))


@numba.njit(cache=True, nogil=True)
def gain_bound(src, dst, dx, dy, dz, w, e, t0, n0, n, wavenumber):  # pragma: no cover
    """An upper bound of |gain| of a path with one edge diffraction, at (dx, dy, dz) on wedge
    ``w``, from ``src`` to ``dst`` (the unfolded ends [3]: a bounce's image), for any
    polarisation and face material: λ/(4π) · |D| / √(s s′(s + s′)) (the spreading of
    :func:`stages.lte.channel.path_gain`) with |D_s|, |D_h| ≤ Σ of the four terms' moduli
    (|Γ| ≤ 1 on a passive face, and a unit incident field: a bounce does not raise it). The
    candidate generators drop candidates whose bound lies under the path floor
    (:func:`gain_clears`): no path the solver would keep is lost.

    ``e``, ``t0``, ``n0`` [W, 3] and ``n`` [W] as :class:`~stages.lte.wedges.Wedges`'."""
    s_p, s, sin_b0, phi_p, phi = _bound_geometry(src, dst, dx, dy, dz, w, e, t0, n0)
    if sin_b0 <= 0.0:
        return np.inf
    nw = n[w]
    kl = wavenumber * s * s_p * sin_b0 ** 2 / (s + s_p)
    return _bound_of_terms(_terms_bound(phi_p, phi, nw, kl), nw, sin_b0, s_p, s, wavenumber)


@numba.njit(cache=True, nogil=True)
def gain_clears(src, dst, dx, dy, dz, w, e, t0, n0, n, wavenumber,
                floor):  # pragma: no cover (compiled)
    """:func:`gain_bound` ≥ ``floor``, the same answer sooner: the terms' caps
    (:func:`_term_cap`, ≥ each term, with 1e-9 to spare for rounding) first, the exact bound
    only where their bound clears the floor (the lit wedges' Fermat points on 512 nodes of the
    10k procedural city: 9.5 % pass the caps, 8.9 % the exact bound)."""
    s_p, s, sin_b0, phi_p, phi = _bound_geometry(src, dst, dx, dy, dz, w, e, t0, n0)
    if sin_b0 <= 0.0:
        return True
    nw = n[w]
    kl = wavenumber * s * s_p * sin_b0 ** 2 / (s + s_p)
    c = np.sqrt(2 * np.pi * kl)
    dif, tot = phi - phi_p, phi + phi_p
    caps = 0.0
    for arg in _cot_arguments(dif, tot, nw):
        caps += _term_cap(arg, nw, c)
    if _bound_of_terms(caps * (1.0 + 1e-9), nw, sin_b0, s_p, s, wavenumber) < floor:
        return False
    return _bound_of_terms(_terms_bound(phi_p, phi, nw, kl), nw, sin_b0, s_p, s,
                           wavenumber) >= floor


@numba.njit(cache=True, nogil=True, inline="always")
def box_gain_clears(phi_p, phi_c, spread_rad, sin_b0_min, s_p_min, s_min, nw, wavenumber,
                    floor):  # pragma: no cover (compiled)
    """Whether :func:`gain_bound` can reach ``floor`` for some path over an edge (n = ``nw``)
    from a source at angle φ′ = ``phi_p`` to an observer at an angle within ``spread_rad`` of
    ``phi_c`` (both in [0, 2π), the range not wrapping), with sin β0, s′ and s at least
    ``sin_b0_min``, ``s_p_min`` and ``s_min``.

    Each term of the bound is at most (1/4k)/(s + s′) (its cap n√(2πkL), :func:`_term_cap`)
    and (1/4k)/(|δ| n √(2πk) sin β0 √(s s′(s + s′))) (its 1/|δ|), both falling as s, s′, sin β0
    and |δ| grow; |δ|, the distance of the term's argument (π ± (φ ∓ φ′))/2n to the nearest
    multiple of π (1-Lipschitz in it), moves by at most ``spread_rad``/2n (1e-9 to spare).
    False: no such path clears the floor (with 1e-9 of it to spare)."""
    k = wavenumber
    capped = 0.25 / k / (s_min + s_p_min)
    tail = nw * np.sqrt(2 * np.pi * k) * sin_b0_min * np.sqrt(s_min * s_p_min
                                                               * (s_min + s_p_min))
    bound = 0.0
    for arg in _cot_arguments(phi_c - phi_p, phi_c + phi_p, nw):
        d = abs(arg - np.pi * np.round(arg / np.pi)) - spread_rad / (2 * nw) - 1e-9
        bound += min(capped, 0.25 / k / (d * tail)) if d > 0.0 and tail > 0.0 else capped
    return bound >= floor * (1.0 - 1e-9)


@numba.njit(cache=True, nogil=True)
def gain_bounds(src, dst, d_m, w, e, t0, n0, n, wavenumber):  # pragma: no cover (compiled)
    """:func:`gain_bound` of M paths: ends ``src``, ``dst`` and diffraction points ``d_m``
    [M, 3] on wedges ``w`` [M]; [M]."""
    out = np.empty(len(w))
    for i in range(len(w)):
        out[i] = gain_bound(src[i], dst[i], d_m[i, 0], d_m[i, 1], d_m[i, 2], w[i], e, t0, n0,
                            n, wavenumber)
    return out


def bound_floor(frequency_hz: float | None, floor_db: float | None) -> tuple[float, float]:
    """(wavenumber rad/m, floor amplitude) for :func:`gain_bound`'s screen; (0, 0): none."""
    if frequency_hz is None or floor_db is None:
        return 0.0, 0.0
    return 2 * np.pi * frequency_hz / C_M_S, 10.0 ** (floor_db / 20.0)
