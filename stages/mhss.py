"""Multiple hypothesis solution separation (MHSS): fault prediction and protection levels.

The seed's algorithm (Lee, Seo & Kassas 2020, "Fault prediction and HPL calculation"), as
DESIGN.md §3 "integrity" states it, batched over any leading shape:

- all-in-view WLS ``S0 = (GᵀWG)⁻¹GᵀW``, W = diag(σ⁻²); fault-tolerant ``Si = (GᵀRᵢWG)⁻¹GᵀRᵢW``
  for every subset of up to ``max_faults`` excluded measurements leaving a solvable geometry
  (``N_maxsub`` of them);
- ``K_MD0 = Q⁻¹(P_HMI / (4(N_maxsub+1)))``, ``K_MDi = Q⁻¹(P_HMI / (4 P_f (N_maxsub+1)))``,
  arguments clamped at 0.5 (K ≥ 0, the clamp is reported); ``K_fa = Q⁻¹(P_FA,hor/(4 N_maxsub))``;
- ``D_q^i = K_fa σ_ss,q^i`` with ``σ_ss² = [(Si−S0)W⁻¹(Si−S0)ᵀ]_qq`` (Blanch et al. 2012);
- ``PL0_q = K_MD0 σ0_q + Σ_j |S0_qj| b_int``, ``PLi_q = K_MDi σi_q + Σ_j |Si_qj| b_int + D_q^i``,
  ``PL_q = max(PL0_q, maxᵢ PLi_q)``, ``HPL = √(PL_E² + PL_N²)``;
- fault: some mode has ``|((Si − S0)Δρ)_q| > D_q^i`` for the predicted biases Δρ.

Fast path: each subset normal matrix is a rank-k downdate of GᵀWG (k ≤ 3 outer products
subtracted), inverted by a 4×4 Cholesky; only the E and N rows of Sᵢ are formed, and
``σ_ss² = (Pᵢ − P0)_qq`` because ``SᵢW⁻¹S0ᵀ = P0``. (A Woodbury update through the hat
matrix was tried first: it is as fast but loses digits on near-singular subsets.) Modes are
enumerated once per measurement count; the per-epoch work runs in Numba, in parallel over
epochs. Fewer than 5 measurements or a singular all-in-view geometry: HPL = +inf.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np
from scipy.stats import norm

from stages.frames import azel_from_enu, unit_from_azel
from stages.reception import DEFAULT_RECEIVER, GpsReceiver, gps_signals

SOLVABLE_TOL = 1e-9  # det(I − H_EE) below this: the subset geometry is singular
# Numba's parallel kernels: OpenMP before TBB (an older system TBB is tried first otherwise and
# only warns that it is too old; the result is the same, the warning is noise)
numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


# --------------------------------------------------------------------------- measurements

@dataclass
class Measurements:
    """One batch of node × epoch measurement sets, GPS slots first then LTE slots:
    ``G`` [K, T, n, 4], ``sigma_m``, ``bias_m`` [K, T, n], ``valid`` [K, T, n], ``n_gps``,
    ``n_lte`` [K, T]; the GPS reception counts [K, T]: ``n_gps_los`` (direct), ``n_gps_nlos``
    (reflection only, tracked), ``n_gps_dropped`` (reflection only, under the C/N0 threshold)."""

    G: np.ndarray
    sigma_m: np.ndarray
    bias_m: np.ndarray
    valid: np.ndarray
    n_gps: np.ndarray
    n_lte: np.ndarray
    n_gps_los: np.ndarray
    n_gps_nlos: np.ndarray
    n_gps_dropped: np.ndarray


@dataclass
class SatelliteSky:
    """GPS satellites seen from the area centre over T epochs, all [T, S]: ``az_deg``,
    ``el_deg``, ``usable`` (healthy and above the mask)."""

    az_deg: np.ndarray
    el_deg: np.ndarray
    usable: np.ndarray


@dataclass
class LteRanging:
    """LTE base stations and what K nodes measure of them: ``bs_enu_m`` [B, 3] (antenna ENU
    m); ``received``, ``bias_m``, ``sigma_m`` [K, B] (NaN where not received)."""

    bs_enu_m: np.ndarray
    received: np.ndarray
    bias_m: np.ndarray
    sigma_m: np.ndarray


def build_measurements(atlas, node_idx: np.ndarray, nodes_enu_m: np.ndarray,
                       sky: SatelliteSky, lte: LteRanging, sigma_ura_m: float = 1.0,
                       receiver: GpsReceiver = DEFAULT_RECEIVER) -> Measurements:
    """The measurement sets of K nodes over T epochs (DESIGN.md §3 "integrity").

    Parameters
    ----------
    atlas : stages.atlas.Atlas
        Looked up at ``node_idx`` [K] toward each satellite.
    node_idx : ndarray [K]
        Rows of the atlas.
    nodes_enu_m : ndarray [K, 3]
        Receiver positions (ENU m), for the LTE line-of-sight rows.
    sky : SatelliteSky
        Satellite directions [T, S].
    lte : LteRanging
        LTE measurements [K, B].
    sigma_ura_m : float
        GPS user range accuracy.
    receiver : GpsReceiver
        GPS reception model (:func:`stages.reception.gps_signals`): LOS → bias 0; blocked
        with a reflection → bias = its excess path, a measurement if tracked; blocked, none →
        absent.

    Returns
    -------
    Measurements
        GPS slots first, then LTE; the LTE row is the geometric direction node → antenna.
    """
    k, (t, s) = len(node_idx), sky.az_deg.shape
    where = (node_idx[:, None, None], sky.az_deg[None], sky.el_deg[None])
    los, excess = atlas.lookup(*where)
    co_db, cross_db = atlas.polar_losses(*where)
    gps = gps_signals(los, excess, co_db, cross_db, sky.el_deg, sky.usable, sigma_ura_m,
                      receiver)
    g_gps = np.broadcast_to(geometry_rows(sky.az_deg, sky.el_deg)[None], (k, t, s, 4))
    az, el = azel_from_enu(lte.bs_enu_m[None, :, :] - nodes_enu_m[:, None, :])  # [K, B]
    b = lte.bs_enu_m.shape[0]
    g_lte = np.broadcast_to(geometry_rows(az, el)[:, None], (k, t, b, 4))
    rep = (k, t, b)
    return Measurements(
        G=np.concatenate([g_gps, g_lte], axis=2),
        sigma_m=np.concatenate([gps.sigma_m, np.broadcast_to(lte.sigma_m[:, None], rep)],
                               axis=2),
        bias_m=np.concatenate([gps.bias_m, np.broadcast_to(np.nan_to_num(lte.bias_m)[:, None],
                                                           rep)], axis=2),
        valid=np.concatenate([gps.valid, np.broadcast_to(lte.received[:, None], rep)], axis=2),
        n_gps=gps.valid.sum(-1), n_lte=np.broadcast_to(lte.received.sum(-1)[:, None], (k, t)),
        n_gps_los=gps.los.sum(-1), n_gps_nlos=gps.nlos.sum(-1),
        n_gps_dropped=gps.dropped.sum(-1))


@dataclass(frozen=True)
class IntegrityParams:
    """MHSS settings; defaults are the seed's Table 1 and the WG-C ADD v3.0 P_FA allocation."""

    b_int_m: float = 0.5
    p_hmi: float = 0.01
    p_f: float = 2e-4
    p_fa_hor: float = 9e-8
    max_faults: int = 3
    method: str = "mhss"


