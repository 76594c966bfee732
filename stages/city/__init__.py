"""The map: buildings with heights and the drivable road graph, from OpenStreetMap files.

A package split by concern: :mod:`~stages.city.osm` (reading and sniffing OSM files, the
drivable graph, the bounding-box clip), :mod:`~stages.city.heights` (the height rules); here the
city model itself — footprints cleaned and projected to the scenario's local ENU map
(:meth:`stages.frames.EnuFrame.map_en`), in metres, with the roads.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import geopandas as gpd
import networkx as nx
import numpy as np
import pandas as pd
import shapely

from stages.city.heights import (
    DEFAULT_LEVELS,
    FEET_M,
    LEVEL_HEIGHT_M,
    TYPE_DEFAULT_LEVELS,
    building_heights,
    parse_height_m,
)
from stages.city.osm import (
    NOT_DRIVABLE_ACCESS,
    NOT_DRIVABLE_HIGHWAY,
    CityError,
    clip_to_bbox,
    read_osm,
    sniff_osm_format,
)
from stages.frames import EnuFrame
from stages.gis import GisError, read_building_file

__all__ = ["DEFAULT_LEVELS", "FEET_M", "LEVEL_HEIGHT_M", "MIN_AREA_M2", "NOT_DRIVABLE_ACCESS",
           "NOT_DRIVABLE_HIGHWAY", "TYPE_DEFAULT_LEVELS", "City", "CityError", "build_city",
           "building_heights", "clean_footprints", "clip_to_bbox", "drivable_length_m",
           "map_proj_string", "parse_height_m", "project_graph", "read_osm", "sniff_osm_format"]

MIN_AREA_M2 = 2.0


@dataclass
class City:
    """Buildings and roads of one area, in the scenario's ENU map (metres).

    Attributes
    ----------
    buildings : GeoDataFrame
        One row per footprint polygon: ``building_id``, ``osm_id``, ``building`` (type),
        ``height_m`` (top above ground), ``base_m`` (bottom), ``height_source`` (rule name),
        ``geometry`` (shapely Polygon in ENU metres).
    graph : networkx.MultiDiGraph
        osmnx-compatible drivable road graph: nodes carry ``x``/``y`` (ENU east/north, m) and
        ``lon``/``lat``; every edge carries a ``geometry`` LineString (ENU) and ``length`` (m).
    frame : EnuFrame
        The local frame; ``graph.graph["crs"]`` is the same map as a PROJ string.
    counts : dict
        How many buildings each height rule served and how many footprints each cleaning
        rule repaired or dropped.
    """

    buildings: gpd.GeoDataFrame
    graph: nx.MultiDiGraph
    frame: EnuFrame
    counts: dict = field(default_factory=dict)



# --------------------------------------------------------------------------- projecting

def map_proj_string(frame: EnuFrame) -> str:
    """The ENU map as a PROJ CRS string.

    Parameters
    ----------
    frame : EnuFrame
        The city's frame.

    Returns
    -------
    str
        The ellipsoidal orthographic projection at the frame origin (the tangent plane).
    """
    return f"+proj=ortho +lat_0={frame.lat0_deg} +lon_0={frame.lon0_deg} +ellps=WGS84 +units=m"


def _to_map(geom, frame: EnuFrame):
    return shapely.transform(geom, lambda xy: np.column_stack(frame.map_en(xy[:, 0], xy[:, 1])))


def project_graph(graph: nx.MultiDiGraph, frame: EnuFrame) -> nx.MultiDiGraph:
    """A lon/lat road graph in the ENU map.

    Parameters
    ----------
    graph : networkx.MultiDiGraph
        osmnx graph, nodes with ``x`` (lon) and ``y`` (lat).
    frame : EnuFrame
        The city's frame.

    Returns
    -------
    networkx.MultiDiGraph
        A copy in ENU metres; every edge gets a ``geometry`` (LineString) and a ``length`` (m).
    """
    g = nx.MultiDiGraph()
    g.graph.update(graph.graph, crs=map_proj_string(frame), simplified=True)
    ids = list(graph.nodes)
    lon = np.array([graph.nodes[n]["x"] for n in ids], dtype=float)
    lat = np.array([graph.nodes[n]["y"] for n in ids], dtype=float)
    east, north = frame.map_en(lon, lat)
    for n, e, no, lo, la in zip(ids, east, north, lon, lat, strict=True):
        attrs = {k: v for k, v in graph.nodes[n].items() if k not in ("geometry",)}
        g.add_node(n, **{**attrs, "x": float(e), "y": float(no), "lon": lo, "lat": la})
    for u, v, k, d in graph.edges(keys=True, data=True):
        geom = d.get("geometry")
        if geom is None:
            geom = shapely.LineString([(graph.nodes[u]["x"], graph.nodes[u]["y"]),
                                       (graph.nodes[v]["x"], graph.nodes[v]["y"])])
        geom = _to_map(geom, frame)
        attrs = {key: val for key, val in d.items() if key not in ("geometry", "length")}
        g.add_edge(u, v, k, **attrs, geometry=geom, length=float(geom.length))
    return g


def clean_footprints(geoms: gpd.GeoSeries, min_area_m2: float = MIN_AREA_M2):
    """Repair and explode footprints into valid Polygons; count what each rule did.

    Returns (polygons: GeoSeries indexed like the input rows, one row per part; counts).
    """
    counts: Counter = Counter()
    invalid = ~geoms.is_valid
    counts["repaired_invalid"] = int(invalid.sum())
    fixed = geoms.where(~invalid, geoms[invalid].make_valid() if invalid.any() else geoms)
    parts = fixed.explode(index_parts=False)
    poly = parts[parts.geom_type == "Polygon"]
    counts["dropped_not_polygon"] = int(len(parts) - len(poly))
    small = poly.area < min_area_m2
    counts["dropped_sliver"] = int(small.sum())
    return poly[~small], counts


def build_city(
    path: str | Path,
    center_latlon: tuple[float, float] | None = None,
    level_height_m: float = LEVEL_HEIGHT_M,
    default_levels: float | None = DEFAULT_LEVELS,
    min_area_m2: float = MIN_AREA_M2,
    buildings_file: str | Path | None = None,
    columns: dict | None = None,
    bbox_deg: tuple[float, float, float, float] | None = None,
    structures_file: str | Path | None = None,
) -> City:
    """Read an OSM file into a :class:`City` in a local ENU map.

    Parameters
    ----------
    path : .osm.pbf, .osm or .osm.bz2 file (format recognised by content).
    center_latlon : origin of the ENU frame; default the centre of the road graph's bounds.
    level_height_m, default_levels, min_area_m2 : height rule and cleaning parameters
        (``default_levels=None``: the median tagged ``building:levels`` of the file).
    buildings_file : a GIS footprint file (:func:`stages.gis.read_building_file`) whose
        buildings replace the OSM ones; the roads still come from ``path``.
    columns : ``height_column``, ``base_column``, ``levels_column`` of that file ("" or
        absent: the defaults of :mod:`stages.gis`).
    bbox_deg : (south, west, north, east) to clip to: road nodes inside it (the largest
        connected part kept), buildings whose centroid is inside it.
    structures_file : a GIS file of raised structures (bridges, viaducts, overhangs; same
        reader and columns as ``buildings_file``), added to the buildings with
        ``structure = True`` (the scene makes them non-reflecting slabs).

    Raises
    ------
    CityError
        Unreadable, truncated or empty files, naming the file.
    """
    path = Path(path)
    tags, graph = read_osm(path)
    gis_counts: dict = {}
    if buildings_file is not None:  # footprints from a GIS file replace OSM's
        try:
            tags, gis_counts = read_building_file(buildings_file, **(columns or {}))
        except GisError as exc:
            raise CityError(str(exc)) from None
    if structures_file is not None:
        try:
            extra, _ = read_building_file(structures_file, **(columns or {}))
        except GisError as exc:
            raise CityError(str(exc)) from None
        extra["id"] = [f"structure:{i}" for i in range(len(extra))]
        frames = [] if tags is None else [tags.assign(structure=False)]
        tags = pd.concat([*frames, extra.assign(structure=True)], ignore_index=True)
    if bbox_deg is not None:
        tags, graph = clip_to_bbox(tags, graph, bbox_deg, path)
    if tags is None or len(tags) == 0:
        raise CityError(f"{buildings_file or path}: the file holds no buildings (empty area?)")
    if center_latlon is None:
        xs = [d["x"] for _, d in graph.nodes(data=True)]
        ys = [d["y"] for _, d in graph.nodes(data=True)]
        center_latlon = (0.5 * (min(ys) + max(ys)), 0.5 * (min(xs) + max(xs)))
    frame = EnuFrame(*center_latlon)

    tags = tags.reset_index(drop=False)
    osm_id = tags["id"] if "id" in tags else tags.get("osmid", pd.Series(range(len(tags))))
    geoms = gpd.GeoSeries(_to_map(np.asarray(tags.geometry.values), frame), index=tags.index,
                          crs=map_proj_string(frame))
    heights = building_heights(tags, level_height_m, default_levels)
    polys, counts = clean_footprints(geoms, min_area_m2)
    rows = heights.loc[polys.index]
    low = (rows["height_m"] <= rows["base_m"]).to_numpy()
    counts["dropped_no_height"] = int(low.sum())
    buildings = gpd.GeoDataFrame({
        "osm_id": osm_id.loc[polys.index].astype(str).to_numpy()[~low],
        "building": tags["building"].loc[polys.index].fillna("yes").astype(str).to_numpy()[~low],
        "height_m": rows["height_m"].to_numpy()[~low],
        "base_m": rows["base_m"].to_numpy()[~low],
        "height_source": rows["height_source"].to_numpy()[~low],
        **({"structure": tags["structure"].loc[polys.index].to_numpy(bool)[~low]}
           if "structure" in tags else {}),
    }, geometry=shapely.orient_polygons(polys.to_numpy()[~low]), crs=map_proj_string(frame))
    if len(buildings) == 0:
        raise CityError(f"{path}: no usable building footprint remains after cleaning {counts}")
    buildings.insert(0, "building_id", np.arange(len(buildings), dtype=np.int32))
    counts.update({f"height_{k}": int(v) for k, v in
                   buildings["height_source"].value_counts().items()})
    counts["buildings"] = len(buildings)
    if "structure" in buildings:
        counts["structures"] = int(buildings["structure"].sum())
    counts["default_levels_used"] = heights.attrs["default_levels"]
    for key, value in gis_counts.items():  # (counts is a Counter: update() would add)
        counts[key] = value
    graph = project_graph(graph, frame)
    counts["road_edges"] = graph.number_of_edges()
    counts["road_nodes"] = graph.number_of_nodes()
    counts["drivable_km"] = round(drivable_length_m(graph) / 1000.0, 3)
    return City(buildings=buildings, graph=graph, frame=frame, counts=dict(counts))


def drivable_length_m(graph: nx.MultiDiGraph) -> float:
    """Total length of the road network, each two-way street counted once.

    Parameters
    ----------
    graph : networkx.MultiDiGraph
        Road graph with edge ``length`` (m).

    Returns
    -------
    float
        Metres.
    """
    seen: set = set()
    total = 0.0
    for u, v, k, d in graph.edges(keys=True, data=True):
        if (v, u, k) in seen and graph.has_edge(v, u, k):
            continue
        seen.add((u, v, k))
        total += d["length"]
    return total
