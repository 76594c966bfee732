"""Vectorised broadcast-orbit propagation vs a per-epoch Python loop over the same work."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.common import best_of
from stages.sky import load_ephemeris, utc_from_gps_seconds

NAV = Path(__file__).resolve().parents[1].parent / "shared/data/gnss/brdc1180.21n"


def run() -> dict:
    eph = load_ephemeris(NAV)
    # one day at 30 s around the file's records: every epoch selects, per PRN, its nearest record
    t0 = eph.toe_gps_s.min()
    times = utc_from_gps_seconds(t0 + np.arange(2880) * 30.0)
    eph.fit_s[:] = 2 * 86400.0  # let every record serve the whole day: same work everywhere
    vec = best_of(lambda: eph.positions_ecef(times), 3)
    loop_times = times[:288]
    loop = best_of(lambda: [eph.positions_ecef(loop_times[k:k + 1])
                            for k in range(len(loop_times))], 1) * (len(times) / len(loop_times))
    ids, xyz = eph.positions_ecef(times)
    return {"satellites": len(ids), "epochs": len(times),
            "finite": int(np.isfinite(xyz).all(-1).sum()),
            "vectorised_s": round(vec, 4), "per_epoch_loop_s": round(loop, 4),
            "speedup": round(loop / vec, 1),
            "note": "loop timed over 288 epochs and scaled to 2,880; best of 3 (vectorised)"}