@dataclass
class MHSSResult:
    """Per epoch (leading shape of the inputs): ``hpl_m``, ``pl_m`` [..., 2] (E, N),
    ``fault`` (predicted faulty signal), ``n_modes`` (N_maxsub), ``available`` (≥ 5
    measurements and a solvable all-in-view geometry), ``kmd_clamped`` (the K_MDi argument
    exceeded 0.5 and was clamped), ``n_valid``."""

    hpl_m: np.ndarray
    pl_m: np.ndarray
    fault: np.ndarray
    n_modes: np.ndarray
    available: np.ndarray
    kmd_clamped: np.ndarray
    n_valid: np.ndarray


def geometry_rows(az_deg, el_deg) -> np.ndarray:
    """Geometry-matrix rows of the seed: [−u_E, −u_N, −u_U, 1].

    Parameters
    ----------
    az_deg, el_deg : array_like
        Line-of-sight azimuth and elevation, degrees (broadcast).

    Returns
    -------
    ndarray [..., 4]
        u the ENU unit vector toward (az, el) (:func:`stages.frames.unit_from_azel`); the last
        column is the receiver clock.
    """
    u = unit_from_azel(az_deg, el_deg)
    return np.concatenate([-u, np.ones((*u.shape[:-1], 1))], axis=-1)


