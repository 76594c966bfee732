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
    assert len(k_shortest_paths(g, 0, 3, 2)) == 2  # of the 3 simple paths, the 2 asked for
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


def _two_way_case():
    """0→1 short (20.5 m, clean, one node over the HAL and one exactly at it) or 0→2→1 long
    (clean HPL, half its nodes faulty): each path breaks one constraint."""
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=24.68)
    g.add_edge(0, 2, 0, length=30.0)
    g.add_edge(2, 1, 0, length=30.0)
    samples = {(0, 1, 0): (np.array([12.34, 12.34]), np.array([50.0, 40.0]), np.zeros(2)),
               (0, 2, 0): (np.array([15.0, 15.0]), np.array([10.0, 10.0]), np.array([1.0, 0])),
               (2, 1, 0): (np.array([15.0, 15.0]), np.array([10.0, 10.0]), np.array([1.0, 0]))}
    return g, samples


def test_infeasible_answer_by_hand():
    g, samples = _two_way_case()
    r = best_path(g, 0, 1, samples)
    assert not r.feasible and r.nodes == [] and r.edges == [] and r.labels > 0
    assert all(np.isnan(x) for x in (r.cost, r.distance_m, r.mean_hpl_m, r.max_hpl_m,
                                     r.fault_ratio))
    assert r.proven_optimal is True
    d = r.diagnosis
    # each constraint alone is met (by the other path): they bind jointly
    assert d["binding"] == ["hal", "fault_ratio"] and d["jointly"] is True
    hal_only, fault_only = d["hal_only"], d["fault_only"]
    assert hal_only["nodes"] == [0, 2, 1] and hal_only["fault_ratio"] == 0.5
    assert hal_only["feasible"] is False and hal_only["max_hpl_m"] == 10.0
    assert fault_only["nodes"] == [0, 1] and fault_only["max_hpl_m"] == 50.0
    assert fault_only["feasible"] is False and hal_only["labels"] > 0 < fault_only["labels"]
    # the shortest path (0→1) is over the HAL at its first node only (40 m is within it)
    assert d["shortest_path_nodes_over_hal"] == 1
    assert d["shortest_path_over_hal_at_m"] == [12.3]
    s = r.summary()
    assert s["diagnosis"] is d and s["unavailable_nodes"] == 0
    assert np.isnan(s["mean_hpl_available_m"]) and np.isnan(s["max_hpl_available_m"])


def test_over_hal_locations_are_capped_at_fifty():
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=600.0)
    samples = {(0, 1, 0): (np.full(60, 10.0), np.full(60, 45.0), np.zeros(60))}
    d = best_path(g, 0, 1, samples).diagnosis
    assert d["shortest_path_nodes_over_hal"] == 60
    assert d["shortest_path_over_hal_at_m"] == [10.0 * (k + 1) for k in range(50)]


def test_hpl_equal_to_the_hal_is_within_it():
    g, samples = _two_way_case()
    r = evaluate_path(g, [(0, 1, 0)], {(0, 1, 0): (np.array([10.0]), np.array([40.0]),
                                                    np.zeros(1))})
    assert r.feasible and r.max_hpl_m == 40.0
    assert not evaluate_path(g, [(0, 1, 0)], samples).feasible


def test_evaluate_empty_and_one_node_paths():
    g, _ = _two_way_case()
    empty = evaluate_path(g, [], {})
    assert empty.nodes == [] and empty.distance_m == 0.0 and empty.cost == 0.0
    assert empty.mean_hpl_m == 0.0 and empty.max_hpl_m == 0.0 and empty.fault_ratio == 0.0
    assert empty.feasible and len(empty.dist_m) == len(empty.hpl_m) == len(empty.fault) == 0
    one = evaluate_path(g, [(0, 1, 0)], {(0, 1, 0): (np.array([5.0]), np.array([9.0]),
                                                      np.ones(1))})
    assert one.fault_ratio == 1.0 and one.nodes == [0, 1]


