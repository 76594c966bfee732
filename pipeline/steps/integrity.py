"""integrity step: atlas + lte + sky → MHSS HPL and fault per node × epoch (zarr, Dask)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.parallel import open_chunked_group, run_resumable_chunks, worker_cached
from pipeline.steps.atlas import load_atlas
from pipeline.steps.base import Context, Step, step_sources
from pipeline.steps.nodes import load_nodes, node_positions
from stages import lte as lte_mod
from stages import mhss as mhss_mod
from stages import reception as reception_mod

COUNTS = ("n_gnss", "n_lte", "n_gnss_los", "n_gnss_nlos", "n_gnss_dropped")
BY_SYSTEM = ("n_los_by_system", "n_nlos_by_system", "n_dropped_by_system")
ARRAYS = {"hpl_m": "float64", "fault": "bool", "available": "bool", "n_modes": "int32",
          "kmd_clamped": "bool", "fault_kinds": "uint8", "fault_ratio": "float32",
          **dict.fromkeys(COUNTS, "int16")}
FILLS = {"float64": float("nan"), "float32": float("nan"), "bool": False, "int32": 0,
         "int16": 0, "int8": 0, "uint8": 0}


def _lte_ranging(lte_dir: str, i0: int, i1: int) -> mhss_mod.LteRanging:
    import zarr

    lte = zarr.open_group(Path(lte_dir) / "lte.zarr", mode="r")
    sigma = lte_mod.sigma_received_m(lte["power_dbm"][i0:i1], lte["received"][i0:i1])
    return mhss_mod.LteRanging(np.array(lte.attrs["bs_enu_m"]).reshape(-1, 3),
                               np.isfinite(sigma), lte["bias_m"][i0:i1], sigma)


def _chunk(i0: int, i1: int, zarr_path: str, atlas_dir: str, lte_dir: str,
           nodes_dir: str, sky: mhss_mod.SatelliteSky, params: mhss_mod.IntegrityParams,
           receiver: reception_mod.GnssReceiver, clock: str) -> dict:
    """Nodes i0..i1: measurements, MHSS, write their rows."""
    import zarr

    part = load_atlas(Path(atlas_dir)).read_rows(i0, i1)
    nodes = worker_cached(("nodes", nodes_dir), lambda: node_positions(Path(nodes_dir)))
    m, r, kinds = mhss_mod.measure_and_solve(part, nodes[i0:i1], sky,
                                             _lte_ranging(lte_dir, i0, i1), receiver, params,
                                             clock)
    root = zarr.open_group(zarr_path, mode="r+")
    for name, arr in (("hpl_m", r.hpl_m), ("fault", r.fault), ("available", r.available),
                      ("n_modes", r.n_modes), ("kmd_clamped", r.kmd_clamped),
                      ("fault_kinds", kinds), ("fault_ratio", r.fault_ratio),
                      ("n_gnss", m.n_gnss), ("n_lte", m.n_lte),
                      ("n_gnss_los", m.n_los.sum(-1)), ("n_gnss_nlos", m.n_nlos.sum(-1)),
                      ("n_gnss_dropped", m.n_dropped.sum(-1)),
                      ("n_los_by_system", m.n_los), ("n_nlos_by_system", m.n_nlos),
                      ("n_dropped_by_system", m.n_dropped)):
        root[name][i0:i1] = arr
    return {"node_epochs": int(r.hpl_m.size)}


def build(ctx: Context) -> dict:
    """MHSS over every node chunk (resuming finished ones); returns the integrity figures."""
    sky = ctx.upstream("sky")
    n_nodes = len(load_nodes(ctx.paths["nodes"]).nodes)
    t, c = len(sky.times_utc), ctx.cfg.integrity.chunk_nodes
    systems = list(dict.fromkeys(sorted(sky.systems, key=mhss_mod.SYSTEM_ORDER.index)))
    zpath = ctx.out_dir / "integrity.zarr"
    attrs = {"build": {"nodes": n_nodes, "epochs": t, "chunk": c},
             "times_utc_ns": sky.times_utc.astype(np.int64).tolist(),
             "params": ctx.cfg.section("integrity"), "systems": systems,
             "clock": ctx.cfg.gnss.clock, "fault_kind_bits": mhss_mod.KIND_BITS}
    arrays = {k: ((n_nodes, t), (c, t), v, FILLS[v]) for k, v in ARRAYS.items()}
    arrays.update({k: ((n_nodes, t, len(systems)), (c, t, len(systems)), "int8", 0)
                   for k in BY_SYSTEM})
    open_chunked_group(zpath, arrays, attrs)
    t0 = time.perf_counter()
    ran, resumed, res = run_resumable_chunks(
        ctx.out_dir, "integrity", n_nodes, c, _chunk,
        (str(zpath), str(ctx.paths["atlas"]), str(ctx.paths["lte"]), str(ctx.paths["nodes"]),
         mhss_mod.SatelliteSky(sky.az_deg, sky.el_deg, sky.usable, sky.systems),
         ctx.cfg.integrity.params, ctx.cfg.gnss.receiver, ctx.cfg.gnss.clock),
        ctx.scheduler, "integrity")
    seconds = time.perf_counter() - t0
    out = load_integrity(ctx.out_dir)
    return {"nodes": n_nodes, "epochs": t, "node_epochs": n_nodes * t,
            "seconds": round(seconds, 2), "chunks_ran": ran, "chunks_reused": resumed,
            "node_epochs_per_s": round(sum(r["node_epochs"] for r in res) / max(seconds, 1e-9)),
            "reception": ctx.cfg.gnss.reception, "clock": ctx.cfg.gnss.clock,
            **summary(out)}


def summary(out: IntegrityArtifact) -> dict:
    """Availability, faulty share, HPL median/p95, the measurement counts' medians (in all and
    per constellation), and what the faulty node-epochs' detections rest on."""
    hpl = out.hpl_m[out.available]
    reflected = int(out.n_gnss_nlos.sum() + out.n_gnss_dropped.sum())
    per_system = {s: {k: float(np.median(getattr(out, f"n_{k}_by_system")[..., i]))
                      for k in ("los", "nlos", "dropped")}
                  for i, s in enumerate(out.systems)}
    faulty = out.fault
    attribution = {k: float(v) for k, v in mhss_mod.fault_kind_shares(
        faulty, out.fault_kinds, out.systems).items()}
    return {"available_fraction": float(out.available.mean()),
            "fault_fraction": float(faulty.mean()),
            "hpl_median_m": float(np.median(hpl)) if hpl.size else None,
            "hpl_p95_m": float(np.percentile(hpl, 95)) if hpl.size else None,
            "kmd_clamped_fraction": float(out.kmd_clamped.mean()),
            **{f"median_{n}": float(np.median(getattr(out, n))) for n in COUNTS},
            "systems": list(out.systems), "per_system_median": per_system,
            "fault_attribution": attribution,
            "nlos_tracked_fraction": float(out.n_gnss_nlos.sum() / reflected) if reflected
            else None}


