"""Road nodes: the drivable graph resampled at a fixed spacing along every edge's geometry.

Every graph intersection is a node, and each street is cut into ``n = max(1, round(L / s))``
equal pieces between its end intersections (so the spacing is within a factor 1 ± 1/(2n) of
``s``). A two-way street whose two directed edges share one geometry gets one set of nodes,
traversed in opposite orders. The default spacing 11.1 m is one second at 40 km/h (DESIGN.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
import pandas as pd
import shapely

from stages.frames import EnuFrame

NODE_SPACING_M = 11.1
RECEIVER_HEIGHT_M = 1.5


@dataclass
class RoadNodes:
    """Nodes and the per-edge node sequences that the router walks.

    Attributes
    ----------
    nodes : DataFrame, one row per node (index = ``node_id`` 0..N-1): ``kind``
        ("intersection"/"edge"), ``osm_node`` (intersections), ``u``, ``v``, ``key`` and
        ``offset_m`` (edge nodes: along the canonical direction u→v), ``e_m``, ``n_m``, ``up_m``
        (antenna), ``lat_deg``, ``lon_deg``, ``in_building`` and ``building_id`` (−1 if none).
    edge_samples : DataFrame, one row per (directed edge, node after its start):
        ``u``, ``v``, ``key``, ``seq``, ``node_id``, ``dist_m`` (spacing to the previous node).
    """

    nodes: pd.DataFrame
    edge_samples: pd.DataFrame

    @property
    def enu_m(self) -> np.ndarray:
        """Antenna positions float64[N, 3]."""
        return self.nodes[["e_m", "n_m", "up_m"]].to_numpy(dtype=float)

    @property
    def n_in_building(self) -> int:
        """Nodes that fall inside a building footprint (flagged, kept)."""
        return int(self.nodes["in_building"].sum())


def resample_graph(
    graph: nx.MultiDiGraph,
    frame: EnuFrame,
    footprints: list[shapely.Polygon] | None = None,
    spacing_m: float = NODE_SPACING_M,
    receiver_height_m: float = RECEIVER_HEIGHT_M,
) -> RoadNodes:
    """Resample a projected road graph (``x``/``y`` ENU, edge ``geometry``) into nodes.

    Parameters
    ----------
    graph : road graph from :func:`stages.city.build_city` (every edge has a geometry).
    frame : its ENU frame, for the nodes' lat/lon.
    footprints : building polygons; nodes inside one are flagged ``in_building``.
    spacing_m : target node spacing along each edge.
    receiver_height_m : antenna height above the road.
    """
    if spacing_m <= 0:
        raise ValueError(f"node spacing must be positive, got {spacing_m}")
    inter_ids = list(graph.nodes)
    index_of = {n: i for i, n in enumerate(inter_ids)}
    xy = [np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in inter_ids])]
    rows_u, rows_v, rows_k, rows_off = [], [], [], []
    samples = []  # per directed edge: (u, v, key, node ids after u, dist)
    canonical: dict = {}
    next_id = len(inter_ids)
    for u, v, k, d in graph.edges(keys=True, data=True):
        geom = d["geometry"]
        fwd = (index_of[u], index_of[v]) <= (index_of[v], index_of[u])
        line = geom if fwd else geom.reverse()
        a, b = (u, v) if fwd else (v, u)
        shape = np.round(shapely.get_coordinates(line.simplify(0.0)), 2)  # collinear points out
        ckey = (a, b, shape.tobytes())
        if ckey not in canonical:
            n_seg = max(1, int(round(line.length / spacing_m)))
            offsets = line.length * np.arange(1, n_seg) / n_seg
            pts = shapely.get_coordinates(shapely.line_interpolate_point(line, offsets))
            ids = np.arange(next_id, next_id + len(offsets))
            next_id += len(offsets)
            xy.append(pts.reshape(-1, 2))
            rows_u += [a] * len(ids)
            rows_v += [b] * len(ids)
            rows_k += [k] * len(ids)
            rows_off.append(offsets)
            canonical[ckey] = (ids, line.length / n_seg)
        interior, step = canonical[ckey]
        seq = np.concatenate([interior if fwd else interior[::-1], [index_of[v]]])
        samples.append((u, v, k, seq, step))

    xy = np.concatenate(xy)
    n_inter = len(inter_ids)
    n_edge = len(xy) - n_inter
    lon, lat = frame.map_lonlat(xy[:, 0], xy[:, 1])
    nodes = pd.DataFrame({
        "kind": ["intersection"] * n_inter + ["edge"] * n_edge,
        "osm_node": pd.array(list(inter_ids) + [None] * n_edge, dtype="Int64"),
        "u": pd.array([None] * n_inter + rows_u, dtype="Int64"),
        "v": pd.array([None] * n_inter + rows_v, dtype="Int64"),
        "key": pd.array([None] * n_inter + rows_k, dtype="Int64"),
        "offset_m": np.concatenate([np.full(n_inter, np.nan), *rows_off]),
        "e_m": xy[:, 0], "n_m": xy[:, 1], "up_m": np.full(len(xy), receiver_height_m),
        "lat_deg": lat, "lon_deg": lon,
    })
    nodes.index.name = "node_id"
    nodes["building_id"] = points_in_footprints(xy, footprints or [])
    nodes["in_building"] = nodes["building_id"] >= 0
    edge_samples = pd.DataFrame({
        "u": np.repeat([s[0] for s in samples], [len(s[3]) for s in samples]),
        "v": np.repeat([s[1] for s in samples], [len(s[3]) for s in samples]),
        "key": np.repeat([s[2] for s in samples], [len(s[3]) for s in samples]),
        "seq": np.concatenate([np.arange(len(s[3])) for s in samples]),
        "node_id": np.concatenate([s[3] for s in samples]).astype(np.int64),
        "dist_m": np.concatenate([np.full(len(s[3]), s[4]) for s in samples]),
    })
    return RoadNodes(nodes=nodes, edge_samples=edge_samples)


def points_in_footprints(xy_m: np.ndarray, footprints: list[shapely.Polygon]) -> np.ndarray:
    """Which footprint contains each point (STRtree query).

    Parameters
    ----------
    xy_m : ndarray [N, 2]
        Map coordinates (east, north), m.
    footprints : list of shapely.Polygon
        Building footprints in the same frame.

    Returns
    -------
    ndarray of int [N]
        Index of the containing footprint, −1 where none.
    """
    out = np.full(len(xy_m), -1, dtype=np.int64)
    if len(footprints) == 0 or len(xy_m) == 0:
        return out
    tree = shapely.STRtree(footprints)
    point_idx, poly_idx = tree.query(shapely.points(xy_m), predicate="within")
    out[point_idx] = poly_idx
    return out
