"""Receiver tracking noise shared by the GPS and LTE ranging models.

- :func:`cn0_dbhz`: carrier-to-noise density of a received power against thermal noise at
  290 K (k·T = −174 dBm/Hz) plus the receiver's noise figure.
- :func:`dll_sigma_chips`: thermal-noise code-tracking error of a noncoherent early-minus-late
  power DLL (Kaplan & Hegarty, *Understanding GPS*, 2nd ed. 2006, eq. 5.65).
"""

from __future__ import annotations

import numpy as np

NOISE_DENSITY_DBM_HZ = -174.0  # k·T at 290 K


def cn0_dbhz(rx_power_dbm, noise_figure_db: float) -> np.ndarray:
    """C/N0 (dB-Hz) of a received power (dBm) against k·T₀ (−174 dBm/Hz) + noise figure (dB).

    Parameters
    ----------
    rx_power_dbm : array_like
        Received signal power at the antenna output, dBm.
    noise_figure_db : float
        Receiver noise figure, dB.

    Returns
    -------
    ndarray
        C/N0 in dB-Hz, same shape as ``rx_power_dbm``.
    """
    return np.asarray(rx_power_dbm, dtype=float) - (NOISE_DENSITY_DBM_HZ + noise_figure_db)


def dll_sigma_chips(cn0_dbhz, loop_bandwidth_hz: float, integration_s: float,
                    spacing_chips: float) -> np.ndarray:
    """Thermal code-tracking σ (chips) of a noncoherent early-minus-late power DLL.

    Kaplan & Hegarty (2006) eq. 5.65: σ² = (B_L d / (2 C/N0)) (1 + 2 / (T C/N0 (2 − d))),
    d the early-late spacing in chips, B_L the loop bandwidth, T the predetection integration.

    Parameters
    ----------
    cn0_dbhz : array_like
        Carrier-to-noise density, dB-Hz.
    loop_bandwidth_hz, integration_s, spacing_chips : float
        B_L (Hz), T (s) and d (chips, 0 < d < 2).

    Returns
    -------
    ndarray
        σ in chips, same shape as ``cn0_dbhz``.
    """
    cn0 = 10.0 ** (np.asarray(cn0_dbhz, dtype=float) / 10.0)
    d = spacing_chips
    var = loop_bandwidth_hz * d / (2 * cn0) * (1 + 2 / (integration_s * cn0 * (2 - d)))
    return np.sqrt(var)
