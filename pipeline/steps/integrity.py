"""integrity step: atlas + lte + sky → MHSS HPL and fault per node × epoch (zarr, Dask)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config import Config
from pipeline.parallel import open_chunked_group, run_resumable_chunks, worker_cached
from pipeline.steps.atlas import load_atlas
from pipeline.steps.base import Context, Step, step_sources
from pipeline.steps.nodes import load_nodes, node_positions
from stages import atlas as atlas_mod
from stages import lte as lte_mod
from stages import mhss as mhss_mod
from stages import reception as reception_mod

COUNTS = ("n_gps", "n_lte", "n_gps_los", "n_gps_nlos", "n_gps_dropped")
ARRAYS = {"hpl_m": "float64", "fault": "bool", "available": "bool", "n_modes": "int32",
          "kmd_clamped": "bool", **dict.fromkeys(COUNTS, "int16")}
FILLS = {"float64": float("nan"), "bool": False, "int32": 0, "int16": 0}


def integrity_params(cfg: Config) -> mhss_mod.IntegrityParams:
    """``[integrity]`` as the MHSS parameters."""
    i = cfg.integrity
    return mhss_mod.IntegrityParams(i.b_int_m, i.p_hmi, i.p_f, i.p_fa_hor, i.max_faults,
                                    i.method)


def gps_receiver(cfg: Config) -> reception_mod.GpsReceiver:
    """``[gps]``'s reception settings as the receiver model."""
    g = cfg.gps
    return reception_mod.GpsReceiver(
        g.reception, g.rx_power_dbw, g.antenna_gain_zenith_dbic, g.antenna_gain_5deg_dbic,
        g.antenna_axial_ratio_db, g.noise_figure_db, g.cn0_threshold_dbhz, g.dll_bandwidth_hz,
        g.dll_spacing_chips)


def measure_and_solve(atlas, enu_m: np.ndarray, sky: mhss_mod.SatelliteSky,
                      lte: mhss_mod.LteRanging, sigma_ura_m: float,
                      receiver: reception_mod.GpsReceiver, params: mhss_mod.IntegrityParams):
    """(Measurements, MHSSResult) of the K receivers ``enu_m`` whose atlas rows are ``atlas``."""
    m = mhss_mod.build_measurements(atlas, np.arange(len(enu_m)), enu_m, sky, lte, sigma_ura_m,
                                    receiver)
    return m, mhss_mod.solve(m.G, m.sigma_m, m.bias_m, m.valid, params)


def _lte_ranging(lte_dir: str, i0: int, i1: int) -> mhss_mod.LteRanging:
    import zarr

    lte = zarr.open_group(Path(lte_dir) / "lte.zarr", mode="r")
    sigma = lte_mod.sigma_received_m(lte["power_dbm"][i0:i1], lte["received"][i0:i1])
    return mhss_mod.LteRanging(np.array(lte.attrs["bs_enu_m"]).reshape(-1, 3),
                               np.isfinite(sigma), lte["bias_m"][i0:i1], sigma)


def _chunk(i0: int, i1: int, zarr_path: str, atlas_dir: str, lte_dir: str,
           nodes_dir: str, sky: mhss_mod.SatelliteSky, params: mhss_mod.IntegrityParams,
           sigma_ura_m: float, receiver: reception_mod.GpsReceiver) -> dict:
    """Nodes i0..i1: measurements, MHSS, write their rows."""
    import zarr

    full = load_atlas(Path(atlas_dir))
    part = atlas_mod.Atlas(full.grid, full.los[i0:i1], full.nlos_excess_m[i0:i1],
                           full.reflection_loss_db[i0:i1], full.co_loss_db[i0:i1],
                           full.cross_loss_db[i0:i1])  # decoded to numpy
    nodes = worker_cached(("nodes", nodes_dir), lambda: node_positions(Path(nodes_dir)))
    m, r = measure_and_solve(part, nodes[i0:i1], sky, _lte_ranging(lte_dir, i0, i1),
                             sigma_ura_m, receiver, params)
    root = zarr.open_group(zarr_path, mode="r+")
    for name, arr in (("hpl_m", r.hpl_m), ("fault", r.fault), ("available", r.available),
                      ("n_modes", r.n_modes), ("kmd_clamped", r.kmd_clamped),
                      *((n, getattr(m, n)) for n in COUNTS)):
        root[name][i0:i1] = arr
    return {"node_epochs": int(r.hpl_m.size)}


