"""The map: buildings with heights and the drivable road graph, from OpenStreetMap files.

Sources, recognised by content (not by name): ``.osm.pbf`` (read with pyrosm) and OSM XML,
plain or bz2-compressed (read with osmnx). Everything is projected to the scenario's local ENU
map (:meth:`stages.frames.EnuFrame.map_en`), in metres.

Building height rules, in order (DESIGN.md §3 "city"); the rule that applied is kept per building:

``height_tag``     the ``height`` tag ("12", "12 m", "40'", "12;15" → the largest value)
``levels``         ``building:levels`` × level height (3.0 m) + roof (``roof:height`` or
                   ``roof:levels`` × level height, else 0)
``type_default``   a default number of levels by building type (:data:`TYPE_DEFAULT_LEVELS`)
``default``        the default number of levels: given, or (``None``) the median
                   ``building:levels`` of the file's tagged buildings — the local building
                   stock is the best guess for its untagged neighbours (3 if < 10 are tagged)

The base of the extrusion is ``min_height`` (or ``building:min_level`` × level height), else 0;
a default height is added on top of the base ("min_height-aware").
"""

from __future__ import annotations

import bz2
import json
import re
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import geopandas as gpd
import networkx as nx
import numpy as np
import pandas as pd
import shapely

from stages.frames import EnuFrame
from stages.gis import GisError, read_building_file

LEVEL_HEIGHT_M = 3.0
DEFAULT_LEVELS = 3.0
# Small structures are single-storey, houses two; everything else falls to DEFAULT_LEVELS.
TYPE_DEFAULT_LEVELS = {
    "garage": 1.0, "garages": 1.0, "shed": 1.0, "carport": 1.0, "hut": 1.0, "kiosk": 1.0,
    "roof": 1.0, "service": 1.0, "transformer_tower": 1.0, "toilets": 1.0, "cabin": 1.0,
    "house": 2.0, "detached": 2.0, "semidetached_house": 2.0, "bungalow": 1.0, "terrace": 2.0,
}
MIN_AREA_M2 = 2.0
FEET_M = 0.3048

# osmnx's "drive" network filter (osmnx settings, network_type="drive"): highway values a
# car cannot use, and access values that close a way to the public.
NOT_DRIVABLE_HIGHWAY = frozenset({
    "abandoned", "bridleway", "bus_guideway", "construction", "corridor", "cycleway",
    "elevator", "escalator", "footway", "no", "path", "pedestrian", "planned", "platform",
    "proposed", "raceway", "razed", "service", "steps", "track", "busway", "via_ferrata",
})
NOT_DRIVABLE_ACCESS = frozenset({"private", "no"})


class CityError(ValueError):
    """An OSM input that cannot become a city model; the message names the file."""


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


def parse_height_m(value) -> float | None:
    """Height in metres from an OSM ``height``-like tag value.

    Accepts "12", "12.5", "12,5", "12 m", "12m", "40'", "40 ft", "12'6\"", and lists "3;5" (the
    largest value: a building is as tall as its tallest part).

    Parameters
    ----------
    value : object
        The tag value (str, number or None).

    Returns
    -------
    float or None
        Metres; None when unparseable, non-positive or non-finite.
    """
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return None
    if isinstance(value, int | float):
        return float(value) if value > 0 else None
    parts = [p for p in str(value).split(";") if p.strip()]
    heights = [h for h in (_parse_single_height(p) for p in parts) if h is not None]
    return max(heights) if heights else None


_FEET_INCHES = re.compile(r"^(\d+(?:\.\d+)?)\s*(?:'|ft|feet)\s*(?:(\d+(?:\.\d+)?)\s*(?:\"|in))?$")
_METRES = re.compile(r"^(\d+(?:\.\d+)?)\s*(?:m|meters?|metres?)?$")


def _parse_single_height(text: str) -> float | None:
    s = text.strip().lower().replace(",", ".")
    if m := _FEET_INCHES.match(s):
        h = float(m.group(1)) * FEET_M + float(m.group(2) or 0.0) * FEET_M / 12.0
    elif m := _METRES.match(s):
        h = float(m.group(1))
    else:
        return None
    return h if h > 0 else None


def _parse_levels(value) -> float | None:
    """Number of levels from a ``building:levels``-like value ("5", "5.5", "3;4" → 4)."""
    return parse_height_m(value)  # same grammar without units; "5 m" levels are rare


