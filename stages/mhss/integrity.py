"""Integrity at K receivers: the measurement model and MHSS together, with what each fault
rests on — what the integrity stage computes per node chunk and ``integroute sky --points``
per point."""

from __future__ import annotations

import numpy as np

from stages.mhss.measurements import (
    LteRanging,
    Measurements,
    SatelliteSky,
    build_measurements,
    event_systems,
    fault_kinds,
)
from stages.mhss.solver import IntegrityParams, MHSSResult, solve
from stages.reception import GnssReceiver


def measure_and_solve(atlas, enu_m: np.ndarray, sky: SatelliteSky, lte: LteRanging,
                      receiver: GnssReceiver, params: IntegrityParams,
                      clock: str = "per_constellation"
                      ) -> tuple[Measurements, MHSSResult, np.ndarray]:
    """(Measurements, MHSSResult, fault kinds [K, T]) of the K receivers ``enu_m`` [K, 3]
    whose atlas rows are ``atlas`` (:func:`stages.mhss.build_measurements`, then
    :func:`stages.mhss.solve`, then :func:`stages.mhss.fault_kinds`)."""
    m = build_measurements(atlas, np.arange(len(enu_m)), enu_m, sky, lte, receiver, clock)
    r = solve(m.G, m.sigma_m, m.bias_m, m.valid, params, system=event_systems(m.kinds))
    return m, r, fault_kinds(r, m.kinds, m.bias_m)
