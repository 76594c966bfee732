"""Polarimetric field tracking along a ray path: antenna polarisation vectors and specular
reflection with the field split into TE and TM parts at every bounce.

Conventions (vectors in ENU, arrays [M, 3]):

- An antenna's polarisation vector for a direction ``d`` (unit, away from the antenna) is the
  spherical unit vector θ̂(d) for ``"V"`` and φ̂(d) for ``"H"`` (θ from the zenith, φ from east
  toward north), as for Sionna RT's isotropic ``"V"``/``"H"`` patterns. The received amplitude is
  the field projected on the receiver's vector for the direction back along the last leg.
- At a reflection with incident direction ``k_i`` and surface normal ``n``: ``s = k_i × n / |·|``
  (TE, perpendicular to the plane of incidence), ``p = s × k`` (TM) for the incident and the
  reflected direction; ``E_r = Γ_TE (E·s) s + Γ_TM (E·p_i) p_r`` with the ITU-R P.2040 eq. 31
  coefficients of :func:`stages.materials.fresnel_coefficients`. This basis makes a perfect
  conductor (Γ_TE → −1, Γ_TM → +1) reverse the tangential field at normal incidence, and both
  parts −E at grazing incidence (Born & Wolf, *Principles of Optics*, §1.5.2).
"""

from __future__ import annotations

import numpy as np

from stages.materials import fresnel_coefficients

POLARIZATIONS = ("V", "H")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def antenna_vector(direction: np.ndarray, polarization: str) -> np.ndarray:
    """Polarisation unit vectors of a ``"V"`` (θ̂) or ``"H"`` (φ̂) antenna.

    Parameters
    ----------
    direction : ndarray [M, 3]
        Unit directions of departure or arrival.
    polarization : str
        ``"V"`` or ``"H"``.

    Returns
    -------
    ndarray [M, 3]
        At the zenith/nadir (θ̂ undefined) the limit from the east.
    """
    d = np.atleast_2d(np.asarray(direction, dtype=float))
    rho = np.hypot(d[:, 0], d[:, 1])
    ux = np.where(rho > 1e-12, d[:, 0] / np.maximum(rho, 1e-300), 1.0)
    uy = np.where(rho > 1e-12, d[:, 1] / np.maximum(rho, 1e-300), 0.0)
    if polarization == "V":  # θ̂ = (cos θ cos φ, cos θ sin φ, −sin θ)
        return np.column_stack([d[:, 2] * ux, d[:, 2] * uy, -rho])
    if polarization == "H":  # φ̂ = (−sin φ, cos φ, 0)
        return np.column_stack([-uy, ux, np.zeros(len(d))])
    raise ValueError(f"polarization {polarization!r}: expected one of {POLARIZATIONS}")


def te_basis(k_in: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """TE unit vectors s = k_i × n / |k_i × n|.

    Parameters
    ----------
    k_in : ndarray [M, 3]
        Unit incident directions.
    normal : ndarray [M, 3]
        Unit surface normals.

    Returns
    -------
    ndarray [M, 3]
        At normal incidence any unit vector ⊥ k_i (TE and TM then coincide physically).
    """
    s = np.cross(k_in, normal)
    small = np.linalg.norm(s, axis=1) < 1e-9
    if small.any():
        helper = np.where(np.abs(k_in[small, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
        s[small] = np.cross(k_in[small], helper)
    return _unit(s)


def reflect_field(field: np.ndarray, k_in: np.ndarray, normal: np.ndarray,
                  eta: complex) -> tuple[np.ndarray, np.ndarray]:
    """Field and direction after a specular reflection (TE/TM split, ITU-R P.2040).

    Parameters
    ----------
    field : ndarray of complex [M, 3]
        Incident field.
    k_in : ndarray [M, 3]
        Unit incident directions.
    normal : ndarray [M, 3]
        Unit surface normals (either side).
    eta : complex
        Complex relative permittivity of the half-space.

    Returns
    -------
    (field, k_out) : tuple of ndarray [M, 3]
        Reflected field (complex) and direction.
    """
    cos_i = np.abs(np.einsum("ij,ij->i", k_in, normal))
    te, tm = fresnel_coefficients(cos_i, eta)
    k_out = k_in - 2.0 * np.einsum("ij,ij->i", k_in, normal)[:, None] * normal
    s = te_basis(k_in, normal)
    p_in, p_out = np.cross(s, k_in), np.cross(s, k_out)
    e_s = np.einsum("ij,ij->i", field, s)
    e_p = np.einsum("ij,ij->i", field, p_in)
    return (te * e_s)[:, None] * s + (tm * e_p)[:, None] * p_out, k_out
