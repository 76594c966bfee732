"""A small SP3-c/d reader for the orbit truth tests (positions only, GPS time)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.sky import civil_gps_seconds


def read_sp3(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(epochs in GPS seconds [T], {"G01": xyz_m[T, 3] with NaN for missing}) of an SP3 file."""
    epochs: list[float] = []
    rows: dict[str, dict[int, list[float]]] = {}
    for line in Path(path).read_text().splitlines():
        if line.startswith("*  "):
            f = line[3:].split()
            epochs.append(civil_gps_seconds(*f[:5], f[5]))
        elif line.startswith("P") and epochs:
            sat = line[1:4].replace(" ", "0")
            xyz = [float(line[4 + 14 * k:18 + 14 * k]) for k in range(3)]
            if all(abs(v) > 1e-6 and abs(v) < 9e5 for v in xyz):  # 0.000000 = missing
                rows.setdefault(sat, {})[len(epochs) - 1] = xyz
    out = {}
    for sat, by_epoch in rows.items():
        arr = np.full((len(epochs), 3), np.nan)
        for k, xyz in by_epoch.items():
            arr[k] = np.array(xyz) * 1e3
        out[sat] = arr
    return np.array(epochs), out
