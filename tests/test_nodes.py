import networkx as nx
import numpy as np
import pytest
import shapely

from stages.frames import EnuFrame
from stages.nodes import resample_graph


def _line_graph(length_m: float, two_way: bool = True) -> nx.MultiDiGraph:
    g = nx.MultiDiGraph()
    g.add_node(1, x=0.0, y=0.0)
    g.add_node(2, x=length_m, y=0.0)
    g.add_edge(1, 2, 0, geometry=shapely.LineString([(0, 0), (length_m / 2, 0),
                                                      (length_m, 0)]), length=length_m)
    if two_way:
        g.add_edge(2, 1, 0, geometry=shapely.LineString([(length_m, 0), (0, 0)]),
                   length=length_m)
    return g


def test_spacing_and_shared_two_way_nodes():
    rn = resample_graph(_line_graph(100.0), EnuFrame(60.0, 25.0), spacing_m=11.1)
    # round(100 / 11.1) = 9 pieces: 2 intersections + 8 interior nodes, shared by both directions
    assert len(rn.nodes) == 10
    fwd = rn.edge_samples.query("u == 1")
    back = rn.edge_samples.query("u == 2")
    assert len(fwd) == len(back) == 9
    np.testing.assert_allclose(fwd["dist_m"].sum(), 100.0)
    np.testing.assert_allclose(fwd["dist_m"], 100.0 / 9)
    assert list(back["node_id"])[:-1] == list(fwd["node_id"])[:-1][::-1]
    assert fwd["node_id"].iloc[-1] == 1 and back["node_id"].iloc[-1] == 0  # end intersections
    e = rn.nodes.loc[fwd["node_id"], "e_m"].to_numpy()
    np.testing.assert_allclose(e, np.arange(1, 10) * 100.0 / 9)


def test_lat_lon_and_building_flag():
    frame = EnuFrame(60.0, 25.0)
    rn = resample_graph(_line_graph(100.0, two_way=False), frame,
                        footprints=[shapely.box(40, -5, 60, 5)], spacing_m=10.0)
    inside = rn.nodes.query("in_building")
    # nodes at 40 and 60 lie on the boundary, which is not "within"
    np.testing.assert_allclose(inside["e_m"], [50.0])
    assert rn.n_in_building == 1
    lon, lat = rn.nodes["lon_deg"].to_numpy(), rn.nodes["lat_deg"].to_numpy()
    e, n = frame.map_en(lon, lat)
    np.testing.assert_allclose(e, rn.nodes["e_m"], atol=1e-6)
    np.testing.assert_allclose(n, rn.nodes["n_m"], atol=1e-6)


def test_helsinki_edge_samples_cover_every_edge(helsinki_city, helsinki_nodes):
    g = helsinki_city.graph
    sums = helsinki_nodes.edge_samples.groupby(["u", "v", "key"])["dist_m"].sum()
    assert len(sums) == g.number_of_edges()
    for (u, v, k), total in sums.items():
        assert total == pytest.approx(g.edges[u, v, k]["length"], rel=1e-9)
    step = helsinki_nodes.edge_samples["dist_m"]
    assert step.max() < 11.1 * 1.5 + 1e-9  # n = round(L/s): spacing within [2/3, 2] × s
    print(f"Helsinki: {len(helsinki_nodes.nodes)} nodes, "
          f"{helsinki_nodes.n_in_building} inside a footprint")
