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
    verdicts = {"feasible": 0, "infeasible": 0, "shortest_violates_ratio": 0,
                "length_bound_binds": 0}
    for _ in range(120):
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
        every = [evaluate_path(graph, list(e), samples)
                 for e in nx.all_simple_edge_paths(graph, s, t)]
        short = [r for r in every if r.feasible and r.distance_m <= limit + 1e-9]
        assert bounded.feasible == bool(short)
        if short:
            assert bounded.cost == pytest.approx(min(r.cost for r in short), rel=1e-12)
        shortest = evaluate_path(graph, k_shortest_paths(graph, s, t, 1)[0], samples)
        verdicts["shortest_violates_ratio"] += shortest.fault_ratio > 0.15
        # length bounds that bind: between the shortest path and the optimum, and just under
        # the optimum's own length (a bound loose by even 1 m would keep it)
        for limit in ((shortest.distance_m + ref.distance_m) / 2, ref.distance_m - 0.5):
            short = [r for r in every if r.feasible and r.distance_m <= limit + 1e-9]
            got = best_path(graph, s, t, samples, 0.15, 40.0, max_distance_m=limit)
            assert got.feasible == bool(short) and got.proven_optimal
            if short:
                assert got.cost == pytest.approx(min(r.cost for r in short), rel=1e-12)
                assert got.distance_m <= limit + 1e-9
                verdicts["length_bound_binds"] += got.cost > ref.cost + 1e-9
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
    for cut in ({"max_rounds": 1}, {"max_rounds": 2}, {"max_labels": 2}):
        # round limits hit at the first HAL level (and its second fault level), or the second
        # search cut short while the next HAL level's search (one label) completes
        assert pareto_paths(g, 0, 3, s, **cut)[1] is False, cut



def _edges(spec):
    """Graph and static samples from {(u, v): (n nodes, HPL m, faulty nodes)}, 1 m spacing;
    nodes added in the order they first appear."""
    g, samples = nx.MultiDiGraph(), {}
    for (u, v), (n, h, bad) in spec.items():
        g.add_edge(u, v, 0, length=float(n))
        samples[(u, v, 0)] = (np.ones(n), np.full(n, float(h)), (np.arange(n) < bad) * 1.0)
    return g, samples


def test_a_label_is_dropped_only_by_one_whose_nodes_it_has_visited():
    """s→a→t breaks the fault ratio (a→t: two faulty nodes), s→b→a→t meets it (cost 24). At b
    the cheaper label via a (slack −1.65) must not drop the direct one (−1.5): via a, node a is
    used up, and the only way on from b runs through a."""
    g, samples = _edges({("a", "b"): (1, 1.0, 0), ("s", "a"): (10, 1.0, 0),
                         ("s", "b"): (10, 2.0, 0), ("b", "a"): (2, 1.0, 0),
                         ("a", "t"): (2, 1.0, 2)})
    assert list(g.nodes)[0] == "a"  # bit 0 of the visited masks
    assert not evaluate_path(g, [("s", "a", 0), ("a", "t", 0)], samples).feasible
    r = best_path(g, "s", "t", samples)
    assert r.feasible and r.nodes == ["s", "b", "a", "t"] and r.cost == 24.0
    assert r.cost == _brute_force(g, "s", "t", samples, 0.15, 40.0).cost


def test_a_simple_path_never_returns_to_its_source():
    """The source is not the graph's first node; a clean 20-node loop back through it would
    dilute s→t's one faulty node of two to 1/22 < 0.15, but a simple path cannot take it."""
    g, samples = _edges({("x", "s"): (1, 1.0, 0), ("s", "a"): (10, 1.0, 0),
                         ("a", "s"): (10, 1.0, 0), ("s", "t"): (2, 1.0, 1)})
    assert list(g.nodes).index("s") > 0
    r = best_path(g, "s", "t", samples)
    assert not r.feasible and r.diagnosis["binding"] == ["fault_ratio"]


def test_labels_of_a_chain_and_the_label_bound():
    """On the chain 0→1→2 the search pops exactly three labels; a bound of three still proves
    the answer, a bound of two stops it before the target."""
    g, samples = _edges({(0, 1): (3, 5.0, 0), (1, 2): (3, 5.0, 0)})
    r = best_path(g, 0, 2, samples, max_labels=3)
    assert r.feasible and r.proven_optimal and r.labels == 3
    cut = best_path(g, 0, 2, samples, max_labels=2)
    assert not cut.feasible and not cut.proven_optimal and cut.labels == 2