@lru_cache(maxsize=64)
def fault_modes(n: int, max_faults: int) -> np.ndarray:
    """Every fault mode of up to ``max_faults`` simultaneous faults among n measurements.

    Parameters
    ----------
    n : int
        Measurements.
    max_faults : int
        Largest subset (the seed: 3).

    Returns
    -------
    ndarray of int [M, 3]
        Excluded-measurement indices, −1 padded; M = Σ_k C(n, k), k = 1..max_faults.
    """
    modes = [c + (-1,) * (3 - len(c)) for k in range(1, max_faults + 1)
             for c in itertools.combinations(range(n), k)]
    return np.array(modes, dtype=np.int64).reshape(-1, 3)


@numba.njit(cache=True, nogil=True)
def _inv4(m):  # pragma: no cover (compiled)
    """Inverse and determinant of a symmetric 4×4 by Cholesky; (inverse, det, ok)."""
    low = np.zeros((4, 4))
    for i in range(4):
        for j in range(i + 1):
            s = m[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if s <= 0.0:
                    return low, 0.0, False
                low[i, i] = np.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    inv_l = np.zeros((4, 4))
    for i in range(4):
        inv_l[i, i] = 1.0 / low[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv_l[k, j]
            inv_l[i, j] = s / low[i, i]
    out = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            s = 0.0
            for k in range(max(i, j), 4):
                s += inv_l[k, i] * inv_l[k, j]
            out[i, j] = s
    det = (low[0, 0] * low[1, 1] * low[2, 2] * low[3, 3]) ** 2
    return out, det, True


@numba.njit(cache=True, nogil=True)
def _normal_matrix(g, w, n):  # pragma: no cover (compiled)
    """GᵀWG [4, 4] of the first n rows."""
    m0 = np.zeros((4, 4))
    for j in range(n):
        for a in range(4):
            for b in range(4):
                m0[a, b] += w[j] * g[j, a] * g[j, b]
    return m0


@numba.njit(cache=True, nogil=True)
def _mode_inverse(m0, det0, g, w, modes, m, k):  # pragma: no cover (compiled)
    """(Pᵢ, solvable) of mode m: the rank-k downdate GᵀWG − Σ_E w_j g_j g_jᵀ, inverted;
    solvable when det(Mᵢ)/det(M0) > SOLVABLE_TOL (Mᵢ = M0 (I − P0 Σ_E ...), same test)."""
    mi = m0.copy()
    for a in range(k):
        j = modes[m, a]
        for r in range(4):
            for c in range(4):
                mi[r, c] -= w[j] * g[j, r] * g[j, c]
    pi, det, ok = _inv4(mi)
    return pi, ok and det / det0 > SOLVABLE_TOL


@numba.njit(cache=True, nogil=True, parallel=True)
def _count_modes_kernel(g, w, n_valid, modes, mode_k, out_count,
                        out_ok):  # pragma: no cover (compiled)
    for e in numba.prange(g.shape[0]):
        n = n_valid[e]
        out_count[e], out_ok[e] = 0, False
        if n < 5:
            continue
        m0 = _normal_matrix(g[e], w[e], n)
        p0, det0, ok = _inv4(m0)
        if not ok or det0 <= 0.0:
            continue
        out_ok[e] = True
        c = 0
        for m in range(modes.shape[0]):
            k = mode_k[m]
            if modes[m, k - 1] >= n or n - k < 4:
                continue
            if _mode_inverse(m0, det0, g[e], w[e], modes, m, k)[1]:
                c += 1
        out_count[e] = c


@numba.njit(cache=True, nogil=True, parallel=True)
def _protection_kernel(g, w, bias, n_valid, modes, mode_k, b_int, k_md0, k_mdi, k_fa,
                       ok_in, out_pl, out_fault):  # pragma: no cover (compiled)
    for e in numba.prange(g.shape[0]):
        n = n_valid[e]
        if not ok_in[e]:
            out_pl[e, 0], out_pl[e, 1], out_fault[e] = np.inf, np.inf, False
            continue
        m0 = _normal_matrix(g[e], w[e], n)
        p0, det0, _ = _inv4(m0)
        dx0 = np.zeros(2)
        pl = np.zeros(2)
        for q in range(2):  # all-in-view: S0 = P0 Gᵀ W
            s_abs = 0.0
            for j in range(n):
                s0 = w[e, j] * (p0[q, 0] * g[e, j, 0] + p0[q, 1] * g[e, j, 1]
                                + p0[q, 2] * g[e, j, 2] + p0[q, 3] * g[e, j, 3])
                s_abs += abs(s0)
                dx0[q] += s0 * bias[e, j]
            pl[q] = k_md0[e] * np.sqrt(p0[q, q]) + s_abs * b_int
        fault = False
        excluded = np.zeros(n, np.bool_)
        for m in range(modes.shape[0]):
            k = mode_k[m]
            if modes[m, k - 1] >= n or n - k < 4:
                continue
            pi, solvable = _mode_inverse(m0, det0, g[e], w[e], modes, m, k)
            if not solvable:
                continue
            for a in range(k):
                excluded[modes[m, a]] = True
            for q in range(2):  # Sᵢ = Pᵢ Gᵀ Rᵢ W, rows E and N
                s_abs, dxi = 0.0, 0.0
                for j in range(n):
                    if excluded[j]:
                        continue
                    sij = w[e, j] * (pi[q, 0] * g[e, j, 0] + pi[q, 1] * g[e, j, 1]
                                     + pi[q, 2] * g[e, j, 2] + pi[q, 3] * g[e, j, 3])
                    s_abs += abs(sij)
                    dxi += sij * bias[e, j]
                threshold = k_fa[e] * np.sqrt(max(pi[q, q] - p0[q, q], 0.0))  # σ_ss = Pᵢ − P0
                pl_i = k_mdi[e] * np.sqrt(pi[q, q]) + s_abs * b_int + threshold
                if pl_i > pl[q]:
                    pl[q] = pl_i
                if abs(dxi - dx0[q]) > threshold:
                    fault = True
            for a in range(k):
                excluded[modes[m, a]] = False
        out_pl[e, 0], out_pl[e, 1], out_fault[e] = pl[0], pl[1], fault


def _compact(G, sigma, bias, valid):
    """Flatten leading dims and move each epoch's valid measurements to the front."""
    n = G.shape[-2]
    g = G.reshape(-1, n, 4)
    s = sigma.reshape(-1, n)
    b = bias.reshape(-1, n)
    v = valid.reshape(-1, n) & np.isfinite(s) & (s > 0) & np.isfinite(g).all(-1)
    order = np.argsort(~v, axis=1, kind="stable")
    take = np.take_along_axis
    g = take(g, order[..., None], 1)
    s, b, v = take(s, order, 1), take(b, order, 1), take(v, order, 1)
    n_valid = v.sum(1)
    n_max = max(int(n_valid.max(initial=0)), 1)
    w = np.where(v, 1.0 / np.where(v, s, 1.0) ** 2, 0.0)[:, :n_max]
    g = np.where(v[..., None], g, 0.0)[:, :n_max]
    b = np.where(v, np.nan_to_num(b), 0.0)[:, :n_max]
    return np.ascontiguousarray(g), np.ascontiguousarray(w), np.ascontiguousarray(b), n_valid


def solve(G: np.ndarray, sigma_m: np.ndarray, bias_m: np.ndarray,
          valid: np.ndarray | None = None, params: IntegrityParams = IntegrityParams()
          ) -> MHSSResult:
    """MHSS protection levels and fault prediction for a batch of epochs.

    Parameters
    ----------
    G : float[..., n, 4] geometry rows (E, N, U, clock), see :func:`geometry_rows`.
    sigma_m : float[..., n] measurement σ; bias_m : float[..., n] predicted biases (Δρ).
    valid : bool[..., n] present measurements (default: all; non-finite σ/G count as absent).
    params : :class:`IntegrityParams`; ``method="araim-add"`` runs :func:`araim_add_pl`.
    """
    G = np.asarray(G, dtype=float)
    lead = G.shape[:-2]
    sigma = np.broadcast_to(np.asarray(sigma_m, dtype=float), G.shape[:-1])
    bias = np.broadcast_to(np.asarray(bias_m, dtype=float), G.shape[:-1])
    valid = (np.ones(G.shape[:-1], bool) if valid is None
             else np.broadcast_to(np.asarray(valid, bool), G.shape[:-1]))
    if params.method == "araim-add":
        return araim_add_pl(G, sigma, bias, valid, params)
    if params.method != "mhss":
        raise ValueError(f"unknown integrity method {params.method!r}")
    g, w, b, n_valid = _compact(G, sigma, bias, valid)
    count = np.zeros(len(g), np.int64)
    ok = np.zeros(len(g), bool)
    pl = np.zeros((len(g), 2))
    fault = np.zeros(len(g), bool)
    # epochs grouped by measurement count: each group walks only its own fault modes (a batch
    # with one crowded epoch no longer makes every epoch enumerate that epoch's modes)
    for n in np.unique(n_valid):
        idx = np.flatnonzero(n_valid == n)
        width = max(int(n), 1)
        sub = (np.ascontiguousarray(g[idx, :width]), np.ascontiguousarray(w[idx, :width]),
               np.ascontiguousarray(b[idx, :width]), n_valid[idx])
        c, o, p_, f = _solve_group(*sub, params)
        count[idx], ok[idx], pl[idx], fault[idx] = c, o, p_, f
    arg_mdi = params.p_hmi / (4.0 * params.p_f * (count + 1))
    clamped = arg_mdi > 0.5
    hpl = np.hypot(pl[:, 0], pl[:, 1])
    return MHSSResult(hpl.reshape(lead), pl.reshape(*lead, 2), fault.reshape(lead),
                      count.reshape(lead), ok.reshape(lead), (clamped & ok).reshape(lead),
                      n_valid.reshape(lead))


def _solve_group(g, w, b, n_valid, params: IntegrityParams):
    """(mode count, solvable, PL [E, 2], fault) of E epochs with the same measurement count."""
    modes = fault_modes(g.shape[1], params.max_faults) if params.max_faults else np.zeros(
        (0, 3), np.int64)
    mode_k = (modes >= 0).sum(1).astype(np.int64)
    count = np.zeros(len(g), np.int64)
    ok = np.zeros(len(g), bool)
    _count_modes_kernel(g, w, n_valid, modes, mode_k, count, ok)
    nsub = np.maximum(count, 1)
    arg_md0 = params.p_hmi / (4.0 * (count + 1))
    arg_mdi = params.p_hmi / (4.0 * params.p_f * (count + 1))
    k_md0 = norm.isf(np.minimum(arg_md0, 0.5))
    k_mdi = norm.isf(np.minimum(arg_mdi, 0.5))
    k_fa = norm.isf(np.minimum(params.p_fa_hor / (4.0 * nsub), 0.5))
    pl = np.zeros((len(g), 2))
    fault = np.zeros(len(g), bool)
    _protection_kernel(g, w, b, n_valid, modes, mode_k, params.b_int_m, k_md0, k_mdi, k_fa,
                       ok, pl, fault)
    return count, ok, pl, fault


# --------------------------------------------------------------------------- ARAIM ADD

def _count_distribution(p: np.ndarray) -> np.ndarray:
    """P(exactly m of independent events occur), m = 0..len(p) (Poisson-binomial, by DP)."""
    dist = np.zeros(len(p) + 1)
    dist[0] = 1.0
    for pe in p:
        dist[1:] = dist[1:] * (1 - pe) + dist[:-1] * pe
        dist[0] *= 1 - pe
    return dist


def _solve_pl(sig0, b0, sig, thr, b, prior, rhs) -> float:
    """PL with 2Q((PL−b0)/σ0) + Σ p_k Q((PL−T_k−b_k)/σ_k) = rhs, by bisection (WG-C ADD v3.0)."""
    def excess(pl):
        return 2 * norm.sf((pl - b0) / sig0) + np.sum(prior * norm.sf((pl - thr - b) / sig)) - rhs

    lo, hi = 0.0, 10.0 * (b0 + sig0 + np.max(thr + b + 10 * sig, initial=0.0)) + 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class AddErrorModel:
    """The ADD's per-satellite error model, all [n]: ``c_int_m2`` and ``c_acc_m2`` (range
    variances for integrity and accuracy), ``b_nom_m`` (nominal bias bound), ``p_sat``
    (satellite fault prior); ``p_const`` the constellation fault priors by name."""

    c_int_m2: np.ndarray
    c_acc_m2: np.ndarray
    b_nom_m: np.ndarray
    p_sat: np.ndarray
    p_const: dict = field(default_factory=dict)


@dataclass(frozen=True)
class AddAllocation:
    """Integrity and continuity budget of the ADD baseline: P_HMI and P_FA, vertical and
    horizontal, and P_THRES (the unmonitored-fault threshold). Defaults: the ADD v3.0 LPV-200
    allocation (its Appendix D example)."""

    p_hmi_vert: float = 9.8e-8
    p_hmi_hor: float = 2e-9
    p_fa_vert: float = 3.9e-6
    p_fa_hor: float = 9e-8
    p_thres: float = 8e-8


def araim_baseline_pl(g_enu: np.ndarray, constellation: np.ndarray, errors: AddErrorModel,
                      allocation: AddAllocation = AddAllocation(),
                      bias_m: np.ndarray | None = None) -> dict:
    """WG-C ARAIM ADD v3.0 baseline protection levels of one epoch.

    Fault events: each satellite (prior ``p_sat``) and each constellation (``p_const[name]``,
    events with prior 0 are left out); monitored modes are all sets of up to r events, r the
    smallest order with P(more than r events) ≤ ``p_thres``; that rest is P_nm. Mode priors are
    exact products, Π p_in Π (1 − p_out). The PL solves the ADD's allocation equation by
    bisection (DESIGN.md §3 "integrity").

    Parameters
    ----------
    g_enu : ndarray [n, 3]
        Line-of-sight rows (−e_E, −e_N, −e_U); a clock column is added per constellation
        present.
    constellation : ndarray [n]
        Constellation name of each satellite.
    errors : AddErrorModel
        Variances, nominal biases and priors.
    allocation : AddAllocation
        P_HMI, P_FA, P_THRES.
    bias_m : ndarray [n], optional
        Predicted range biases for the fault test.

    Returns
    -------
    dict
        ``hpl``, ``vpl`` (m), ``pl`` [3] (E, N, U), ``n_modes``, ``p_nm``, ``k_fa`` [3],
        ``modes`` (per mode: excluded rows, prior, σ, σ_ss, b, T), ``fault``
        (|Δx_k − Δx_0| > T_k for ``bias_m``, when given) and ``available``. A mode whose
        remaining rows do not determine the position and the clocks of the constellations
        left is not monitorable: its prior joins P_nm. The epoch is unavailable (PLs +inf)
        when the all-in-view solution is undetermined or P_nm reaches P_HMI.
    """
    c_int_m2, c_acc_m2, b_nom_m = errors.c_int_m2, errors.c_acc_m2, errors.b_nom_m
    p_sat, p_const = errors.p_sat, errors.p_const
    p_hmi_vert, p_hmi_hor = allocation.p_hmi_vert, allocation.p_hmi_hor
    p_fa_vert, p_fa_hor, p_thres = allocation.p_fa_vert, allocation.p_fa_hor, allocation.p_thres
    n = len(g_enu)
    consts = list(dict.fromkeys(constellation))
    events = [(float(p_sat[j]), {j}) for j in range(n)]
    events += [(float(p_const.get(c, 0.0)), {j for j in range(n) if constellation[j] == c})
               for c in consts]
    events = [e for e in events if e[0] > 0]
    probs = np.array([e[0] for e in events])
    dist = _count_distribution(probs)
    tail = 1.0 - np.cumsum(dist)  # P(more than r events)
    order = int(np.argmax(tail <= p_thres))
    p_nm = float(max(tail[order], 0.0))

    def solution(rows: np.ndarray):
        """(P, S) of the WLS over ``rows``, or None where they do not determine the position
        and every remaining constellation's clock (fewer rows than unknowns, or singular)."""
        present = [c for c in consts if any(constellation[j] == c for j in rows)]
        if len(rows) < 3 + len(present):
            return None
        g = np.zeros((n, 3 + len(present)))
        g[:, :3] = g_enu
        for k, c in enumerate(present):
            g[:, 3 + k] = [1.0 if constellation[j] == c else 0.0 for j in range(n)]
        w = np.zeros(n)
        w[rows] = 1.0 / c_int_m2[rows]
        m = g.T @ (w[:, None] * g)
        if np.linalg.cond(m) > 1.0 / SOLVABLE_TOL:
            return None
        p = np.linalg.inv(m)
        return p, p @ g.T * w  # S [cols, n], zero on excluded rows

    unavailable = {"hpl": float("inf"), "vpl": float("inf"), "pl": np.full(3, np.inf),
                   "n_modes": 0, "p_nm": p_nm, "k_fa": np.full(3, np.nan), "modes": [],
                   "fault": False, "available": False}
    all_in_view = solution(np.arange(n))
    if all_in_view is None:
        return unavailable
    p0, s0 = all_in_view
    sig0 = np.sqrt(np.diag(p0)[:3])
    b0 = np.abs(s0[:3]) @ b_nom_m
    modes = []
    for r in range(1, order + 1):
        for combo in itertools.combinations(range(len(events)), r):
            out = set().union(*(events[k][1] for k in combo))
            keep = np.array([j for j in range(n) if j not in out], dtype=np.int64)
            prior = np.prod(probs[list(combo)]) * np.prod(np.delete(1 - probs, list(combo)))
            fit = solution(keep)
            if fit is None:  # not monitorable: its prior joins the unmonitored probability
                p_nm += float(prior)
                continue
            pk, sk = fit
            ds = sk[:3] - s0[:3]
            modes.append({"excluded": sorted(out), "prior": prior,
                          "sigma": np.sqrt(np.diag(pk)[:3]),
                          "sigma_ss": np.sqrt(np.einsum("qj,j,qj->q", ds, c_acc_m2, ds)),
                          "b": np.abs(sk[:3]) @ b_nom_m, "ds": ds})
    n_fm = len(modes)
    p_hmi = p_hmi_vert + p_hmi_hor
    if n_fm == 0 or p_nm >= p_hmi:
        return {**unavailable, "p_nm": p_nm, "n_modes": n_fm}
    k_fa = norm.isf(np.array([p_fa_hor / (4 * n_fm)] * 2 + [p_fa_vert / (2 * n_fm)]))
    for md in modes:
        md["T"] = k_fa * md["sigma_ss"]
    rhs = np.array([0.5 * p_hmi_hor] * 2 + [p_hmi_vert]) * (1 - p_nm / p_hmi)
    stack = {key: np.array([md[key] for md in modes]).reshape(n_fm, 3)
             for key in ("sigma", "T", "b")}
    prior = np.array([md["prior"] for md in modes])
    pl = np.array([_solve_pl(sig0[q], b0[q], stack["sigma"][:, q], stack["T"][:, q],
                             stack["b"][:, q], prior, rhs[q]) if rhs[q] > 0 else np.nan
                   for q in range(3)])
    fault = bool(bias_m is not None and any(
        np.any(np.abs(md["ds"][:2] @ bias_m) > md["T"][:2]) for md in modes))
    return {"hpl": float(np.hypot(pl[0], pl[1])), "vpl": float(pl[2]), "pl": pl,
            "n_modes": n_fm, "p_nm": p_nm, "k_fa": k_fa, "modes": modes, "fault": fault,
            "available": True}


def araim_add_pl(G, sigma, bias, valid, params: IntegrityParams) -> MHSSResult:
    """``solve(..., method="araim-add")``: the ADD baseline HPL per epoch.

    One clock, every measurement a fault event of prior ``p_f``, σ² as both C_int and C_acc,
    b_nom = b_int, horizontal allocation ``p_hmi`` / ``p_fa_hor``, P_THRES 8e-8 as the ADD's
    LPV-200.

    Parameters
    ----------
    G : ndarray [..., n, 4]
        Geometry rows.
    sigma, bias : ndarray [..., n]
        Range σ and predicted bias, m.
    valid : ndarray of bool [..., n]
        Measurements present.
    params : IntegrityParams
        ``p_f``, ``p_hmi``, ``p_fa_hor``, ``b_int_m``.

    Returns
    -------
    MHSSResult
        Fewer than 5 measurements: HPL +inf, unavailable.
    """
    lead = G.shape[:-2]
    g, s, b, v = (a.reshape(-1, *a.shape[len(lead):]) for a in (G, sigma, bias, valid))
    allocation = AddAllocation(p_hmi_vert=0.0, p_hmi_hor=params.p_hmi, p_fa_vert=0.0,
                               p_fa_hor=params.p_fa_hor)  # horizontal only; LPV-200 P_THRES
    out = {k: np.zeros(len(g)) for k in ("hpl", "pe", "pn", "modes")}
    fault, ok = np.zeros(len(g), bool), np.zeros(len(g), bool)
    for e in range(len(g)):
        rows = np.flatnonzero(v[e] & np.isfinite(s[e]))
        if len(rows) < 5:
            out["hpl"][e] = out["pe"][e] = out["pn"][e] = np.inf
            continue
        var = s[e, rows] ** 2
        errors = AddErrorModel(var, var, np.full(len(rows), params.b_int_m),
                               np.full(len(rows), params.p_f))
        r = araim_baseline_pl(g[e, rows, :3], np.zeros(len(rows)), errors, allocation,
                              np.nan_to_num(b[e, rows]))
        out["hpl"][e], out["pe"][e], out["pn"][e] = r["hpl"], r["pl"][0], r["pl"][1]
        out["modes"][e], fault[e], ok[e] = r["n_modes"], r["fault"], r["available"]
    return MHSSResult(out["hpl"].reshape(lead), np.stack([out["pe"], out["pn"]], -1).reshape(
        *lead, 2), fault.reshape(lead), out["modes"].astype(int).reshape(lead),
        ok.reshape(lead), np.zeros(lead, bool), v.sum(-1).reshape(lead))
