import itertools

import networkx as nx
import numpy as np
import pytest

from stages.route import RouteError, best_path, evaluate_path, k_shortest_paths


def _random_case(rng, n_nodes):
    g = nx.gnm_random_graph(n_nodes, rng.integers(n_nodes, 3 * n_nodes),
                            seed=int(rng.integers(1e9)), directed=True)
    mg = nx.MultiDiGraph()
    mg.add_nodes_from(g.nodes)
    samples = {}
    for u, v in g.edges:
        for k in range(1 + (rng.random() < 0.15)):  # some parallel edges
            m = int(rng.integers(1, 5))
            d = rng.uniform(5, 15, m)
            mg.add_edge(u, v, k, length=float(d.sum()))
            samples[(u, v, k)] = (d, rng.uniform(5, 45, m), (rng.random(m) < 0.2).astype(float))
    return mg, samples


def _brute_force(graph, s, t, samples, fault_max, hal):
    best = None
    for edges in nx.all_simple_edge_paths(graph, s, t):
        r = evaluate_path(graph, list(edges), samples, fault_max, hal)
        if r.feasible and (best is None or r.cost < best.cost - 1e-9):
            best = r
    return best


def test_best_path_equals_brute_force_on_random_graphs():
    rng = np.random.default_rng(11)
    verdicts = {"feasible": 0, "infeasible": 0, "shortest_violates_ratio": 0}
    for _ in range(60):
        graph, samples = _random_case(rng, int(rng.integers(4, 13)))
        s, t = 0, graph.number_of_nodes() - 1
        if not nx.has_path(graph, s, t):
            with pytest.raises(RouteError, match="not reachable"):
                best_path(graph, s, t, samples)
            continue
        got = best_path(graph, s, t, samples, 0.15, 40.0)
        ref = _brute_force(graph, s, t, samples, 0.15, 40.0)
        assert got.proven_optimal
        if ref is None:
            assert not got.feasible and got.diagnosis["binding"]
            verdicts["infeasible"] += 1
            continue
        assert got.feasible and got.cost == pytest.approx(ref.cost, rel=1e-12)
        assert got.fault_ratio <= 0.15 + 1e-12 and got.max_hpl_m <= 40.0
        verdicts["feasible"] += 1
        # with a length bound: the optimum over the paths no longer than it
        limit = 1.3 * ref.distance_m
        bounded = best_path(graph, s, t, samples, 0.15, 40.0, max_distance_m=limit)
        short = [r for r in (evaluate_path(graph, list(e), samples)
                             for e in nx.all_simple_edge_paths(graph, s, t))
                 if r.feasible and r.distance_m <= limit + 1e-9]
        assert bounded.feasible == bool(short)
        if short:
            assert bounded.cost == pytest.approx(min(r.cost for r in short), rel=1e-12)
        shortest = evaluate_path(graph, k_shortest_paths(graph, s, t, 1)[0], samples)
        verdicts["shortest_violates_ratio"] += shortest.fault_ratio > 0.15
    assert all(v >= 3 for v in verdicts.values()), verdicts


def test_time_dependence_changes_the_answer():
    # two routes 0→1→3 and 0→2→3; edge 0→1 is good before t = 60 s and bad after
    g = nx.MultiDiGraph()
    for u, v in [(0, 1), (1, 3), (0, 2), (2, 3)]:
        g.add_edge(u, v, 0, length=100.0)

    def samples(depart_s):
        def at(u, v, k, t_s):
            t = depart_s + t_s
            hpl = 10.0 if (u, v) != (0, 1) else (5.0 if t < 60 else 30.0)
            if (u, v) in ((0, 2), (2, 3)):
                hpl = 12.0
            return np.array([100.0]), np.array([hpl]), np.array([0.0])
        return at

    early = best_path(g, 0, 3, samples(0.0))
    late = best_path(g, 0, 3, samples(600.0))
    assert early.nodes == [0, 1, 3] and late.nodes == [0, 2, 3]
    assert early.cost == pytest.approx(100 * 5 + 100 * 10)
    assert late.cost == pytest.approx(100 * 12 * 2)