def test_evaluation_time_accumulates_over_edges():
    g = nx.MultiDiGraph()
    for u in range(3):
        g.add_edge(u, u + 1, 0, length=100.0)
    seen = []

    def at(u, v, k, t_s):
        seen.append(t_s)
        return np.array([100.0]), np.array([10.0]), np.array([0.0])

    evaluate_path(g, [(0, 1, 0), (1, 2, 0), (2, 3, 0)], at, speed_mps=10.0)
    assert seen == [0.0, 10.0, 20.0]


def test_summary_is_json_with_numpy_node_ids():
    import json

    g = nx.MultiDiGraph()
    g.add_edge(np.int64(7), np.int64(8), 0, length=10.0)
    r = evaluate_path(g, [(np.int64(7), np.int64(8), 0)],
                      {(7, 8, 0): (np.array([10.0]), np.array([12.0]), np.zeros(1))})
    s = json.loads(json.dumps(r.summary()))
    assert s["nodes"] == [7, 8] and s["feasible"] is True and "diagnosis" not in s
    assert r.summary()["unavailable_nodes"] == 0
    bare = evaluate_path(g, [], {})
    bare.hpl_m = None
    assert bare.summary()["unavailable_nodes"] == 0
    assert np.isnan(bare.summary()["mean_hpl_available_m"])


def test_defaults_are_the_seed_constraints():
    """Seed Table 1 by behaviour: HPL ≤ HAL = 40 m (40.5 m fails) and fault ratio ≤ 0.15
    (3 of 20 passes, 4 of 20 fails), in evaluate_path, best_path and constraint_frontier."""
    from stages.route import constraint_frontier

    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=200.0)

    def case(h, faults):
        return {(0, 1, 0): (np.full(20, 10.0), np.full(20, h),
                            (np.arange(20) < faults).astype(float))}

    assert evaluate_path(g, [(0, 1, 0)], case(40.0, 3)).feasible
    assert not evaluate_path(g, [(0, 1, 0)], case(40.5, 0)).feasible
    assert not evaluate_path(g, [(0, 1, 0)], case(10.0, 4)).feasible
    assert best_path(g, 0, 1, case(40.0, 3)).feasible
    assert not best_path(g, 0, 1, case(40.5, 0), diagnose=False).feasible
    assert constraint_frontier(g, 0, 1, case(40.5, 0))["min_fault_max"] is None
    assert constraint_frontier(g, 0, 1, case(10.0, 4))["min_hal_m"] is None


def test_infeasible_without_diagnosis_and_unknown_target():
    g, samples = _two_way_case()
    r = best_path(g, 0, 1, samples, diagnose=False)
    assert r.nodes == [] and r.edges == [] and r.feasible is False and r.diagnosis == {}
    assert all(np.isnan(x) for x in (r.cost, r.distance_m, r.mean_hpl_m, r.max_hpl_m,
                                     r.fault_ratio))
    assert r.labels > 0 and r.proven_optimal is True
    cut = best_path(g, 0, 1, samples, max_labels=1)  # stopped at its bound: not proven
    assert not cut.feasible and cut.proven_optimal is False
    with pytest.raises(RouteError, match="target 9 is not a node"):
        best_path(g, 0, 9, samples)


def test_pareto_drops_a_found_path_tied_in_cost_and_worse_in_faults():
    """Two 0→3 paths of equal cost (200 m²) and HPL (10 m): B direct, half its nodes faulty,
    A via node 1, clean. The unconstrained search may return B; A dominates it."""
    from stages.route import pareto_paths

    g = nx.MultiDiGraph()
    g.add_edge(0, 3, 0, length=20.0)
    g.add_edge(0, 1, 0, length=10.0)
    g.add_edge(1, 3, 0, length=10.0)
    s = {(0, 3, 0): (np.array([10.0, 10.0]), np.array([10.0, 10.0]), np.array([1.0, 0.0])),
         (0, 1, 0): (np.array([10.0]), np.array([10.0]), np.zeros(1)),
         (1, 3, 0): (np.array([10.0]), np.array([10.0]), np.zeros(1))}
    front, proven = pareto_paths(g, 0, 3, s)
    assert proven and [p.nodes for p in front] == [[0, 1, 3]]