def test_equal_priorities_are_ordered_by_insertion():
    """Two identical branches s→b→t and s→a→t, b's added first: their labels tie in cost, and
    the heap falls back on the insertion counter (first in, first out), not on node names."""
    spec = {("s", "b"): (2, 5.0, 0), ("s", "a"): (2, 5.0, 0), ("b", "t"): (2, 5.0, 0),
            ("a", "t"): (2, 5.0, 0)}
    g, samples = _edges(spec)
    ordered = nx.MultiDiGraph()
    ordered.add_nodes_from(["s", "a", "b", "t"])  # node order (visited bits) against edge order
    ordered.add_edges_from(g.edges(keys=True, data=True))
    assert best_path(ordered, "s", "t", samples).nodes == ["s", "b", "t"]
    r = best_path(g, "s", "t", samples)
    assert r.feasible and r.nodes == ["s", "b", "t"] and r.cost == 20.0


def test_incumbents_feasible_slightly_worse_infeasible_and_at_the_label_bound():
    """A feasible incumbent 0.5 m² costlier than the optimum does not hide it; an infeasible
    one is ignored; a search stopped at its label bound returns the feasible incumbent,
    unproven."""
    g, samples = _edges({(0, 1): (2, 5.0, 0), (1, 3): (2, 5.0, 0), (0, 2): (2, 5.0, 0),
                         (2, 3): (1, 10.5, 0), (0, 3): (1, 50.0, 0)})
    best = best_path(g, 0, 3, samples)
    assert best.nodes == [0, 1, 3] and best.cost == 20.0
    near = [(0, 2, 0), (2, 3, 0)]
    assert evaluate_path(g, near, samples).cost == 20.5
    assert best_path(g, 0, 3, samples, incumbent=near).nodes == [0, 1, 3]
    bad = [(0, 3, 0)]  # HPL 50 m > HAL
    assert best_path(g, 0, 3, samples, incumbent=bad).nodes == [0, 1, 3]
    cut = best_path(g, 0, 3, samples, incumbent=near, max_labels=1)
    assert cut.feasible and cut.nodes == [0, 2, 3] and not cut.proven_optimal


def test_the_cost_to_go_is_a_lower_bound():
    """A* stays exact when the cheaper of two parallel edges comes first, and when edges cost
    under 1 m² (0.01 m spacing, or HPLs of centimetres): s→x→1→t (3 units) beats s→y→t
    (11 units)."""
    for d_scale, h_scale in ((1.0, 1.0), (0.01, 1.0), (1.0, 0.01)):
        g = nx.MultiDiGraph()
        samples = {}
        for (u, v, k), h in {("s", "x", 0): 1.0, ("x", 1, 0): 1.0, ("x", 1, 1): 100.0,
                             (1, "t", 0): 1.0, ("s", "y", 0): 1.0, ("y", "t", 0): 10.0}.items():
            g.add_edge(u, v, k, length=d_scale)
            samples[(u, v, k)] = (np.array([d_scale]), np.array([h * h_scale]), np.zeros(1))
        r = best_path(g, "s", "t", samples)
        assert r.nodes == ["s", "x", 1, "t"]
        assert r.cost == pytest.approx(3 * d_scale * h_scale)


def test_time_dependent_labels_differ_by_arrival_time():
    """Two clean ways to m, arriving after 1 s and after 3 s (speed 1 m/s); m→t is over the HAL
    until t = 2 s. The early label must not drop the late one: only the late arrival gets
    through."""
    g = nx.MultiDiGraph()
    for u, v, length in [(0, "m", 1.0), (0, "w", 1.0), ("w", "m", 2.0), ("m", "t", 1.0)]:
        g.add_edge(u, v, 0, length=length)

    def at(u, v, k, t_s):
        d = g.edges[u, v, k]["length"]
        hpl = 80.0 if (u, v) == ("m", "t") and t_s < 2.0 else 10.0
        return np.array([d]), np.array([hpl]), np.zeros(1)

    for fault_max in (0.15, 0.0):  # 0: both labels carry slack 0, so slack cannot tell them
        r = best_path(g, 0, "t", at, fault_max, speed_mps=1.0)
        assert r.feasible and r.nodes == [0, "w", "m", "t"]