@dataclass
class IntegrityArtifact:
    """Per node × epoch: ``hpl_m``, ``fault``, ``available``, ``n_modes``, ``kmd_clamped``,
    ``fault_kinds`` (:data:`stages.mhss.KIND_BITS` of what a detection rests on),
    ``fault_ratio`` (the largest test statistic over its threshold), ``n_gnss``, ``n_lte``,
    ``n_gnss_los``, ``n_gnss_nlos``, ``n_gnss_dropped`` [N, T]; per constellation of
    ``systems``: ``n_los_by_system``, ``n_nlos_by_system``, ``n_dropped_by_system``
    [N, T, C]; ``times_utc`` [T]."""

    times_utc: np.ndarray
    systems: tuple[str, ...]
    hpl_m: np.ndarray
    fault: np.ndarray
    available: np.ndarray
    n_modes: np.ndarray
    kmd_clamped: np.ndarray
    fault_kinds: np.ndarray
    fault_ratio: np.ndarray
    n_gnss: np.ndarray
    n_lte: np.ndarray
    n_gnss_los: np.ndarray
    n_gnss_nlos: np.ndarray
    n_gnss_dropped: np.ndarray
    n_los_by_system: np.ndarray
    n_nlos_by_system: np.ndarray
    n_dropped_by_system: np.ndarray


def load_integrity(d: Path) -> IntegrityArtifact:
    """The integrity artifact of folder ``d``."""
    import zarr

    root = zarr.open_group(d / "integrity.zarr", mode="r")
    return IntegrityArtifact(np.array(root.attrs["times_utc_ns"]).astype("datetime64[ns]"),
                             tuple(root.attrs["systems"]),
                             *(root[n][:] for n in (*ARRAYS, *BY_SYSTEM)))


def _metres(x) -> str:
    return "—" if x is None else f"{x:.1f} m"


def describe(s: dict) -> str:
    """The summary line: availability, faulty share and HPL; the measurements per node-epoch
    (medians), per constellation LOS / NLOS tracked / NLOS dropped; what detections rest on."""
    per = mhss_mod.per_system_text(s["per_system_median"])
    rests = mhss_mod.fault_kinds_text(s["fault_attribution"])
    return (f"{s['node_epochs']:,} node-epochs ({s['node_epochs_per_s']:,}/s), available "
            f"{s['available_fraction']:.1%}, faulty {s['fault_fraction']:.1%}, HPL median "
            f"{_metres(s['hpl_median_m'])}, p95 {_metres(s['hpl_p95_m'])} (of available "
            f"node-epochs); median {s['median_n_gnss']:g} GNSS + {s['median_n_lte']:g} LTE; "
            f"per constellation (median LOS/NLOS tracked/NLOS dropped by C/N0, "
            f"{s['reception']}): {per}; faulty node-epochs' detections rest on {rests} "
            f"(clock: {s['clock'].replace('_', ' ')})")


STEP = Step("integrity", ("atlas", "lte", "sky", "nodes"), ("integrity", "gnss"),
            step_sources(__name__, "mhss", "reception", "tracking", "frames", "sky",
                         helpers=("parallel",)),
            build, load_integrity, resumable=True, files=("integrity.zarr/zarr.json",),
            describe=describe)