def test_arrival_time_follows_distance_and_speed():
    g = nx.MultiDiGraph()
    g.add_edge("a", "b", 0, length=200.0)
    g.add_edge("b", "c", 0, length=100.0)
    seen = {}

    def at(u, v, k, t_s):
        seen[(u, v)] = t_s
        return np.array([g.edges[u, v, k]["length"]]), np.array([10.0]), np.array([0.0])

    best_path(g, "a", "c", at, speed_mps=10.0)
    assert seen[("a", "b")] == 0.0 and seen[("b", "c")] == pytest.approx(20.0)


def test_no_revisits_even_when_a_loop_would_dilute_faults():
    # direct edge 0→1 is faulty (ratio 1); a clean loop could only help by revisiting 0
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=10.0)
    g.add_edge(0, 2, 0, length=10.0)
    g.add_edge(2, 0, 0, length=10.0)
    samples = {(0, 1, 0): (np.array([10.0]), np.array([10.0]), np.array([1.0])),
               (0, 2, 0): (np.array([10.0] * 9), np.array([10.0] * 9), np.zeros(9)),
               (2, 0, 0): (np.array([10.0] * 9), np.array([10.0] * 9), np.zeros(9))}
    r = best_path(g, 0, 1, samples)
    assert not r.feasible and r.diagnosis["binding"] == ["fault_ratio"]
    assert r.diagnosis["hal_only"]["nodes"] == [0, 1]


def test_hal_binding_is_reported_with_locations():
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=30.0)
    samples = {(0, 1, 0): (np.array([10.0, 10.0, 10.0]), np.array([20.0, 55.0, 20.0]),
                           np.zeros(3))}
    r = best_path(g, 0, 1, samples)
    assert not r.feasible and "hal" in r.diagnosis["binding"]
    assert r.diagnosis["shortest_path_over_hal_at_m"] == [20.0]
    # no path meets the HAL even alone: that search says so, proven; the fault ratio alone is met
    assert r.diagnosis["hal_only"] == {"feasible": False, "proven": True}
    assert r.diagnosis["binding"] == ["hal"] and r.diagnosis["jointly"] is False
    assert r.diagnosis["fault_only"]["nodes"] == [0, 1]
    assert r.diagnosis["shortest_path_nodes_over_hal"] == 1


def test_route_summary_has_the_route_json_fields_by_hand():
    """DESIGN.md §4 route.json fields of a two-edge path, each worked out from its samples:
    cost Σ d·HPL, distance, mean/max HPL (all nodes and the available ones), fault ratio, the
    verdict, and one node unavailable (HPL +inf)."""
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=20.0)
    g.add_edge(1, 2, 0, length=10.0)
    samples = {(0, 1, 0): (np.array([10.0, 10.0]), np.array([12.0, 30.0]), np.array([0.0, 1.0])),
               (1, 2, 0): (np.array([10.0]), np.array([np.inf]), np.array([0.0]))}
    s = evaluate_path(g, [(0, 1, 0), (1, 2, 0)], samples).summary()
    assert set(s) == {"nodes", "edges", "cost", "distance_m", "mean_hpl_m", "max_hpl_m",
                      "fault_ratio", "feasible", "unavailable_nodes", "mean_hpl_available_m",
                      "max_hpl_available_m", "labels", "proven_optimal"}
    assert s["nodes"] == [0, 1, 2] and s["edges"] == [[0, 1, 0], [1, 2, 0]]
    assert s["cost"] == np.inf and s["distance_m"] == 30.0
    assert s["max_hpl_m"] == np.inf and s["unavailable_nodes"] == 1
    assert s["mean_hpl_available_m"] == 21.0 and s["max_hpl_available_m"] == 30.0
    assert s["fault_ratio"] == pytest.approx(1 / 3) and s["feasible"] is False
    assert s["labels"] == 0 and s["proven_optimal"] is True
    clean = evaluate_path(g, [(0, 1, 0)], samples).summary()
    assert clean["cost"] == 10 * 12 + 10 * 30 and clean["mean_hpl_m"] == 21.0


def test_unknown_node_is_an_error():
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=1.0)
    with pytest.raises(RouteError, match="source 5 is not a node"):
        best_path(g, 5, 1, {})


