"""What it would take: constraint frontier, departure sweep, city-wide integrity statistics."""

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from stages.report import integrity_statistics, what_would_help
from stages.route import constraint_frontier, evaluate_path
from stages.trip import departure_sweep
from tests.test_route import _random_case


def _reachable_cases(seed: int, tries: int, max_nodes: int):
    """Random graphs whose last node is reachable from node 0, with every simple path."""
    rng = np.random.default_rng(seed)
    for _ in range(tries):
        graph, samples = _random_case(rng, int(rng.integers(4, max_nodes)))
        s, t = 0, graph.number_of_nodes() - 1
        if nx.has_path(graph, s, t):
            yield graph, samples, s, t, [evaluate_path(graph, list(e), samples)
                                         for e in nx.all_simple_edge_paths(graph, s, t)]


def test_frontier_equals_brute_force_on_random_graphs():
    checked = 0
    for graph, samples, s, t, paths in _reachable_cases(21, 50, 11):
        hal, fmax = 40.0, 0.15
        meet_hal = [p.fault_ratio for p in paths if p.max_hpl_m <= hal]
        meet_fault = [p.max_hpl_m for p in paths if p.fault_ratio <= fmax + 1e-12]
        f = constraint_frontier(graph, s, t, samples, fmax, hal)
        assert f["proven"]
        assert f["min_fault_max"] == (pytest.approx(min(meet_hal)) if meet_hal else None)
        assert f["min_hal_m"] == (pytest.approx(min(meet_fault)) if meet_fault else None)
        assert f["min_fault_ratio_any"] == pytest.approx(min(p.fault_ratio for p in paths))
        assert f["min_max_hpl_any"] == pytest.approx(min(p.max_hpl_m for p in paths))
        checked += 1
    assert checked >= 25


def _two_routes():
    """a → b → d (nodes 1–2, 3–4) and a → c → d (nodes 5–6, 7–8), 10 m spacing: the direct
    b route is clean until epoch 5 and over the HAL after; the c route is worse early."""
    rows = []
    for (u, v), ids in (((0, 1), [1, 2]), ((1, 3), [3, 4]), ((0, 2), [5, 6]), ((2, 3), [7, 8])):
        rows += [{"u": u, "v": v, "key": 0, "node_id": i, "dist_m": 10.0} for i in ids]
    es = pd.DataFrame(rows)
    g = nx.MultiDiGraph()
    for (u, v), _ in es.groupby(["u", "v"]):
        g.add_edge(u, v, 0, length=20.0)
    hpl = np.full((9, 12), 20.0)
    hpl[1:5, 5:] = 80.0  # route b over the HAL from epoch 5 on
    hpl[5:9, :] = 30.0  # route c always usable, costlier
    return g, es, hpl, np.zeros_like(hpl, bool)


def test_sweep_finds_the_optimum_changing_with_departure():
    g, es, hpl, fault = _two_routes()
    routes = departure_sweep(g, 0, 3, es, hpl, fault, step_s=1.0, speed_mps=10.0,
                             departures_s=np.arange(0.0, 6.0))
    via = [r.nodes[1] for r in routes]
    # leaving at d the b nodes are reached at d + 1..4 s: clean while d + 4 < 4.5 s
    assert via == [1, 2, 2, 2, 2, 2]
    assert routes[0].cost == pytest.approx(40 * 20.0) and routes[1].cost == pytest.approx(
        40 * 30.0)


def test_integrity_statistics_equal_a_direct_reduction():
    rng = np.random.default_rng(3)
    hpl = rng.uniform(5, 100, (7, 20))
    avail = rng.random((7, 20)) > 0.2
    avail[3] = False
    hpl[~avail] = np.inf
    fault = rng.random((7, 20)) < 0.3
    st = integrity_statistics(hpl, fault, avail)
    for i in range(7):
        h = hpl[i][avail[i]]
        if len(h):
            assert st["hpl_median_m"][i] == pytest.approx(np.median(h))
            assert st["hpl_max_m"][i] == pytest.approx(h.max())
        else:
            assert np.isnan(st["hpl_median_m"][i]) and np.isnan(st["hpl_max_m"][i])
        assert st["faulty_fraction"][i] == pytest.approx(fault[i].mean())
        assert st["unavailable_fraction"][i] == pytest.approx(1 - avail[i].mean())


