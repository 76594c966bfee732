"""The lossy-wedge UTD coefficient against the exact impedance-wedge solution (issue 36, item 4).

A 90° concrete wedge (n = 1.5) at 2.1 GHz, normal incidence, both polarisations, incidence
grazing (5°, 15°: ``grazing``) to near normal (30°–80°: ``steep``) on either face (each
configuration's reciprocal is then in the set too); the error of the far-zone coefficient |D|
in dB over the observation angle φ, away from the shadow and reflection boundaries by at least
``BOUNDARY_GAP_DEG`` (where the non-uniform forms of both are exact to O(1/kL)), everywhere
and in the shadow (where the diffracted wave is the whole field: coverage).

The exact solution: Maliuzhinets' (:mod:`bench.references.maliuzhinets`), with Leontovich faces
of the concrete's surface impedance η = 1/√ε (ITU-R P.2040-1 Table 3). The heuristics, each a
Kouyoumjian–Pathak coefficient D = t1 + t2 + R0 t3 + Rn t4 with the faces' impedance-plane
reflection coefficients (the same face law as the exact solution, so only the heuristic
differs), taken at:

- ``average`` (the project, :func:`stages.lte.utd.face_coefficients_of_both_rays`): each face's
  mean over the incident and the diffracted ray's angles;
- ``luebbers``: R0 at the incident ray's angle φ′, Rn at the diffracted ray's nπ − φ (Luebbers
  1984, eq. 5 — not reciprocal);
- three other reciprocal placements: the coefficient at the mean (``mean_cosine``) or the
  geometric mean (``geometric_cosine``) of both rays' cosines, and the geometric mean of the two
  coefficients (``geometric_coefficient``).

``as_built`` repeats ``average`` with the project's full Fresnel face law, to show what the
Leontovich approximation of the exact solution itself moves. Holm's coefficient (IEEE Trans. AP
48(8), 2000) is not compared: neither the paper nor an implementation is available offline.
Results: ``bench/results/lossy_wedge.json``.
"""

from __future__ import annotations

import numpy as np

from bench.references.maliuzhinets import impedance_wedge_coefficient, impedance_wedge_field
from stages.frames import C_M_S
from stages.lte.utd import utd_terms
from stages.materials import fresnel_coefficients, relative_permittivity

FREQUENCY_HZ = 2.1e9  # the seed's LTE carrier
N_WEDGE = 1.5  # a 90° wedge: a building corner or a roof edge
INCIDENCE_DEG = (5.0, 15.0, 30.0, 60.0, 80.0)  # from the 0-face: grazing to near normal
BOUNDARY_GAP_DEG = 8.0
STEP_DEG = 2.0
WAVENUMBER = 2 * np.pi * FREQUENCY_HZ / C_M_S  # k at the carrier, rad/m
FAR_KL = 1e9  # kL of the far zone: the transition functions are 1 off the boundaries
# the total field across the shadow boundary: a plane wave, the observer RHO_M from the edge (a
# street's scale), from 10° on the lit side into the shadow in 3° steps, incidence from either
# face
RHO_M = 20.0
TRANSITION_INCIDENCE_DEG = (15.0, 60.0)


def leontovich_coefficients(eta_s: complex):
    """The impedance plane's (Γ_TE, Γ_TM) at cos θ (θ from the normal): E along the face,
    (cos θ − 1/η)/(cos θ + 1/η); H along it, (cos θ − η)/(cos θ + η)."""
    def law(cos_incidence):
        c = np.asarray(cos_incidence, float)
        return (c - 1 / eta_s) / (c + 1 / eta_s), (c - eta_s) / (c + eta_s)
    return law


def _placed(law, cos_in, cos_out, rule: str) -> list:
    """A face's (Γ_TE, Γ_TM) from both rays' cosines, by a reciprocal ``rule``."""
    if rule == "average":
        return [0.5 * (a + b) for a, b in zip(law(cos_in), law(cos_out), strict=True)]
    if rule == "mean_cosine":
        return list(law(0.5 * (cos_in + cos_out)))
    if rule == "geometric_cosine":
        return list(law(np.sqrt(cos_in * cos_out)))
    if rule == "geometric_coefficient":  # the root on the side of the coefficients' mean
        return [np.sqrt(a * b) * np.sign((a + b).real)
                for a, b in zip(law(cos_in), law(cos_out), strict=True)]
    raise ValueError(f"unknown rule {rule!r}")


