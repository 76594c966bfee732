"""MHSS throughput: Numba fast path vs brute force, mixed measurement counts, Dask scaling,
the Helsinki stage."""

from __future__ import annotations

import tempfile
import time

import numba
import numpy as np

from bench.common import best_of, timed_stage
from pipeline.parallel import map_chunks
from stages.mhss import geometry_rows, solve
from tests.mhss_reference import mhss_reference


def _batch(rng, epochs: int, n: int):
    G = geometry_rows(rng.uniform(0, 360, (epochs, n)), rng.uniform(5, 85, (epochs, n)))
    sigma = rng.uniform(0.5, 5.0, (epochs, n))
    bias = np.where(rng.random((epochs, n)) < 0.2, rng.uniform(0, 50, (epochs, n)), 0.0)
    return G, sigma, bias


def _solve_one_thread(G, sigma, bias):
    numba.set_num_threads(1)  # thread-local in Numba: pins this Dask worker thread only
    return solve(G, sigma, bias).hpl_m


def run() -> dict:
    rng = np.random.default_rng(0)
    out: dict = {"max_faults": 3, "by_n": {}}
    for n in (8, 12, 16):
        G, s, b = _batch(rng, 20000, n)
        solve(G[:10], s[:10], b[:10])  # compile / load the cached kernels
        fast = best_of(lambda G=G, s=s, b=b: solve(G, s, b), 3)
        k = 30
        ref = best_of(lambda G=G, s=s, b=b, n=n, k=k: [
            mhss_reference(G[i], s[i], b[i], np.ones(n, bool)) for i in range(k)], 1)
        out["by_n"][str(n)] = {
            "modes": int(solve(G[:1], s[:1], b[:1]).n_modes[0]),
            "fast_node_epochs_per_s": round(len(G) / fast),
            "brute_force_node_epochs_per_s": round(k / ref, 1),
            "speedup": round((len(G) / fast) / (k / ref), 1)}
    # many base stations: 12-measurement epochs alone, and with 0.1 % 40-measurement epochs
    # mixed into the same padded batch (each walks its own 10,701 fault modes)
    G, s, b = _batch(rng, 20000, 40)
    valid = np.zeros((20000, 40), bool)
    valid[:, :12] = True
    alone = best_of(lambda: solve(G[:, :12], s[:, :12], b[:, :12]), 3)
    valid[:20] = True
    solve(G[:2], s[:2], b[:2], valid[:2])  # compile the 40-measurement group
    mixed = best_of(lambda: solve(G, s, b, valid), 3)
    out["mixed_counts_n12"] = {"epochs": 20000, "epochs_with_40": 20,
                               "alone_s": round(alone, 3), "mixed_s": round(mixed, 3),
                               "ratio": round(mixed / alone, 2)}
    # Dask scaling: Numba pinned to one thread per task, 1 vs 2 Dask workers
    G, s, b = _batch(rng, 40000, 12)
    chunks = [(G[i:i + 5000], s[i:i + 5000], b[i:i + 5000]) for i in range(0, len(G), 5000)]
    scaling = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        map_chunks(_solve_one_thread, chunks, num_workers=workers)
        scaling[str(workers)] = round(len(G) / (time.perf_counter() - t0))
    out["dask_threads_node_epochs_per_s_n12"] = scaling
    out["dask_speedup_2_vs_1"] = round(scaling["2"] / scaling["1"], 2)
    with tempfile.TemporaryDirectory() as tmp:
        _, _, rep = timed_stage("integrity", tmp, ("atlas", "lte", "sky"))
    out["helsinki_integrity"] = {k: rep.summary[k] for k in (
        "nodes", "epochs", "node_epochs", "seconds", "node_epochs_per_s", "available_fraction",
        "fault_fraction", "hpl_median_m", "hpl_p95_m", "median_n_gnss", "median_n_lte")}
    out["helsinki_integrity"]["stage_seconds_incl_io"] = round(rep.seconds, 2)
    return out