def test_k_shortest_are_distinct_and_ordered():
    g = nx.MultiDiGraph()
    for (u, v), w in {(0, 1): 1, (1, 3): 1, (0, 2): 1.5, (2, 3): 1, (1, 2): 0.2}.items():
        g.add_edge(u, v, 0, length=w)
    paths = k_shortest_paths(g, 0, 3, 3)
    lengths = [sum(g.edges[e]["length"] for e in p) for p in paths]
    assert lengths == sorted(lengths) and len({tuple(p) for p in paths}) == 3
    assert list(itertools.chain(*[[e[0] for e in p] for p in paths]))[:1] == [0]


def test_snapping_start_and_target(helsinki_city, helsinki_nodes):
    from stages.trip import TripError, snap_to_intersection

    nodes, frame = helsinki_nodes.nodes, helsinki_city.frame
    inter = nodes[nodes["kind"] == "intersection"].iloc[7]
    lon, lat = frame.map_lonlat(inter["e_m"] + 3.0, inter["n_m"] - 4.0)  # 5 m off a node
    node, dist = snap_to_intersection(nodes, frame, float(lat), float(lon), 150.0)
    assert node == inter["osm_node"] and dist == pytest.approx(5.0, abs=0.01)
    with pytest.raises(TripError, match=r"trip.start 60.300000, 24.940000 is outside the map"):
        snap_to_intersection(nodes, frame, 60.30, 24.94, 150.0, "trip.start")
    with pytest.raises(RouteError, match=r"m from the nearest road node \(trip.snap_max_m"):
        snap_to_intersection(nodes, frame, float(lat), float(lon), 1.0, "trip.target")


def test_cost_lower_bounds_keep_the_optimum_and_save_labels():
    rng = np.random.default_rng(3)
    saved = 0
    for _ in range(30):
        graph, static = _random_case(rng, int(rng.integers(5, 12)))
        s, t = 0, graph.number_of_nodes() - 1
        if not nx.has_path(graph, s, t):
            continue
        phase = {k: rng.uniform(0, 6.3) for k in static}

        def timed(u, v, k, t_s, phase=phase, static=static):
            d, h, f = static[(u, v, k)]
            return d, h * (1.0 + 0.5 * np.sin(t_s / 30.0 + phase[(u, v, k)])), f

        lb = {k: float((d * h * 0.5).sum()) for k, (d, h, _) in static.items()}
        plain = best_path(graph, s, t, timed, 0.15, 60.0)
        guided = best_path(graph, s, t, timed, 0.15, 60.0, edge_cost_lb=lb)
        # brute force over every simple path, each evaluated with its own arrival times
        ref = _brute_force(graph, s, t, timed, 0.15, 60.0)
        assert plain.feasible == guided.feasible == (ref is not None)
        if ref is not None:
            assert guided.cost == pytest.approx(ref.cost, rel=1e-12)
            assert plain.cost == pytest.approx(ref.cost, rel=1e-12)
            saved += guided.labels < plain.labels
    assert saved >= 3


def test_feasible_candidate_beyond_the_detour_bound_is_an_incumbent():
    g = nx.MultiDiGraph()
    samples = {}

    def edge(u, v, length, hpl):
        g.add_edge(u, v, 0, length=length)
        samples[(u, v, 0)] = (np.full(2, length / 2), np.full(2, hpl), np.zeros(2))

    edge("a", "b", 10, 80.0)
    edge("b", "t", 10, 80.0)  # the short path: over the HAL
    edge("a", "c", 50, 20.0)
    edge("c", "t", 50, 20.0)  # 100 m, cost 2000: a feasible candidate
    edge("a", "d", 60, 10.0)
    edge("d", "t", 60, 10.0)  # 120 m, cost 1200: the optimum, also beyond the bound
    bound = 2.0 * 20.0
    alone = best_path(g, "a", "t", samples, max_distance_m=bound)
    assert not alone.feasible  # the detour bound hides both feasible paths
    candidate = [("a", "c", 0), ("c", "t", 0)]
    r = best_path(g, "a", "t", samples, max_distance_m=bound, incumbent=candidate)
    assert r.feasible and r.proven_optimal and r.nodes == ["a", "d", "t"]
    assert r.cost == pytest.approx(1200.0)
    only = best_path(g, "a", "t", {**samples, ("a", "d", 0): (np.full(2, 30.0),
                                                              np.full(2, 90.0), np.zeros(2))},
                     max_distance_m=bound, incumbent=candidate)
    assert only.nodes == ["a", "c", "t"]  # nothing better: the incumbent is the optimum