def building_heights(
    tags: pd.DataFrame,
    level_height_m: float = LEVEL_HEIGHT_M,
    default_levels: float | None = DEFAULT_LEVELS,
) -> pd.DataFrame:
    """Top height, base height and rule name per building, from its OSM tags.

    Parameters
    ----------
    tags : DataFrame
        One row per building with any of the columns ``height``, ``building:levels``,
        ``roof:height``, ``roof:levels``, ``min_height``, ``building:min_level``, ``building``.

    Returns
    -------
    DataFrame with ``height_m`` (top above ground), ``base_m`` and ``height_source``.
    """
    def col(name):
        return tags[name] if name in tags else pd.Series([None] * len(tags), index=tags.index)

    height = col("height").map(parse_height_m)
    levels = col("building:levels").map(_parse_levels)
    roof = col("roof:height").map(parse_height_m)
    roof = roof.fillna(col("roof:levels").map(_parse_levels) * level_height_m).fillna(0.0)
    base = col("min_height").map(parse_height_m)
    base = base.fillna(col("building:min_level").map(_parse_levels) * level_height_m)
    base = base.fillna(0.0).astype(float)
    kind = col("building").fillna("yes").astype(str)
    type_levels = kind.map(TYPE_DEFAULT_LEVELS)
    if default_levels is None:
        tagged = levels.dropna()
        default_levels = float(tagged.median()) if len(tagged) >= 10 else DEFAULT_LEVELS

    out = pd.DataFrame(index=tags.index)
    out["height_source"] = np.select(
        [height.notna(), levels.notna(), type_levels.notna()],
        ["height_tag", "levels", "type_default"], "default")
    from_levels = levels * level_height_m + roof
    from_default = base + type_levels.fillna(default_levels) * level_height_m
    out["height_m"] = height.fillna(from_levels).fillna(from_default).astype(float)
    out["base_m"] = base
    out.attrs["default_levels"] = default_levels
    return out


# --------------------------------------------------------------------------- reading files

def sniff_osm_format(path: Path) -> str:
    """The OSM file format by the file's first bytes.

    Parameters
    ----------
    path : Path
        An OSM extract.

    Returns
    -------
    str
        "pbf", "xml", "xml.bz2", "xml.gz" or "xml.xz".

    Raises
    ------
    CityError
        The file is none of these (or cannot be read); the message names it.
    """
    path = Path(path)
    if not path.is_file():
        raise CityError(f"{path}: no such OSM file")
    head = path.read_bytes()[:64]
    if head.startswith(b"BZh"):
        return "xml.bz2"
    if head.startswith(b"\x1f\x8b"):
        return "xml.gz"
    if head.startswith(b"\xfd7zXZ\x00"):
        return "xml.xz"
    if head.lstrip().startswith((b"<?xml", b"<osm")):
        return "xml"
    if b"OSMHeader" in head:
        return "pbf"
    raise CityError(f"{path}: not an OpenStreetMap file (expected .osm.pbf or OSM XML, plain "
                    f"or bz2/gzip/xz-compressed); first bytes {head[:16]!r}")


def _read_pbf(path: Path) -> tuple[pd.DataFrame, nx.MultiDiGraph]:
    import pyrosm  # heavy import, only for this path

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            osm = pyrosm.OSM(str(path))
            buildings = osm.get_buildings()
            net = osm.get_network(network_type="driving", nodes=True)
        except Exception as exc:  # pyrosm raises bare errors on truncated blobs
            raise CityError(f"{path}: cannot read the .osm.pbf file ({type(exc).__name__}: "
                            f"{exc}); is it truncated or corrupt?") from exc
        if net is None or net[1] is None or len(net[1]) == 0:
            raise CityError(f"{path}: the file holds no drivable roads (empty area?)")
        graph = osm.to_graph(*net, graph_type="networkx", osmnx_compatible=True,
                             retain_all=False)
    buildings = _expand_pyrosm_tags(buildings) if buildings is not None else None
    return buildings, graph


def _expand_pyrosm_tags(buildings: gpd.GeoDataFrame) -> gpd.GeoDataFrame:
    """pyrosm keeps uncommon tags as a JSON string in ``tags``: lift the height-related ones."""
    wanted = ("roof:height", "roof:levels", "min_height", "building:min_level", "height",
              "building:levels")
    extra = buildings.get("tags")
    if extra is None:
        return buildings
    parsed = extra.map(lambda s: json.loads(s) if isinstance(s, str) and s else {})
    for key in wanted:
        values = parsed.map(lambda d, k=key: d.get(k))
        if key in buildings:
            buildings[key] = buildings[key].where(buildings[key].notna(), values)
        else:
            buildings[key] = values
    return buildings


