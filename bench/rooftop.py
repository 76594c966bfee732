"""The over-rooftop loss against exact references (issue 36), and what over-rooftop multiple
diffraction adds to the demo's channel and integrity (issue 11).

References (``references``): the product's Vogler series against the same integral by direct
quadrature (2 and 3 edges, bench/references/vogler.py); the former Bullington construction
(ITU-R P.526-15 §4.5.1), Epstein–Peterson and Deygout against Vogler on 2, 3, 5 and 10 screens
in paraxial geometries and on the issue's two cases; and rows of equal screens against the
Walfisch–Bertoni settled field as Xia & Bertoni's fit gives it.

The demo (``demo``):
the demo three times, one setting changed at a time — specular only (``lte.diffraction =
false``), first-order diffraction only (``lte.max_diffractions = 1``: D, GD, DG, WD, DW, no
strings over two or more roof edges), and the default (strings over up to 8 edges) — with the
received share of node × base-station pairs, base stations received per node, the
first-arrival excess distribution, the integrity summary and the route verdict."""

from __future__ import annotations

import tempfile

import numpy as np
import shapely

from bench.references.vogler import (
    deygout_db,
    epstein_peterson_db,
    equal_screens,
    vogler_by_quadrature,
)
from pipeline.config import load_config
from pipeline.runner import Runner
from stages.lte import propagation_paths
from stages.lte.rooftop import bullington_loss_db
from stages.lte.vogler import ALPHA_MERGE, edge_geometry, vogler_attenuation, vogler_loss_db
from stages.scene import SCREEN_WIDTH_M, scene_from_footprints

LAMBDA_M = 299792458.0 / 2.1e9  # the seed's carrier

CASES = (("specular_only", ["lte.diffraction=false"]),
         ("first_order", ["lte.max_diffractions=1"]),
         ("multiple_default", []))


def _profile_losses(d: np.ndarray, z: np.ndarray, lam: float) -> dict:
    v = vogler_loss_db(d, z, lam)
    return {"vogler_db": round(v, 2),
            "bullington_minus_vogler_db": round(float(bullington_loss_db(d, z, lam)) - v, 2),
            "epstein_peterson_minus_vogler_db": round(epstein_peterson_db(d, z, lam) - v, 2),
            "deygout_minus_vogler_db": round(deygout_db(d, z, lam) - v, 2)}


def close_edges() -> dict:
    """Two edges of equal height a gap apart between equal spans (tx and rx 10 m up): the loss
    the product gives (:func:`vogler_loss_db`, which merges pairs with α > ALPHA_MERGE), the
    bare series, and the direct quadrature (400 nodes a side), dB."""
    rows, worst_product, worst_series = [], 0.0, 0.0
    for span, h in ((500.0, 14.0), (100.0, 14.0), (500.0, 11.0)):
        for gap in (0.05, 0.2, 0.5, 1.0, 2.0, 5.0):
            d = np.array([0.0, span - gap / 2, span + gap / 2, 2 * span])
            z = np.array([10.0, h, h, 10.0])
            r, theta = edge_geometry(d, z)
            alpha = float(np.sqrt(r[0] * r[2] / ((r[0] + r[1]) * (r[1] + r[2]))))
            quad = -20 * np.log10(abs(vogler_by_quadrature(r, theta, LAMBDA_M, nodes=400)))
            series = -20 * np.log10(abs(vogler_attenuation(r, theta, LAMBDA_M)))
            product = vogler_loss_db(d, z, LAMBDA_M)
            if gap >= 0.2:  # the quadrature itself is not converged at 400 nodes below
                worst_product = max(worst_product, abs(product - quad))
                worst_series = max(worst_series, abs(series - quad))
            rows.append({"span_m": span, "top_m": h, "gap_m": gap, "alpha": round(alpha, 5),
                         "quadrature_db": round(quad, 3), "series_db": round(series, 3),
                         "product_db": round(product, 3)})
    return {"rows": rows, "alpha_merge": ALPHA_MERGE,
            "max_product_error_db": round(worst_product, 3),
            "max_series_error_db": round(worst_series, 3)}


def _d_path_db(xs_m, tops_m, tx_m, rx_m, width_m: float) -> tuple[str, float | None]:
    """The over-screen path (D or DD) of the product's whole channel behind 0.1 m footprints
    across the x axis: its label and gain over free space along its length, dB."""
    boxes = [shapely.box(x - 0.05, -300, x + 0.05, 300) for x in xs_m]
    scene = scene_from_footprints(boxes, tops_m, screen_width_m=width_m)
    paths = propagation_paths(scene, tx_m, rx_m[None], 299792458.0 / LAMBDA_M)[0]
    over = [i for i, lab in enumerate(paths.label) if lab in ("D", "DD")]
    if not over:
        return "none above the floor", None
    i = over[0]
    return str(paths.label[i]), round(float(20 * np.log10(
        abs(paths.gain[i]) * 4 * np.pi * paths.delay_s[i] * 299792458.0 / LAMBDA_M)), 2)


