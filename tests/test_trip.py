"""Trip science moved out of the pipeline: arrival epochs, search bounds, profiles, LTE gates."""

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from stages.frames import EnuFrame
from stages.lte import (
    BaseStationError,
    BaseStations,
    cn0_dbhz,
    in_range_rows,
    place_in_frame,
    sigma_lte_m,
    sigma_received_m,
)
from stages.route import evaluate_path
from stages.trip import (
    NodeProfile,
    TripError,
    arrival_epoch,
    arrival_samples,
    detour_limit_m,
    edge_cost_lower_bounds,
    node_profile,
)


def _line():
    """Road a → b → c, 3 nodes per edge 10 m apart; nodes table rows 0 (a), 1–3, 4–6."""
    es = pd.DataFrame({"u": ["a"] * 3 + ["b"] * 3, "v": ["b"] * 3 + ["c"] * 3, "key": 0,
                       "node_id": [1, 2, 3, 4, 5, 6], "dist_m": 10.0})
    g = nx.MultiDiGraph()
    g.add_edge("a", "b", 0, length=30.0)
    g.add_edge("b", "c", 0, length=30.0)
    return es, g


def test_arrival_epoch_nearest_and_beyond_the_window():
    np.testing.assert_array_equal(arrival_epoch([0.0, 14.9, 15.1, 44.9], 30.0, 3), [0, 0, 1, 1])
    assert arrival_epoch(74.9, 30.0, 3) == 2  # within half a step of the last epoch
    with pytest.raises(TripError, match=r"arrival 76 s after departure is beyond the "
                                        r"integrity window \(60 s\); lengthen trip.window_s"):
        arrival_epoch(76.0, 30.0, 3)


def test_arrival_samples_pick_each_nodes_own_epoch():
    es, _ = _line()
    hpl = np.arange(7 * 10, dtype=float).reshape(7, 10)  # hpl[node, epoch] = 10 node + epoch
    fault = hpl % 2 == 1
    at = arrival_samples(es, hpl, fault, step_s=1.0, speed_mps=10.0)
    dist, h, f = at("b", "c", 0, 2.0)  # enter b at 2 s: nodes 4, 5, 6 at 3, 4, 5 s
    np.testing.assert_array_equal(dist, [10, 10, 10])
    np.testing.assert_array_equal(h, [43, 54, 65])
    np.testing.assert_array_equal(f, [1.0, 0.0, 1.0])
    with pytest.raises(TripError):
        at("b", "c", 0, 7.0)  # node 6 at 10 s, after the 9 s window


def test_edge_cost_lower_bounds_equal_the_brute_force_minimum():
    es, _ = _line()
    rng = np.random.default_rng(1)
    hpl = rng.uniform(5, 50, (7, 8))
    hpl[5, 3] = np.inf  # an unavailable epoch does not lift the bound
    lb = edge_cost_lower_bounds(es, hpl)
    for (u, v), ids in ((("a", "b"), [1, 2, 3]), (("b", "c"), [4, 5, 6])):
        assert lb[(u, v, 0)] == pytest.approx(sum(10.0 * min(hpl[i]) for i in ids))
    samples = arrival_samples(es, hpl, np.zeros_like(hpl, bool), 1.0, 10.0)
    for t0 in range(3):  # a lower bound of the cost at any entry time
        d, h, _ = samples("a", "b", 0, float(t0))
        assert (d * h).sum() >= lb[("a", "b", 0)] - 1e-9


def test_node_profile_matches_the_route_evaluation():
    es, g = _line()
    rng = np.random.default_rng(2)
    hpl, fault = rng.uniform(5, 50, (7, 12)), rng.random((7, 12)) < 0.3
    samples = arrival_samples(es, hpl, fault, 1.0, 10.0)
    edges = [("a", "b", 0), ("b", "c", 0)]
    r = evaluate_path(g, edges, samples, speed_mps=10.0)
    p = node_profile(es, 0, edges, hpl, fault, 1.0, 10.0)
    np.testing.assert_array_equal(p.node_id, [0, 1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(p.dist_m, [0, 10, 20, 30, 40, 50, 60])
    np.testing.assert_allclose(p.arrival_s, p.dist_m / 10.0)
    np.testing.assert_array_equal(p.hpl_m[1:], r.hpl_m)
    np.testing.assert_array_equal(p.fault[1:], r.fault.astype(bool))
    assert p.hpl_m[0] == hpl[0, 0]
    back = NodeProfile.from_dict(p.as_dict())
    np.testing.assert_allclose(back.hpl_m, p.hpl_m, atol=1e-3)
    assert detour_limit_m(g, edges, 1.5) == pytest.approx(90.0)


def test_base_stations_placed_and_gated_by_range():
    frame = EnuFrame(60.17, 24.94, 0.0)
    bs = BaseStations(["near", "far"], np.array([60.171, 60.22]), np.array([24.94, 24.94]),
                      np.array([30.0, 25.0]), np.array([46.0, 46.0]), np.array([2.1e9] * 2))
    kept, enu = place_in_frame(bs, frame, 3000.0, "cells.csv")
    assert kept.ids == ["near"] and enu[0, 2] == 30.0
    assert enu[0, 1] == pytest.approx(111.3, abs=1.0)  # 0.001° of latitude north
    with pytest.raises(BaseStationError, match=r"cells.csv: no base station within "
                                               r"lte.max_range_m = 50.0 m"):
        place_in_frame(bs, frame, 50.0, "cells.csv")
    rx = np.array([[0.0, 0.0, 1.5], [0.0, 2999.0, 1.5], [3001.0, 0.0, 1.5]])
    np.testing.assert_array_equal(in_range_rows(rx, np.array([0.0, 0.0, 30.0]), 3000.0), [0, 1])


def test_lte_sigma_only_where_received_and_powered():
    power = np.array([[-90.0, np.nan, -100.0]])
    received = np.array([[True, True, False]])
    sigma = sigma_received_m(power, received)
    assert sigma[0, 0] == pytest.approx(sigma_lte_m(cn0_dbhz(-90.0)))
    assert np.isnan(sigma[0, 1]) and np.isnan(sigma[0, 2])  # no stand-in power