def heuristic(phi: np.ndarray, phi_p: float, law, rule: str,
              distance_l_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(D_soft, D_hard) of the K–P coefficient with the faces' coefficients taken by ``rule``;
    uniform at ``distance_l_m`` (default: the far zone)."""
    k = WAVENUMBER
    n = N_WEDGE
    t1, t2, t3, t4 = utd_terms(phi, phi_p, 1.0, n,
                               FAR_KL / k if distance_l_m is None else distance_l_m, k)
    # |cos| of each ray on each face: the 0-face at φ = 0, the n-face at φ = nπ
    in0, out0 = abs(np.sin(phi_p)), np.abs(np.sin(phi))
    inn, outn = abs(np.sin(n * np.pi - phi_p)), np.abs(np.sin(n * np.pi - phi))
    if rule == "luebbers":
        r0, rn = law(in0 + 0 * phi), law(outn)
    else:
        r0, rn = _placed(law, in0, out0, rule), _placed(law, inn, outn, rule)
    return t1 + t2 + r0[0] * t3 + rn[0] * t4, t1 + t2 + r0[1] * t3 + rn[1] * t4


def away_from_boundaries(phi_p: float) -> np.ndarray:
    """Observation angles (rad) in (0, nπ) at least the gap from every GO boundary."""
    n = N_WEDGE
    phi = np.deg2rad(np.arange(STEP_DEG, n * 180.0, STEP_DEG))
    bounds = np.array([phi_p + np.pi, phi_p - np.pi, np.pi - phi_p, (2 * n - 1) * np.pi - phi_p])
    gap = np.deg2rad(BOUNDARY_GAP_DEG)
    keep = np.all(np.abs(phi[:, None] - bounds[None, :]) >= gap, axis=1)
    keep &= (phi > gap) & (phi < n * np.pi - gap)
    return phi[keep]


def _stats(err_db: np.ndarray) -> dict:
    e = np.abs(err_db)
    return {"angles": int(e.size), "median_abs_db": round(float(np.median(e)), 3),
            "p90_abs_db": round(float(np.percentile(e, 90)), 3),
            "max_abs_db": round(float(e.max()), 3),
            "median_signed_db": round(float(np.median(err_db)), 3)}


def across_the_shadow_boundary(eta_s: complex, law) -> dict:
    """|u| of GO + the uniform K–P diffracted wave (the project's face coefficients, L = ρ)
    against the exact total field (:func:`impedance_wedge_field`) at ρ = ``RHO_M``, dB."""
    k = WAVENUMBER
    n, k_rho = N_WEDGE, k * RHO_M
    out = {}
    for inc in TRANSITION_INCIDENCE_DEG:
        for side, phi_p in (("0-face", np.deg2rad(inc)), ("n-face", n * np.pi - np.deg2rad(inc))):
            boundary = phi_p + np.pi if side == "0-face" else phi_p - np.pi
            into = 1.0 if side == "0-face" else -1.0  # the direction into the shadow
            offsets = np.arange(-10.0, 180.0 * n, 3.0)
            phi = boundary + into * np.deg2rad(offsets)
            keep = (phi > np.deg2rad(2)) & (phi < n * np.pi - np.deg2rad(2))
            phi, offsets = phi[keep], offsets[keep]
            r0 = law(abs(np.sin(phi_p)))
            rn = law(abs(np.sin(n * np.pi - phi_p)))
            for pol, hard in (("soft", False), ("hard", True)):
                exact = np.array([impedance_wedge_field(p, phi_p, n, eta_s, eta_s, k_rho, hard)
                                  for p in phi])
                go = np.where(np.abs(phi - phi_p) < np.pi, np.exp(1j * k_rho * np.cos(phi - phi_p)),
                              0)
                go = go + np.where(phi + phi_p < np.pi,
                                   r0[hard] * np.exp(1j * k_rho * np.cos(phi + phi_p)), 0)
                go = go + np.where(phi + phi_p > (2 * n - 1) * np.pi,
                                   rn[hard] * np.exp(1j * k_rho * np.cos(phi + phi_p
                                                                         - 2 * n * np.pi)), 0)
                d = heuristic(phi, phi_p, law, "average", RHO_M)[hard]
                err = 20 * np.log10(np.abs(go + d * np.exp(-1j * k_rho) / np.sqrt(RHO_M))
                                    / np.abs(exact))
                band = {"lit_10_to_0_deg": offsets < 0, "shadow_0_to_10_deg":
                        (offsets >= 0) & (offsets <= 10), "shadow_beyond_10_deg": offsets > 10}
                out[f"{side}_{inc:g}deg_{pol}"] = {
                    name: _stats(err[mask]) for name, mask in band.items() if mask.any()}
    return out


def run() -> dict:
    k = WAVENUMBER
    eps = relative_permittivity(FREQUENCY_HZ)
    eta_s = 1 / np.sqrt(eps)
    leontovich = leontovich_coefficients(eta_s)
    laws = {rule: leontovich for rule in ("average", "luebbers", "mean_cosine",
                                          "geometric_cosine", "geometric_coefficient")}
    laws["as_built"] = lambda c: fresnel_coefficients(c, eps)
    n = N_WEDGE
    errors: dict = {}
    # incidence from either face (the reciprocal configurations of each other's)
    for inc in INCIDENCE_DEG:
        for phi_p in (np.deg2rad(inc), n * np.pi - np.deg2rad(inc)):
            phi = away_from_boundaries(phi_p)
            # the shadow: neither the incident wave nor a reflection reaches φ
            shadow = ((np.abs(phi - phi_p) > np.pi) & (phi + phi_p > np.pi)
                      & (phi + phi_p < (2 * n - 1) * np.pi))
            for pol in ("soft", "hard"):
                exact = np.array([impedance_wedge_coefficient(p, phi_p, n, eta_s, eta_s, k,
                                                              pol == "hard") for p in phi])
                for rule, law in laws.items():
                    d = heuristic(phi, phi_p, law, "average" if rule == "as_built" else rule)
                    err = 20 * np.log10(np.abs(d[pol == "hard"]) / np.abs(exact))
                    for face in ("all", "grazing" if inc <= 15 else "steep"):
                        errors.setdefault((rule, pol, face, "everywhere"), []).append(err)
                        errors.setdefault((rule, pol, face, "shadow"), []).append(err[shadow])
    table = {f"{rule}_{pol}_{face}_{where}": _stats(np.concatenate(v))
             for (rule, pol, face, where), v in errors.items()}
    return {"frequency_hz": FREQUENCY_HZ, "n": n, "permittivity": [eps.real, eps.imag],
            "surface_impedance": [eta_s.real, eta_s.imag], "incidence_deg": INCIDENCE_DEG,
            "boundary_gap_deg": BOUNDARY_GAP_DEG, "step_deg": STEP_DEG,
            "error_db_heuristic_over_exact": table,
            "total_field_across_the_shadow_boundary": {
                "rho_m": RHO_M, "error_db_project_over_exact":
                    across_the_shadow_boundary(eta_s, leontovich)}}