def thin_screen_channel() -> dict:
    """The product's whole channel behind 0.1 m screens (2.1 GHz, concrete), each screen a
    zero-thickness knife edge (the default) and a prism (``scene.screen_width_m`` 0), against
    Vogler (the Fresnel integral for one edge): paraxial, one screen 500 m from either end (both
    10 m up); and the issue's grazing cases (tx 35 m, a screen at 800 m, top 28 m, a second at
    400 m, top 30 m, under the string; rx 1.5 m at 1.2 km)."""
    out = {}
    cases = [(f"one_screen_top_{top:g}_m", [500.0], [top], np.array([0.0, 0.0, 10.0]),
              np.array([1000.0, 0.0, 10.0])) for top in (14.0, 19.0, 26.0)]
    grazing = (np.array([0.0, 0.0, 35.0]), np.array([1200.0, 0.0, 1.5]))
    cases += [("grazing_one_screen", [800.0], [28.0], *grazing),
              ("grazing_two_screens", [400.0, 800.0], [30.0, 28.0], *grazing)]
    for name, xs, tops, tx, rx in cases:
        d, z = np.r_[0.0, xs, rx[0]], np.r_[tx[2], tops, rx[2]]
        row = {"vogler_db": round(-vogler_loss_db(d, z, LAMBDA_M), 2)}
        for kind, width in (("screen", SCREEN_WIDTH_M), ("prism", 0.0)):
            row[f"{kind}_label"], row[f"{kind}_db"] = _d_path_db(xs, tops, tx, rx, width)
        out[name] = row
    return out


def references() -> dict:
    """The loss methods against Vogler, and Vogler against its independent checks."""
    rng = np.random.default_rng(36)
    worst = 0.0
    for trial in range(20):
        n = 2 + trial % 2
        r, theta = rng.uniform(20, 800, n + 1), rng.uniform(0.0, 0.05, n)
        a, b = vogler_attenuation(r, theta, LAMBDA_M), vogler_by_quadrature(r, theta, LAMBDA_M)
        worst = max(worst, abs(20 * np.log10(abs(a) / abs(b))))
    paraxial = {}
    for n in (2, 3, 5, 10):  # tx 35 m, n screens from 400 to 800 m sloping 30 → 28 m, rx 1.2 km
        d = np.r_[0.0, np.linspace(400.0, 800.0, n), 1200.0]
        z = np.r_[35.0, np.linspace(30.0, 28.0, n), 1.5]
        paraxial[f"{n}_screens"] = _profile_losses(d, z, LAMBDA_M)
    steep = {}  # the street case: tx 40 m, screens at 110 m (35 m) and 210 m (22 m)
    lam = 299792458.0 / 2.145e9
    for x in (225.0, 235.0, 250.0):
        d, z = np.array([0.0, 110.0, 210.0, x]), np.array([40.0, 35.0, 22.0, 1.5])
        r, theta = edge_geometry(d, z)
        steep[f"rx_{x:g}_m"] = {**_profile_losses(d, z, lam),
                                "last_hop_angle_deg": round(float(np.degrees(np.arctan(
                                    20.5 / (x - 210.0)))), 1)}
    settled = {}
    w = 50.0
    for gp in (0.1, 0.2):
        alpha = gp / np.sqrt(w / LAMBDA_M)
        q = {m: abs(vogler_attenuation(*equal_screens(m, w, -alpha), LAMBDA_M))
             for m in (10, 20, 40)}
        settled[f"g_p_{gp:g}"] = {
            "vogler_q_by_screens": {str(m): round(v, 4) for m, v in q.items()},
            "xia_bertoni_fit": round(3.502 * gp - 3.327 * gp ** 2 + 0.962 * gp ** 3, 4)}
    grazing = {str(m): round(abs(vogler_attenuation(*equal_screens(m, w, 0.0), LAMBDA_M)), 5)
               for m in (2, 5, 10, 20)}
    return {"vogler_series_vs_quadrature_max_db": float(f"{worst:.1e}"),
            "paraxial_screens": paraxial, "issue_steep_case": steep,
            "issue_grazing_case_400_800_m": _profile_losses(
                np.array([0.0, 400.0, 800.0, 1200.0]), np.array([35.0, 30.0, 28.0, 1.5]),
                LAMBDA_M),
            "equal_screens_settled_field": settled, "equal_screens_grazing_q": grazing,
            "close_edges": close_edges(), "thin_screen_channel": thin_screen_channel()}


def run() -> dict:
    out = {"references": references()}
    with tempfile.TemporaryDirectory() as cache:
        for name, overrides in CASES:
            runner = Runner(load_config("data/scenarios/helsinki.toml", overrides), cache,
                            echo=lambda s: None)
            summaries = {rep.stage: rep.summary for rep in runner.run("route")}
            lte = runner.artifact("lte")
            per_node = lte.received.sum(1)
            excess = lte.first_excess_m[lte.received]
            integrity, route = summaries["integrity"], summaries["route"]
            out.setdefault("demo", {})[name] = {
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
