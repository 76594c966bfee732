"""The demo's LTE path loss against the ITU-R P.1411 over-rooftop model (§4.2.2.1).

For every node × base-station pair of the Helsinki demo whose direct path is blocked and
whose station stands inside P.1411's range of validity (4–55 m, 20–5,000 m, receiver below
the mean roof height), the site-specific urban model's basic transmission loss
L = L_bf + L_rts + L_msd (P.1411-12 eqs. (3)–(17): free space, Ikegami roof-to-street
diffraction with its street-orientation term, and the multi-screen term blending the
Walfisch–Bertoni L1_msd and the Saunders–Bonar/Xia L2_msd at the settled-field distance) is
computed from the demo's own geometry along the ground track: h_r the mean top height of the
walls crossed, l the length over them, b the mean crossing pitch (two crossings per building),
w2 twice the receiver's distance to the last wall crossed, φ the angle between the street at
the receiver and the track. The project's loss is the transmit power minus the received power
of all its paths. Results: mean, median and spread of the difference on the pairs both
receive, and the share of pairs each one receives at the seed's −130 dB threshold.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.config import load_config
from pipeline.runner import Runner
from stages.frames import C_M_S
from stages.lte import SceneGeometry, legs_clear

ROOT = Path(__file__).resolve().parents[1]
THRESHOLD_DB = 130.0


def _l1_msd(f_mhz, d_m, h1, hr, b):
    """Walfisch–Bertoni-type L1_msd of P.1411-12 §4.2.2.1 (f > 2 GHz constants)."""
    dh = h1 - hr
    if h1 > hr:
        l_bsh, ka, kd = -18.0 * math.log10(1.0 + dh), 71.4, 18.0
    else:
        l_bsh, kd = 0.0, 18.0 - 15.0 * dh / hr
        ka = 73.0 - 1.6 * dh * d_m / 1000.0 if d_m < 500.0 else 73.0 - 0.8 * dh
    return l_bsh + ka + kd * math.log10(d_m / 1000.0) - 8.0 * math.log10(f_mhz) \
        - 9.0 * math.log10(b)


def _l2_msd(f_mhz, d_m, h1, hr, b):
    """The settled-field L2_msd = −10 log10(Q_M²) of P.1411-12 §4.2.2.1."""
    lam = C_M_S / (f_mhz * 1e6)
    dh = h1 - hr
    dh_u = 10 ** (-math.log10(math.sqrt(b / lam)) - math.log10(d_m) / 9.0
                  + 10.0 / 9.0 * math.log10(b / 2.35))
    dh_l = ((0.00023 * b * b - 0.1827 * b - 9.4978) / math.log10(f_mhz) ** 2.938
            + 0.000781 * b + 0.06923)
    if h1 > hr + dh_u:
        q = 2.35 * (dh / d_m * math.sqrt(b / lam)) ** 0.9
    elif h1 >= hr + dh_l:
        q = b / d_m
    else:
        theta, rho = math.atan(dh / b), math.hypot(dh, b)
        q = b / (2 * math.pi * d_m) * math.sqrt(lam / rho) * (1 / theta - 1 / (2 * math.pi
                                                                              + theta))
    return -10.0 * math.log10(q * q)


def p1411_over_rooftop_db(f_hz, d_m, h1, h2, hr, length_m, b, w2, phi_deg) -> float:
    """Basic transmission loss (dB) of P.1411-12 §4.2.2.1, urban, over roof-tops."""
    f_mhz = f_hz / 1e6
    lam = C_M_S / f_hz
    l_bf = 32.4 + 20 * math.log10(d_m / 1000.0) + 20 * math.log10(f_mhz)
    if phi_deg < 35:
        l_ori = -10.0 + 0.354 * phi_deg
    elif phi_deg < 55:
        l_ori = 2.5 + 0.075 * (phi_deg - 35.0)
    else:
        l_ori = 4.0 - 0.114 * (phi_deg - 55.0)
    l_rts = -8.2 - 10 * math.log10(w2) + 10 * math.log10(f_mhz) + 20 * math.log10(hr - h2) \
        + l_ori
    dh1 = h1 - hr
    d_s = lam * d_m * d_m / (dh1 * dh1)
    d_bp = abs(dh1) * math.sqrt(length_m / lam)
    upp, low = _l1_msd(f_mhz, d_bp, h1, hr, b), _l2_msd(f_mhz, d_bp, h1, hr, b)
    mid, gap = (upp + low) / 2, upp - low
    l1, l2 = _l1_msd(f_mhz, d_m, h1, hr, b), _l2_msd(f_mhz, d_m, h1, hr, b)
    x = math.log10(d_m) - math.log10(d_bp)
    if gap > 0:
        l_msd = (-math.tanh(x / 0.1) * (l1 - mid) + mid if length_m > d_s
                 else math.tanh(x / 0.1) * (l2 - mid) + mid)
    elif gap == 0:
        l_msd = l2
    else:
        zeta = gap * 0.0417
        l_msd = (l1 - math.tanh(x / zeta) * (upp - mid) - upp + mid if length_m > d_s
                 else l2 + math.tanh(x / zeta) * (mid - low) + mid - low)
    return max(l_bf + l_rts + l_msd, l_bf)


def _street_directions(nodes) -> dict:
    """Unit street direction (east, north) at every edge node, from its neighbours on the edge."""
    out = {}
    edge = nodes[nodes["kind"] == "edge"].sort_values("offset_m")
    for _, g in edge.groupby(["u", "v", "key"]):
        xy = g[["e_m", "n_m"]].to_numpy()
        if len(xy) < 2:
            continue
        d = np.gradient(xy, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        out.update(zip(g.index, d, strict=True))
    return out


def run() -> dict:
    runner = Runner(load_config(ROOT / "data/scenarios/helsinki.toml"), ROOT / "cache",
                    echo=lambda s: None)
    scene, lte = runner.artifact("scene"), runner.artifact("lte")
    nodes = runner.artifact("nodes").nodes
    import zarr

    attrs = zarr.open_group(lte.zarr_path, mode="r").attrs
    tx_power, freq = np.array(attrs["tx_power_dbm"]), np.array(attrs["frequency_hz"])
    roofs = SceneGeometry(scene).roofs
    street = _street_directions(nodes)
    rows = np.array(sorted(street))
    rx = nodes.loc[rows, ["e_m", "n_m", "up_m"]].to_numpy()
    diffs, project_rx, p1411_rx, skipped = [], [], [], {"station_height": 0, "no_roofs": 0}
    for j, tx in enumerate(lte.bs_enu_m):
        if not 4.0 <= tx[2] <= 55.0:
            skipped["station_height"] += len(rows)
            continue
        blocked = ~legs_clear(scene, [np.broadcast_to(tx, rx.shape)], [rx])
        k, t, top = roofs.crossings(tx[:2], rx[:, :2])
        for r in np.flatnonzero(blocked):
            on = k == r
            d = float(np.hypot(*(rx[r, :2] - tx[:2])))
            if on.sum() < 2 or not 20.0 <= d <= 5000.0:
                skipped["no_roofs"] += 1
                continue
            tr, tops = t[on], top[on]
            hr = float(tops.mean())
            if hr <= rx[r, 2] + 0.5:
                skipped["no_roofs"] += 1
                continue
            length = float((tr.max() - tr.min()) * d)
            b = float(np.clip(2 * length / max(on.sum() - 1, 1), 10.0, 100.0))
            w2 = float(np.clip(2 * (1 - tr.max()) * d, 5.0, 50.0))
            u = (rx[r, :2] - tx[:2]) / d
            phi = math.degrees(math.acos(min(1.0, abs(float(u @ street[rows[r]])))))
            loss = p1411_over_rooftop_db(freq[j], d, float(tx[2]), float(rx[r, 2]), hr,
                                         max(length, 1.0), b, w2, phi)
            node = int(rows[r])
            got = lte.received[node, j]
            project = float(tx_power[j] - lte.power_dbm[node, j]) if got else np.inf
            project_rx.append(got)
            p1411_rx.append(loss <= THRESHOLD_DB)
            if got:
                diffs.append(project - loss)
    diffs = np.array(diffs)
    return {"pairs_compared": len(project_rx), "skipped": skipped,
            "received_share_project": round(float(np.mean(project_rx)), 4),
            "received_share_p1411_at_130_db": round(float(np.mean(p1411_rx)), 4),
            "loss_difference_db_project_minus_p1411": {
                "pairs": len(diffs), "mean": round(float(diffs.mean()), 2),
                "median": round(float(np.median(diffs)), 2),
                "std": round(float(diffs.std()), 2),
                "p5": round(float(np.percentile(diffs, 5)), 2),
                "p95": round(float(np.percentile(diffs, 95)), 2)},
            "note": "P.1411 assumes roofs of about equal height and a regular street grid; "
                    "the demo's station 3 (73 m) lies above its 55 m limit and is skipped"}