def build(ctx: Context) -> dict:
    """MHSS over every node chunk (resuming finished ones); returns the integrity figures."""
    sky = ctx.upstream("sky")
    n_nodes = len(load_nodes(ctx.paths["nodes"]).nodes)
    t, c = len(sky.times_utc), ctx.cfg.integrity.chunk_nodes
    zpath = ctx.out_dir / "integrity.zarr"
    attrs = {"build": {"nodes": n_nodes, "epochs": t, "chunk": c},
             "times_utc_ns": sky.times_utc.astype(np.int64).tolist(),
             "params": ctx.cfg.section("integrity")}
    open_chunked_group(zpath, {k: ((n_nodes, t), (c, t), v, FILLS[v])
                               for k, v in ARRAYS.items()}, attrs)
    t0 = time.perf_counter()
    ran, resumed, res = run_resumable_chunks(
        ctx.out_dir, "integrity", n_nodes, c, _chunk,
        (str(zpath), str(ctx.paths["atlas"]), str(ctx.paths["lte"]), str(ctx.paths["nodes"]),
         mhss_mod.SatelliteSky(sky.az_deg, sky.el_deg, sky.usable), integrity_params(ctx.cfg),
         ctx.cfg.gps.sigma_ura_m, gps_receiver(ctx.cfg)), ctx.scheduler, "integrity")
    seconds = time.perf_counter() - t0
    out = load_integrity(ctx.out_dir)
    return {"nodes": n_nodes, "epochs": t, "node_epochs": n_nodes * t,
            "seconds": round(seconds, 2), "chunks_ran": ran, "chunks_reused": resumed,
            "node_epochs_per_s": round(sum(r["node_epochs"] for r in res) / max(seconds, 1e-9)),
            "reception": ctx.cfg.gps.reception, **summary(out)}


def summary(out: IntegrityArtifact) -> dict:
    """Availability, faulty share, HPL median/p95, and the measurement counts' medians."""
    hpl = out.hpl_m[out.available]
    reflected = int(out.n_gps_nlos.sum() + out.n_gps_dropped.sum())
    return {"available_fraction": float(out.available.mean()),
            "fault_fraction": float(out.fault.mean()),
            "hpl_median_m": float(np.median(hpl)) if hpl.size else None,
            "hpl_p95_m": float(np.percentile(hpl, 95)) if hpl.size else None,
            "kmd_clamped_fraction": float(out.kmd_clamped.mean()),
            **{f"median_{n}": float(np.median(getattr(out, n))) for n in COUNTS},
            "nlos_tracked_fraction": float(out.n_gps_nlos.sum() / reflected) if reflected
            else None}


@dataclass
class IntegrityArtifact:
    """Per node × epoch: ``hpl_m``, ``fault``, ``available``, ``n_modes``, ``kmd_clamped``,
    ``n_gps``, ``n_lte``, ``n_gps_los``, ``n_gps_nlos``, ``n_gps_dropped`` [N, T];
    ``times_utc`` [T]."""

    times_utc: np.ndarray
    hpl_m: np.ndarray
    fault: np.ndarray
    available: np.ndarray
    n_modes: np.ndarray
    kmd_clamped: np.ndarray
    n_gps: np.ndarray
    n_lte: np.ndarray
    n_gps_los: np.ndarray
    n_gps_nlos: np.ndarray
    n_gps_dropped: np.ndarray


def load_integrity(d: Path) -> IntegrityArtifact:
    """The integrity artifact of folder ``d``."""
    import zarr

    root = zarr.open_group(d / "integrity.zarr", mode="r")
    return IntegrityArtifact(np.array(root.attrs["times_utc_ns"]).astype("datetime64[ns]"),
                             *(root[n][:] for n in ARRAYS))


def _metres(x) -> str:
    return "—" if x is None else f"{x:.1f} m"


def describe(s: dict) -> str:
    """The summary line."""
    return (f"{s['node_epochs']:,} node-epochs ({s['node_epochs_per_s']:,}/s), available "
            f"{s['available_fraction']:.1%}, faulty {s['fault_fraction']:.1%}, HPL median "
            f"{_metres(s['hpl_median_m'])}, p95 {_metres(s['hpl_p95_m'])} (of available "
            f"node-epochs); median "
            f"{s['median_n_gps']:g} GPS + {s['median_n_lte']:g} LTE; GPS per node-epoch "
            f"(median): {s['median_n_gps_los']:g} LOS, {s['median_n_gps_nlos']:g} NLOS "
            f"tracked, {s['median_n_gps_dropped']:g} NLOS dropped by C/N0 ({s['reception']})")


STEP = Step("integrity", ("atlas", "lte", "sky", "nodes"), ("integrity", "gps"),
            step_sources(__name__, "mhss", "reception", "tracking", "frames",
                         helpers=("parallel",)),
            build, load_integrity, resumable=True, files=("integrity.zarr/zarr.json",),
            describe=describe)