def test_what_would_help_names_the_departure_and_the_relaxation():
    route = {"optimal": {"feasible": False}, "constraints": {"fault_max": 0.15, "hal_m": 40.0},
             "frontier": {"min_fault_max": 0.31, "min_hal_m": None, "min_fault_ratio_any": 0.2,
                          "min_max_hpl_any": 55.0, "proven": True,
                          "proven_each": dict.fromkeys(("min_fault_max", "min_hal_m",
                                                        "min_fault_ratio_any",
                                                        "min_max_hpl_any"), True)}}
    rows = [{"departure_utc": "T0", "feasible": False},
            {"departure_utc": "T1", "feasible": True, "distance_m": 900.0, "max_hpl_m": 30.0,
             "fault_ratio": 0.1, "cost": 2e4}]
    lines = what_would_help(route, {"rows": rows, "best": rows[1]})
    assert "relaxing the fault ratio to 0.310" in lines[0]
    assert "no path meets the fault ratio 0.15 at any HAL" in lines[1]
    assert lines[2].startswith("leaving at T1") and "1 of 2 departures" in lines[2]


def test_pareto_set_equals_brute_force_on_random_graphs():
    from stages.route import pareto_paths

    checked = 0
    for graph, samples, s, t, paths in _reachable_cases(8, 40, 10):
        keys = {(round(p.cost, 6), round(p.fault_ratio, 9), round(p.max_hpl_m, 6))
                for p in paths}
        ref = {k for k in keys if not any(all(a <= b for a, b in zip(q, k, strict=True))
                                          and q != k for q in keys)}
        front, proven = pareto_paths(graph, s, t, samples)
        got = {(round(p.cost, 6), round(p.fault_ratio, 9), round(p.max_hpl_m, 6))
               for p in front}
        assert proven and got == ref
        checked += 1
    assert checked >= 20


def test_map_keeps_the_road_area_and_points_to_far_stations(tmp_path):
    import shapely

    from stages.report import plot_map

    far = shapely.box(-5000, -10, 5000, 10)  # an elevated structure tagged as a building
    xy = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 20.0]])
    out = tmp_path / "map.png"
    drawn = plot_map([far, shapely.box(10, 10, 40, 40)], {"p": xy},
                     {"p": np.array([10.0, 50.0])}, np.array([[30.0, 30.0], [3000.0, 4000.0]]),
                     40.0, out, (-50, 150, -50, 70), ["near", "far"])
    # neither the 10 km footprint nor the station 5 km away stretches the map
    np.testing.assert_allclose(drawn, (-50, 150, -50, 70), atol=1e-6)
    assert out.stat().st_size > 0


def test_footprint_rings_are_clipped_simplified_and_rounded():
    import shapely

    from stages.report import footprint_rings

    wiggly = shapely.Polygon([(0, 0), (50, 0.2), (100, 0), (100, 10), (0, 10)])  # 0.2 m kink
    long = shapely.box(-5000, 20, 5000, 30)
    rings = footprint_rings([wiggly, long, shapely.box(900, 900, 950, 950)], (-10, 110, -5, 40))
    assert len(rings) == 2  # the third lies outside the extent
    assert len(rings[0]) == 5  # the 0.2 m kink is simplified away (ring closed: 4 + 1)
    assert rings[1][:, 0].min() == -10 and rings[1][:, 0].max() == 110  # clipped
    assert np.all(rings[0] == np.round(rings[0], 1))