def test_a_timed_incumbent_is_judged_at_the_trip_speed():
    """At 1 m/s the incumbent 0→q→t reaches q after 1 s, where q→t's HPL is 30 m (cost 35);
    judged at the default 40 km/h it would look 6 m² cheap and hide 0→r→t (cost 20)."""
    g = nx.MultiDiGraph()
    for u, v in [(0, "q"), ("q", "t"), (0, "r"), ("r", "t")]:
        g.add_edge(u, v, 0, length=1.0)

    def at(u, v, k, t_s):
        hpl = {(0, "q"): 5.0, (0, "r"): 10.0, ("r", "t"): 10.0}.get(
            (u, v), 1.0 if t_s < 0.5 else 30.0)
        return np.array([1.0]), np.array([hpl]), np.zeros(1)

    incumbent = [(0, "q", 0), ("q", "t", 0)]
    assert evaluate_path(g, incumbent, at, speed_mps=1.0).cost == 35.0
    r = best_path(g, 0, "t", at, speed_mps=1.0, incumbent=incumbent)
    assert r.nodes == [0, "r", "t"] and r.cost == 20.0


def test_timed_diagnosis_uses_the_trip_speed():
    """At 100 m/s no path qualifies: the short way 0→3→1 (5 + 5 m) meets 3→1 before its HPL
    drops from 45 m at 0.2 s, the detour 0→2→1 (10 + 10 m) starts on a faulty node. The
    diagnosis evaluates both at 100 m/s (at 40 km/h 3→1 would be met after 0.45 s, at 20 m,
    and 2→1 after 0.9 s, at 20 m instead of 30 m)."""
    g = nx.MultiDiGraph()
    for u, v, length in [(0, 3, 5.0), (3, 1, 5.0), (0, 2, 10.0), (2, 1, 10.0)]:
        g.add_edge(u, v, 0, length=length)

    def at(u, v, k, t_s):
        hpl = {(3, 1): 45.0 if t_s < 0.2 else 20.0, (2, 1): 30.0 if t_s < 0.5 else 20.0}.get(
            (u, v), 10.0)
        return (np.array([g.edges[u, v, k]["length"]]), np.array([hpl]),
                np.array([float((u, v) == (0, 2))]))

    r = best_path(g, 0, 1, at, speed_mps=100.0)
    assert not r.feasible
    for name, edges in (("hal_only", [(0, 2, 0), (2, 1, 0)]),
                        ("fault_only", [(0, 3, 0), (3, 1, 0)])):
        want = evaluate_path(g, edges, at, speed_mps=100.0).summary()
        got = dict(r.diagnosis[name])
        assert got.pop("labels") > 0
        want.pop("labels")
        assert got == want, name
        assert got["feasible"] is False
    assert r.diagnosis["shortest_path_nodes_over_hal"] == 1  # node 1, reached at 0.1 s


@pytest.mark.parametrize("spacing_m", [1.0, 0.5])
def test_fault_repayment_bound_counts_nodes_by_their_spacing(spacing_m):
    """s→m: one faulty node; m→t: ten clean nodes (HPL 5 m) repay it (ratio 1/11) within a
    length bound of exactly the path: the remaining length over the node spacing counts the
    nodes still to come (by the HPL, or times the spacing, it would give up at s)."""
    g = nx.MultiDiGraph()
    g.add_edge("s", "m", 0, length=spacing_m)
    g.add_edge("m", "t", 0, length=10 * spacing_m)
    samples = {("s", "m", 0): (np.full(1, spacing_m), np.full(1, 5.0), np.ones(1)),
               ("m", "t", 0): (np.full(10, spacing_m), np.full(10, 5.0), np.zeros(10))}
    r = best_path(g, "s", "t", samples, max_distance_m=11 * spacing_m)
    assert r.feasible and r.fault_ratio == pytest.approx(1 / 11)


def test_k_shortest_takes_the_shorter_of_parallel_edges():
    g = nx.MultiDiGraph()
    g.add_edge(0, 1, 0, length=5.0)
    g.add_edge(0, 1, 1, length=9.0)
    g.add_edge(0, 1, 2, length=7.0)
    assert k_shortest_paths(g, 0, 1, 3) == [[(0, 1, 0)]]
