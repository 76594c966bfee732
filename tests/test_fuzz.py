"""Readers over mutated real files: only the project's own error types may escape.

Each real file is truncated at a random byte, has random bytes flipped, or loses / repeats
random lines (seeded); the reader must either read it or raise its documented error.
"""

import bz2
import time

import numpy as np
import pytest

from pipeline.config import ConfigError, load_config
from stages.city import CityError, build_city
from stages.lte import BaseStationError, read_base_stations
from stages.sky import EphemerisError, load_ephemeris
from tests.conftest import ROOT, shared_file


def mutations(data: bytes, n: int, seed: int):
    """n mutated copies of ``data``."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        kind = k % 4
        if kind == 0:  # truncation
            yield data[:int(rng.integers(0, len(data)))]
        elif kind == 1:  # byte flips
            b = bytearray(data)
            for i in rng.integers(0, len(b), int(rng.integers(1, 6))):
                b[i] = int(rng.integers(0, 256))
            yield bytes(b)
        else:  # deleted (2) or repeated (3) lines
            lines = data.split(b"\n")
            picks = np.unique(rng.integers(0, len(lines), int(rng.integers(1, 4))))
            for i in picks[::-1]:
                if kind == 2:
                    del lines[i]
                else:
                    lines.insert(i, lines[i])
            yield b"\n".join(lines)


def _fuzz(tmp_path, name: str, data: bytes, n: int, read, allowed, seed: int = 0) -> int:
    t0, escaped = time.perf_counter(), []
    for k, blob in enumerate(mutations(data, n, seed)):
        p = tmp_path / f"{k}-{name}"
        p.write_bytes(blob)
        try:
            read(p)
        except allowed:
            pass
        except Exception as exc:  # noqa: BLE001 (the point of the test)
            escaped.append(f"case {k}: {type(exc).__name__}: {exc}"[:300])
    assert not escaped, "\n".join(escaped)
    return time.perf_counter() - t0


def test_ephemeris_readers(tmp_path):
    tle = (ROOT / "data/ephemeris/gnss_tle_20201201.txt").read_bytes()
    rinex2 = shared_file("gnss/brdc1180.21n").read_bytes()
    rinex3 = shared_file("gnss/BRDC00IGS_R_20201360000_01D_MN.rnx").read_bytes()[:120_000]
    yuma = _yuma_text().encode()
    seconds = sum(_fuzz(tmp_path, name, data, n, load_ephemeris, EphemerisError, seed)
                  for seed, (name, data, n) in enumerate((
                      ("g.tle", tle, 80), ("g.21n", rinex2, 60), ("g.rnx", rinex3, 40),
                      ("g.alm", yuma, 60))))
    assert seconds < 60


def test_base_station_readers(tmp_path):
    project = (ROOT / "data/cells/helsinki_sample.csv").read_bytes()
    ocid = b"\n".join(shared_file("cells/opencellid-diff-2022-09-10-sample-nonUS.csv")
                      .read_bytes().split(b"\n")[:400])
    for seed, (name, data) in enumerate((("p.csv", project), ("o.csv", ocid))):
        _fuzz(tmp_path, name, data, 60, read_base_stations, BaseStationError, seed)


def test_scenario_reader(tmp_path):
    text = (ROOT / "data/scenarios/helsinki.toml").read_bytes()
    _fuzz(tmp_path, "s.toml", text, 80, load_config, ConfigError)


@pytest.mark.slow
def test_osm_readers(tmp_path):
    xml = bz2.decompress(shared_file("osm/West-Oakland.osm.bz2").read_bytes())
    pbf = shared_file("osm/bayfront_singapore.osm.pbf").read_bytes()
    _fuzz(tmp_path, "w.osm", xml, 12, build_city, CityError)
    _fuzz(tmp_path, "b.osm.pbf", pbf, 8, build_city, CityError, seed=1)


def _yuma_text() -> str:
    """A YUMA almanac of every satellite of the shared broadcast file (its first records)."""
    eph = load_ephemeris(shared_file("gnss/brdc1180.21n"))
    blocks = []
    for s, prn in enumerate(eph.ids):
        r = int(np.flatnonzero(eph.prn_index == s)[0])
        e = eph.elements[r]
        week = int(eph.toe_gps_s[r] // 604800)
        blocks.append(
            f"******** Week {week % 1024} almanac for PRN-{prn[1:]} ********\n"
            f"ID:                         {prn[1:]}\nHealth:                     000\n"
            f"Eccentricity:               {e[1]:.10E}\n"
            f"Time of Applicability(s):  {e[15]:.4f}\n"
            f"Orbital Inclination(rad):   {e[2]:.10f}\n"
            f"Rate of Right Ascen(r/s):  {e[7]:.10E}\n"
            f"SQRT(A)  (m 1/2):           {e[0]:.6f}\n"
            f"Right Ascen at Week(rad):  {e[3]:.10E}\n"
            f"Argument of Perigee(rad):   {e[4]:.10f}\n"
            f"Mean Anom(rad):             {e[5]:.10E}\n"
            "Af0(s):                     0.0\nAf1(s/s):                   0.0\n"
            f"week:                        {week % 1024}\n\n")
    return "".join(blocks)