def test_frontier_counts_its_searches_and_reports_unproven(monkeypatch):
    import stages.route as route

    g, samples = _two_way_case()
    calls = []
    search = route.best_path
    monkeypatch.setattr(route, "best_path", lambda *a, **k: calls.append(1) or search(*a, **k))
    f = route.constraint_frontier(g, 0, 1, samples)
    assert f["rounds"] == len(calls) and f["proven"] and set(f["proven_each"]) == {
        "min_fault_max", "min_hal_m", "min_fault_ratio_any", "min_max_hpl_any"}
    # the HAL alone is met by the long path at fault ratio 0.5; the fault ratio alone by the
    # short one at max HPL 50 m; with neither constraint, 0 faults and 10 m
    assert f["min_fault_max"] == 0.5 and f["min_hal_m"] == 50.0
    assert f["min_fault_ratio_any"] == 0.0 and f["min_max_hpl_any"] == 10.0
    one_round = route.constraint_frontier(g, 0, 1, samples, max_rounds=1)
    assert not one_round["proven"] and one_round["min_hal_m"] == 50.0
    assert not route.constraint_frontier(g, 0, 1, samples, max_labels=1)["proven"]


def test_pareto_front_by_hand():
    """Three paths 0→3: A (cost 200, fault 0, max HPL 10), B (cost 240, fault 0, HPL 12:
    dominated by A, equal in fault ratio), C (cost 100, fault 1/2, HPL 10). Front: C, A."""
    from stages.route import pareto_paths

    g = nx.MultiDiGraph()
    s = {}
    for mid, h, f in ((1, 10.0, 0.0), (2, 12.0, 0.0)):
        g.add_edge(0, mid, 0, length=10.0)
        g.add_edge(mid, 3, 0, length=10.0)
        s[(0, mid, 0)] = (np.array([10.0]), np.array([h]), np.array([f]))
        s[(mid, 3, 0)] = (np.array([10.0]), np.array([h]), np.array([f]))
    g.add_edge(0, 3, 0, length=10.0)
    s[(0, 3, 0)] = (np.array([5.0, 5.0]), np.array([10.0, 10.0]), np.array([1.0, 0.0]))
    front, proven = pareto_paths(g, 0, 3, s)
    assert proven and [p.nodes for p in front] == [[0, 3], [0, 1, 3]]
    assert [p.cost for p in front] == [100.0, 200.0]
    assert not pareto_paths(g, 0, 3, s, max_rounds=1)[1]


def test_stage_defaults_are_the_seed_table_1_values():
    """Called without the pipeline, the route functions use the seed's Table 1 (HAL 40 m, fault
    ratio 0.15): a direct road with an HPL of 40.5 m fails the HAL and a detour with half its
    length faulty fails the ratio, so nothing qualifies; the frontier's fault ratio under the
    default HAL is the detour's 0.5."""
    g = nx.MultiDiGraph()
    for u, v in [(0, 1), (0, 2), (2, 1)]:
        g.add_edge(u, v, 0, length=100.0)
    samples = {(0, 1, 0): (np.array([100.0]), np.array([40.5]), np.array([0.0])),
               (0, 2, 0): (np.array([100.0]), np.array([20.0]), np.array([1.0])),
               (2, 1, 0): (np.array([100.0]), np.array([20.0]), np.array([0.0]))}
    direct = evaluate_path(g, [(0, 1, 0)], samples)
    assert not direct.feasible and direct.max_hpl_m == 40.5
    assert not best_path(g, 0, 1, samples).feasible
    from stages.route import constraint_frontier

    f = constraint_frontier(g, 0, 1, samples)
    assert f["min_fault_max"] == pytest.approx(0.5) and f["min_hal_m"] == 40.5
