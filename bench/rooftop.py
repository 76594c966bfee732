"""What over-rooftop multiple diffraction adds to the demo's channel and integrity (issue 11):
the demo three times, one setting changed at a time — specular only (``lte.diffraction =
false``), first-order diffraction only (``lte.max_diffractions = 1``: D, GD, DG, WD, DW, no
strings over two or more roof edges), and the default (strings over up to 8 edges) — with the
received share of node × base-station pairs, base stations received per node, the
first-arrival excess distribution, the integrity summary and the route verdict."""

from __future__ import annotations

import tempfile

import numpy as np

from pipeline.config import load_config
from pipeline.runner import Runner

CASES = (("specular_only", ["lte.diffraction=false"]),
         ("first_order", ["lte.max_diffractions=1"]),
         ("multiple_default", []))


def run() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for name, overrides in CASES:
            runner = Runner(load_config("data/scenarios/helsinki.toml", overrides), cache,
                            echo=lambda s: None)
            summaries = {rep.stage: rep.summary for rep in runner.run("route")}
            lte = runner.artifact("lte")
            per_node = lte.received.sum(1)
            excess = lte.first_excess_m[lte.received]
            integrity, route = summaries["integrity"], summaries["route"]
            out[name] = {
                "overrides": overrides,
                "received_fraction": round(float(lte.received.mean()), 4),
                "base_stations_per_node_median": float(np.median(per_node)),
                "nodes_hearing_0_1_2_3_4": np.bincount(per_node, minlength=5).tolist(),
                "first_excess_m_p50_p90_p99": np.round(np.percentile(excess, [50, 90, 99]),
                                                       2).tolist(),
                "first_excess_within_1m_fraction": round(float(np.mean(excess <= 1.0)), 3),
                "faulty_fraction": round(integrity["fault_fraction"], 4),
                "hpl_median_m": round(integrity["hpl_median_m"], 2),
                "hpl_p95_m": round(integrity["hpl_p95_m"], 2),
                "route_feasible": bool(route["feasible"]),
                "lte_seconds": summaries["lte"]["seconds"]}
    return out


if __name__ == "__main__":
    from bench.common import write

    print(write("rooftop", run()))
