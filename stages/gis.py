"""Building footprints from GIS files: GeoPackage, GeoParquet, GeoJSON, Shapefile, any CRS.

The file's height, base-height and storey columns are mapped onto the OSM tags the city's
height rules read (``height``, ``min_height``, ``building:levels``), so one rule set serves
both sources (:func:`stages.city.building_heights`). Column defaults cover the common
schemas: PLATEAU (``measuredHeight``, ``storeysAboveGround``), Overture Maps (``height``,
``min_height``, ``num_floors``), OSM exports (``building:levels``). Unknown-value markers
(PLATEAU's −9999 and the like) count as absent and are counted.
"""

from __future__ import annotations

from pathlib import Path

import geopandas as gpd
import numpy as np
import pandas as pd

HEIGHT_COLUMNS = ("measuredHeight", "height", "HEIGHT", "bldg_height")
BASE_COLUMNS = ("min_height", "minHeight", "base_height")
LEVEL_COLUMNS = ("storeysAboveGround", "num_floors", "building:levels", "levels")
UNKNOWN_MARKERS = (-9999.0, -999.0, 9999.0)  # PLATEAU and cadastres mark unknowns so
SUFFIXES = (".gpkg", ".parquet", ".geoparquet", ".geojson", ".json", ".shp", ".fgb")


class GisError(ValueError):
    """A building file that cannot be used; the message names the file."""


def _column(frame: pd.DataFrame, chosen: str, defaults: tuple[str, ...], path: Path,
            what: str) -> str | None:
    if chosen:
        if chosen not in frame:
            raise GisError(f"{path}: no column {chosen!r} for the {what} (columns: "
                           f"{', '.join(map(str, frame.columns))})")
        return chosen
    return next((c for c in defaults if c in frame), None)


def read_building_file(path: str | Path, height_column: str = "", base_column: str = "",
                       levels_column: str = "") -> tuple[gpd.GeoDataFrame, dict]:
    """Footprints of a GIS file as OSM-like building tags, in lon/lat (EPSG:4326).

    Parameters
    ----------
    path : str or Path
        GeoPackage, GeoParquet, GeoJSON, FlatGeobuf or Shapefile with a CRS.
    height_column, base_column, levels_column : str
        Column names; "" picks the first present of :data:`HEIGHT_COLUMNS`,
        :data:`BASE_COLUMNS`, :data:`LEVEL_COLUMNS`.

    Returns
    -------
    (GeoDataFrame, dict)
        Columns ``height``, ``min_height``, ``building:levels`` (float, None where absent or
        an unknown marker), ``building``, ``id``; and counts: ``gis_rows``,
        ``gis_unknown_values``, ``gis_columns`` (which columns were used).

    Raises
    ------
    GisError
        Unreadable file, no CRS, no polygon, a named column that is absent.
    """
    path = Path(path)
    try:
        frame = (gpd.read_parquet(path) if path.suffix in (".parquet", ".geoparquet")
                 else gpd.read_file(path))
    except Exception as exc:  # pyogrio / pyarrow raise many types on bad files
        raise GisError(f"{path}: cannot read the building file ({type(exc).__name__}: "
                       f"{exc})") from None
    if frame.crs is None:
        raise GisError(f"{path}: the building file has no CRS (its coordinates cannot be "
                       f"placed)")
    polygonal = frame.geometry.geom_type.isin(("Polygon", "MultiPolygon"))
    if not polygonal.any():
        raise GisError(f"{path}: no polygon footprint in the file")
    frame = frame[polygonal].to_crs("EPSG:4326")
    used = {what: _column(frame, chosen, defaults, path, what) for what, chosen, defaults in (
        ("height", height_column, HEIGHT_COLUMNS), ("base height", base_column, BASE_COLUMNS),
        ("storeys", levels_column, LEVEL_COLUMNS))}
    tags = gpd.GeoDataFrame({"id": [f"gis:{i}" for i in range(len(frame))],
                             "building": "yes"}, geometry=frame.geometry.to_numpy(),
                            crs="EPSG:4326")
    unknown = 0
    for tag, what in (("height", "height"), ("min_height", "base height"),
                      ("building:levels", "storeys")):
        values = (pd.to_numeric(frame[used[what]], errors="coerce").to_numpy(dtype=float, copy=True)
                  if used[what] else np.full(len(frame), np.nan))
        marker = np.isin(values, UNKNOWN_MARKERS) | (values < 0)
        unknown += int(marker.sum())
        values[marker] = np.nan
        tags[tag] = [None if np.isnan(v) else float(v) for v in values]
    return tags, {"gis_rows": len(frame), "gis_unknown_values": unknown,
                  "gis_columns": {k: v for k, v in used.items() if v}}
