""":func:`load_ephemeris`: any supported ephemeris file, recognised by its content."""

from __future__ import annotations

import gzip
import itertools
from pathlib import Path

from stages.sky.constellations import CONSTELLATIONS, SYSTEMS, check_systems
from stages.sky.ephemeris import Ephemeris, EphemerisError
from stages.sky.rinex import parse_rinex_nav
from stages.sky.tle import parse_tle, read_satno_map
from stages.sky.yuma import YUMA_BLOCK, parse_yuma

_KINDS = ("a RINEX 2/3/4 navigation file (plain or .gz), a TLE set or a YUMA almanac")


def _text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise EphemerisError(f"{path}: cannot read ephemeris file ({exc})") from None
    if raw[:2] == b"\x1f\x8b":  # gzip, as IGS distributes RINEX (.rnx.gz)
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise EphemerisError(f"{path}: corrupt gzip file ({exc})") from None
    return raw.decode("utf-8", errors="replace")


def load_ephemeris(path: str | Path, constellations=None,
                   satno_map: str | Path | None = None) -> Ephemeris:
    """Read a GNSS ephemeris: RINEX 2/3/4 navigation, TLE set or YUMA almanac (by content).

    Corrupt records are skipped and counted in ``Ephemeris.skipped``; records of SBAS, NavIC
    and of constellations not asked for are counted in ``Ephemeris.skipped_systems``.

    Parameters
    ----------
    path : str or Path
        The ephemeris file (gzip-compressed or not).
    constellations : iterable of str, optional
        System letters to read, a subset of G, E, C, R, J; default every one the file holds.
    satno_map : str or Path, optional
        For a TLE set whose name lines carry no satellite id: a catalogue-number map in the
        format of RTKLIB's ``TLE_GNSS_SATNO.txt``.

    Returns
    -------
    Ephemeris
        Broadcast, TLE or almanac records with ``positions_ecef``, ``span_utc`` and
        ``check_covers``.

    Raises
    ------
    EphemerisError
        The file is none of these formats, holds no usable record, or no record of a
        constellation asked for; the message names the file.
    """
    path = Path(path)
    asked = SYSTEMS if constellations is None else check_systems(constellations)
    text = _text(path)
    lines = text.splitlines()
    head = "\n".join(lines[:5])
    if "RINEX VERSION / TYPE" in head:
        eph = parse_rinex_nav(path, lines, asked)
    elif YUMA_BLOCK.search(head):
        eph = parse_yuma(path, text)
    elif any(ln.startswith("1 ") and nxt.startswith("2 ")  # a set in the first three lines
             for ln, nxt in itertools.pairwise(lines[:4])):
        eph = parse_tle(path, lines, asked,
                        read_satno_map(Path(satno_map)) if satno_map else None)
    else:
        raise EphemerisError(f"{path}: not a GNSS ephemeris (expected {_KINDS})")
    if not eph.ids:
        dropped = eph.drop_summary()
        of = ("" if constellations is None else
              f" of {', '.join(CONSTELLATIONS[s].name for s in asked)}")
        raise EphemerisError(f"{path}: no usable record{of} ("
                             f"{f'skipped: {dropped}' if dropped else 'it holds none'})")
    if constellations is not None:
        missing = [s for s in asked if s not in eph.systems]
        if missing:
            names = ", ".join(f"{CONSTELLATIONS[s].name} ({s})" for s in missing)
            raise EphemerisError(
                f"{path}: no usable record of {names}, which gnss.constellations asks for "
                f"(the file has {', '.join(eph.systems)}); drop "
                f"{'it' if len(missing) == 1 else 'them'} from the list or use a file that "
                "has them")
    return eph