def _read_compressed_xml(path: Path, fmt: str) -> tuple[pd.DataFrame, nx.MultiDiGraph]:
    """gzip / xz OSM XML: decompressed to a temporary .osm file (osmnx reads plain or bz2)."""
    import gzip
    import lzma
    import shutil
    import tempfile

    opener = gzip.open if fmt == "xml.gz" else lzma.open
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(tmp) / "area.osm"
        try:
            with opener(path, "rb") as src, open(plain, "wb") as dst:
                shutil.copyfileobj(src, dst)
        except (OSError, EOFError, lzma.LZMAError) as exc:
            raise CityError(f"{path}: cannot decompress the OSM XML file "
                            f"({type(exc).__name__}: {exc}); is it truncated?") from None
        try:
            return _read_xml(plain)
        except CityError as exc:
            raise CityError(str(exc).replace(str(plain), str(path))) from None


def _read_xml(path: Path) -> tuple[pd.DataFrame, nx.MultiDiGraph]:
    import osmnx as ox

    if sniff_osm_format(path) == "xml.bz2" and path.suffix != ".bz2":
        raise CityError(f"{path}: bz2-compressed OSM XML must be named *.osm.bz2 (osmnx "
                        "chooses the decompressor by suffix)")
    try:
        if path.suffix == ".bz2":
            bz2.BZ2File(path).read()  # fail early and clearly on a truncated archive
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            graph = ox.graph_from_xml(path, simplify=False, retain_all=True)
            try:
                buildings = ox.features_from_xml(path, tags={"building": True})
            except ox._errors.InsufficientResponseError:
                buildings = None
    except CityError:
        raise
    except Exception as exc:
        raise CityError(f"{path}: cannot read the OSM XML file ({type(exc).__name__}: {exc}); "
                        "is it truncated or corrupt?") from exc
    graph = _drivable_subgraph(graph)
    if graph.number_of_edges() == 0:
        raise CityError(f"{path}: the file holds no drivable roads (empty area?)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        graph = ox.simplify_graph(graph)
    return buildings, graph


def clip_to_bbox(tags: gpd.GeoDataFrame | None, graph: nx.MultiDiGraph, bbox_deg, path
                 ) -> tuple[gpd.GeoDataFrame | None, nx.MultiDiGraph]:
    """Buildings (lon/lat) whose centroid lies in ``bbox_deg`` = (south, west, north, east),
    and the largest connected part of the road graph's nodes inside it; CityError if no road
    remains."""
    south, west, north, east = bbox_deg
    inside = [n for n, d in graph.nodes(data=True)
              if south <= d["y"] <= north and west <= d["x"] <= east]
    graph = graph.subgraph(inside).copy()
    if graph.number_of_edges() == 0:
        raise CityError(f"{path}: no drivable road inside area.bbox {list(bbox_deg)}")
    graph = graph.subgraph(max(nx.weakly_connected_components(graph), key=len)).copy()
    if tags is not None and len(tags):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # centroids in degrees: only compared with the box
            c = tags.geometry.centroid
        tags = tags[((c.y >= south) & (c.y <= north) & (c.x >= west) & (c.x <= east)).values]
    return tags, graph


def _first(value):
    return value[0] if isinstance(value, list) else value


def _drivable_subgraph(graph: nx.MultiDiGraph) -> nx.MultiDiGraph:
    """Edges a car may use (osmnx "drive" rules), largest weakly connected part."""
    drop = [
        (u, v, k) for u, v, k, d in graph.edges(keys=True, data=True)
        if _first(d.get("highway")) in NOT_DRIVABLE_HIGHWAY or d.get("highway") is None
        or _first(d.get("access")) in NOT_DRIVABLE_ACCESS
        or _first(d.get("motor_vehicle")) == "no"
    ]
    graph = graph.copy()
    graph.remove_edges_from(drop)
    graph.remove_nodes_from([n for n in list(graph.nodes) if graph.degree(n) == 0])
    if graph.number_of_nodes():
        keep = max(nx.weakly_connected_components(graph), key=len)
        graph = graph.subgraph(keep).copy()
    return graph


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
    fmt = sniff_osm_format(path)
    tags, graph = (_read_pbf(path) if fmt == "pbf" else _read_compressed_xml(path, fmt)
                   if fmt in ("xml.gz", "xml.xz") else _read_xml(path))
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
