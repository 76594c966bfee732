"""GLONASS broadcast orbits: the state vector at t_b, integrated by 4th-order Runge–Kutta.

The GLONASS ICD (Edition 5.1, 2008, §A.3.1.2) user algorithm in the PZ-90 Earth-fixed frame:

    ẍ = −μ x/r³ − (3/2) J₂ μ a_e² x/r⁵ (1 − 5z²/r²) + ω² x + 2ω ẏ + ẍ_ls
    ÿ = −μ y/r³ − (3/2) J₂ μ a_e² y/r⁵ (1 − 5z²/r²) + ω² y − 2ω ẋ + ÿ_ls
    z̈ = −μ z/r³ − (3/2) J₂ μ a_e² z/r⁵ (3 − 5z²/r²) + z̈_ls

with the broadcast luni-solar accelerations (ẍ_ls, ÿ_ls, z̈_ls) held constant over the record's
interval. PZ-90.11 and WGS-84 (G1762) agree to a few centimetres, below what a broadcast
orbit resolves, so positions are used as ECEF without a transformation. RINEX writes t_b in
UTC (the ICD's UTC(SU) + 3 h, less the 3 h); GLONASS L1OF carriers are 1602 + k·0.5625 MHz
(ICD §3.3.1.1), k the record's frequency channel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.sky.ephemeris import RecordEphemeris

MU_M3_S2 = 398600.4418e9  # GLONASS ICD 5.1 §3.1.3, PZ-90
A_E_M = 6378136.0  # semi-major axis of PZ-90
J2 = 1082625.75e-9  # second zonal harmonic of PZ-90
OMEGA_RAD_S = 7.292115e-5  # Earth rotation rate of PZ-90
RK4_STEP_S = 60.0  # the ICD's example integrates in steps of a few tens of seconds
L1OF_BASE_HZ = 1602.0e6  # ICD §3.3.1.1
L1OF_CHANNEL_STEP_HZ = 0.5625e6


def l1of_carrier_hz(channel) -> np.ndarray:
    """L1OF carrier of frequency channel k: 1602 + k·0.5625 MHz (GLONASS ICD 5.1 §3.3.1.1)."""
    return L1OF_BASE_HZ + np.asarray(channel, dtype=float) * L1OF_CHANNEL_STEP_HZ


def _derivative(state: np.ndarray, acc_ls: np.ndarray) -> np.ndarray:
    """d/dt of [x, y, z, ẋ, ẏ, ż] [K, 6] (m, m/s) in PZ-90 (ICD 5.1 §A.3.1.2)."""
    x, y, z, vx, vy, vz = state.T
    r2 = x * x + y * y + z * z
    r = np.sqrt(r2)
    mu_r3 = MU_M3_S2 / (r2 * r)
    j2 = 1.5 * J2 * MU_M3_S2 * A_E_M**2 / (r2 * r2 * r)
    z2 = 5.0 * z * z / r2
    w2 = OMEGA_RAD_S**2
    ax = -mu_r3 * x - j2 * x * (1.0 - z2) + w2 * x + 2.0 * OMEGA_RAD_S * vy + acc_ls[:, 0]
    ay = -mu_r3 * y - j2 * y * (1.0 - z2) + w2 * y - 2.0 * OMEGA_RAD_S * vx + acc_ls[:, 1]
    az = -mu_r3 * z - j2 * z * (3.0 - z2) + acc_ls[:, 2]
    return np.stack([vx, vy, vz, ax, ay, az], axis=-1)


def integrate_state(state: np.ndarray, acc_ls: np.ndarray, dt_s: np.ndarray,
                    max_step_s: float = RK4_STEP_S) -> np.ndarray:
    """The GLONASS equations of motion integrated from t_b by dt_s, by classical RK4.

    Parameters
    ----------
    state : ndarray [K, 6]
        Position (m) and velocity (m/s) at t_b, PZ-90.
    acc_ls : ndarray [K, 3]
        Broadcast luni-solar accelerations, m/s².
    dt_s : ndarray [K]
        Time from t_b, s (either sign).
    max_step_s : float
        Longest step; every row takes the same number of equal steps.

    Returns
    -------
    ndarray [K, 6]
        Position and velocity at t_b + dt_s.
    """
    s = np.array(state, dtype=float)
    dt_s = np.asarray(dt_s, dtype=float)
    n = max(int(np.ceil(np.max(np.abs(dt_s), initial=0.0) / max_step_s)), 1)
    h = (dt_s / n)[:, None]
    for _ in range(n):
        k1 = _derivative(s, acc_ls)
        k2 = _derivative(s + 0.5 * h * k1, acc_ls)
        k3 = _derivative(s + 0.5 * h * k2, acc_ls)
        k4 = _derivative(s + h * k3, acc_ls)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return s


@dataclass
class GlonassEphemeris(RecordEphemeris):
    """GLONASS broadcast records: ``toe_gps_s`` is t_b in GPS seconds; ``state`` float[R, 6]
    (PZ-90 m, m/s) and ``acc_ls`` float[R, 3] (m/s²) at t_b; ``channel`` int[R] the L1OF
    frequency channel k."""

    state: np.ndarray = None
    acc_ls: np.ndarray = None
    channel: np.ndarray = None

    def propagate(self, records, dt_s):
        """Positions [K, 3] by :func:`integrate_state`."""
        return integrate_state(self.state[records], self.acc_ls[records], dt_s)[:, :3]

    def channels(self) -> dict[str, int]:
        """Frequency channel k of each satellite (its latest record's)."""
        latest = np.argsort(self.toe_gps_s, kind="stable")
        return {self.ids[self.prn_index[r]]: int(self.channel[r]) for r in latest}
