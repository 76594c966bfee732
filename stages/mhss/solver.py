"""Multiple hypothesis solution separation (MHSS): fault prediction and protection levels.

The seed's algorithm (Lee, Seo & Kassas 2020, "Fault prediction and HPL calculation"), as
DESIGN.md §3 "integrity" states it, batched over any leading shape, for geometry rows with 3
position and C = 1..5 clock columns:

- all-in-view WLS ``S0 = (GᵀWG)⁻¹GᵀW``, W = diag(σ⁻²); fault-tolerant ``Si = (GᵀRᵢWG)⁻¹GᵀRᵢW``
  for every subset of up to ``max_faults`` excluded measurements leaving a solvable geometry
  (``N_maxsub`` of them);
- ``K_MD0 = Q⁻¹(P_HMI / (4(N_maxsub+1)))``, ``K_MDi = Q⁻¹(P_HMI / (4 P_f (N_maxsub+1)))``,
  arguments clamped at 0.5 (K ≥ 0, the clamp is reported); ``K_fa = Q⁻¹(P_FA,hor/(4 N_maxsub))``;
- ``D_q^i = K_fa σ_ss,q^i`` with ``σ_ss² = [(Si−S0)W⁻¹(Si−S0)ᵀ]_qq`` (Blanch et al. 2012);
- ``PL0_q = K_MD0 σ0_q + Σ_j |S0_qj| b_int``, ``PLi_q = K_MDi σi_q + Σ_j |Si_qj| b_int + D_q^i``,
  ``PL_q = max(PL0_q, maxᵢ PLi_q)``, ``HPL = √(PL_E² + PL_N²)``;
- fault: some mode has ``|((Si − S0)Δρ)_q| > D_q^i`` for the predicted biases Δρ.

A clock column with no row left in a subset (a mode that excludes every satellite of a
constellation) is dropped from that subset's solution, as a receiver would: the position comes
from the rest. A column with no row at all is dropped from every solution.

Fast and exact. Per epoch, once: P0 = (GᵀWG)⁻¹, U = P0Gᵀ and the hat matrix H = GP0Gᵀ. Per
mode E (|E| = k ≤ 3), the Woodbury identity gives everything from one k×k system
A = W_E⁻¹ − H_EE (a dropped clock column c adds a pseudo-row e_c of weight −1: the pinned
block of Mᵢ + e_c e_cᵀ leaves the position rows unchanged):

    Pᵢ = P0 + U_E A⁻¹ U_Eᵀ,   σᵢ² − σ0² = σ_ss² = u_qᵀ A⁻¹ u_q   (u_q the E/N rows of U_E),
    (Sᵢ − S0)Δρ |_q = v_qᵀ (H W Δρ − H_E· W_E Δρ_E)_E − S0_qE Δρ_E,   v_q = A⁻¹ u_q,
    Sᵢ,qj = S0,qj + v_qᵀ W H_Ej  (j ∉ E),

and det(Mᵢ)/det(M0) = det(W_E) det(A) (the solvability guard of the seed's fast path, on the
same quantity). Only ``Σ_j |Sᵢ,qj|`` costs O(n) per mode; it is bounded above by the triangle
inequality, ``Σ_{j∉E} |S0,qj| + Σ_x |v_q,x| Σ_j |W H_xj|``, and computed exactly only for the
modes whose bound could beat the largest PL found so far: the maximum is the brute force's.
Everything runs in Numba, in parallel over epochs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np
from scipy.special import comb
from scipy.stats import norm

SOLVABLE_TOL = 1e-9  # det(Mᵢ)/det(M0) below this: the subset geometry is singular
PIVOT_RTOL = 1e-12  # a Cholesky pivot below this fraction of its diagonal: M0 is singular
SEPARATION_RTOL = 1e-9  # σ_ss² below this fraction of σ0²: the mode's solution is the
# all-in-view one (it excludes only rows their own clock absorbs) and tests nothing
PRUNE_RTOL = 1e-12  # a bound within this of the best PL is computed exactly (rounding)
MAX_COLUMNS = 8  # 3 position + up to 5 clock columns
# Numba's parallel kernels: OpenMP before TBB (an older system TBB is tried first otherwise and
# only warns that it is too old; the result is the same, the warning is noise)
numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


@dataclass(frozen=True)
class IntegrityParams:
    """MHSS settings; defaults are the seed's Table 1 and the WG-C ADD v3.0 P_FA allocation.
    ``p_const``: the prior of a constellation-wide fault of the ARAIM baseline (WG-C ADD v3.0
    Appendix D ISM, 1e-4); the seed's MHSS has none."""

    b_int_m: float = 0.5
    p_hmi: float = 0.01
    p_f: float = 2e-4
    p_fa_hor: float = 9e-8
    max_faults: int = 3
    method: str = "mhss"
    p_const: float = 1e-4


@dataclass
class MHSSResult:
    """Per epoch (leading shape of the inputs): ``hpl_m``, ``pl_m`` [..., 2] (E, N),
    ``fault`` (predicted faulty signal), ``n_modes`` (N_maxsub), ``available`` (≥ 5
    measurements and a solvable all-in-view geometry), ``kmd_clamped`` (the K_MDi argument
    exceeded 0.5 and was clamped), ``n_valid``; ``fault_excluded`` [..., 3] the measurements
    (indices into the input's n axis, −1 padded) that the mode with the largest
    test-statistic-to-threshold ratio excludes, and ``fault_ratio`` that ratio (> 1: faulty)."""

    hpl_m: np.ndarray
    pl_m: np.ndarray
    fault: np.ndarray
    n_modes: np.ndarray
    available: np.ndarray
    kmd_clamped: np.ndarray
    n_valid: np.ndarray
    fault_excluded: np.ndarray
    fault_ratio: np.ndarray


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
        Excluded-measurement indices, −1 padded; M = Σ_k C(n, k), k = 1..max_faults, in the
        order the solver walks them (k = 1, 2, 3; lexicographic within each k).
    """
    modes = [c + (-1,) * (3 - len(c)) for k in range(1, max_faults + 1)
             for c in itertools.combinations(range(n), k)]
    return np.array(modes, dtype=np.int64).reshape(-1, 3)


def mode_count_bound(n: int, max_faults: int) -> int:
    """Σ_k C(n, k), k = 1..max_faults: the modes an epoch of n measurements can have."""
    return int(sum(comb(n, k, exact=True) for k in range(1, max_faults + 1)))


# --------------------------------------------------------------------------- kernels

@numba.njit(cache=True, nogil=True)
def _spd_inverse(a, m):  # pragma: no cover (compiled)
    """Inverse and determinant of a symmetric positive definite m×m by Cholesky; ok False
    where it is not positive definite."""
    low = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if s <= PIVOT_RTOL * a[i, i]:
                    return low, 0.0, False
                low[i, i] = np.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    inv_l = np.zeros((m, m))
    det = 1.0
    for i in range(m):
        inv_l[i, i] = 1.0 / low[i, i]
        det *= low[i, i] * low[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s -= low[i, k] * inv_l[k, j]
            inv_l[i, j] = s / low[i, i]
    out = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(max(i, j), m):
                s += inv_l[k, i] * inv_l[k, j]
            out[i, j] = s
    return out, det, True


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_small(a, rhs, d):  # pragma: no cover (compiled)
    """det(a) and a⁻¹ rhs (rhs [d, 2], overwritten) by Gaussian elimination with partial
    pivoting; ``a`` [d, d] is overwritten."""
    det = 1.0
    for col in range(d):
        piv = col
        big = abs(a[col, col])
        for r in range(col + 1, d):
            if abs(a[r, col]) > big:
                piv, big = r, abs(a[r, col])
        if big == 0.0:
            return 0.0
        if piv != col:
            det = -det
            for c in range(d):
                a[col, c], a[piv, c] = a[piv, c], a[col, c]
            for c in range(2):
                rhs[col, c], rhs[piv, c] = rhs[piv, c], rhs[col, c]
        det *= a[col, col]
        for r in range(col + 1, d):
            f = a[r, col] / a[col, col]
            if f != 0.0:
                for c in range(col, d):
                    a[r, c] -= f * a[col, c]
                for c in range(2):
                    rhs[r, c] -= f * rhs[col, c]
    for c in range(2):
        for r in range(d - 1, -1, -1):
            s = rhs[r, c]
            for k in range(r + 1, d):
                s -= a[r, k] * rhs[k, c]
            rhs[r, c] = s / a[r, r]
    return det


@numba.njit(cache=True, nogil=True, inline="always")
def _mode_system(ex, k, elim, n_elim, w, h, u, p0, a, rhs, yv, y, yc, wb):
    # pragma: no cover (compiled)
    """Fill A, the right-hand sides u_q and the projected bias of mode ``ex[:k]`` with the
    pseudo-rows of the dropped clock columns ``elim[:n_elim]``; returns d = k + n_elim."""
    d = k + n_elim
    for i in range(d):
        xi = ex[i] if i < k else -1
        ci = elim[i - k] if i >= k else -1
        for jj in range(d):
            xj = ex[jj] if jj < k else -1
            cj = elim[jj - k] if jj >= k else -1
            if xi >= 0 and xj >= 0:
                v = -h[xi, xj]
                if xi == xj:
                    v += 1.0 / w[xi]
            elif xi >= 0:
                v = -u[cj, xi]
            elif xj >= 0:
                v = -u[ci, xj]
            else:
                v = -p0[ci, cj] - (1.0 if ci == cj else 0.0)
            a[i, jj] = v
        for q in range(2):
            rhs[i, q] = u[q, xi] if xi >= 0 else p0[q, ci]
        # the bias projected on row i, less the excluded measurements' own part
        s = y[xi] if xi >= 0 else yc[ci]
        for t in range(k):
            j = ex[t]
            s -= (h[xi, j] if xi >= 0 else u[ci, j]) * wb[j]
        yv[i] = s
    return d


@numba.njit(cache=True, nogil=True, inline="always")
def _next_combination(ex, k, n):  # pragma: no cover (compiled)
    """Advance ``ex[:k]`` to the next k-combination of range(n) in lexicographic order;
    False after the last."""
    t = k - 1
    while t >= 0 and ex[t] == n - k + t:
        t -= 1
    if t < 0:
        return False
    ex[t] += 1
    for r in range(t + 1, k):
        ex[r] = ex[r - 1] + 1
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _dropped_columns(ex, k, small_rows, small_n, elim):  # pragma: no cover (compiled)
    """Write into ``elim`` the clock columns whose every row ``ex[:k]`` excludes; their
    number."""
    n_elim = 0
    for c in range(small_n.shape[0]):
        if small_n[c] == 0:
            continue
        inside = True
        for r in range(small_n[c]):
            hit = False
            for t in range(k):
                if ex[t] == small_rows[c, r]:
                    hit = True
            if not hit:
                inside = False
        if inside:
            elim[n_elim] = c
            n_elim += 1
    return n_elim


@numba.njit(cache=True, nogil=True, inline="always")
def _projections(mat, we, wb, n, proj, abs_sum):  # pragma: no cover (compiled)
    """Per row x of ``mat``: Σ_j mat_xj w_j Δρ_j into ``proj``, Σ_j |w_j mat_xj| into
    ``abs_sum``."""
    for i in range(mat.shape[0]):
        acc, tot = 0.0, 0.0
        for j in range(n):
            acc += mat[i, j] * wb[j]
            tot += abs(we[j] * mat[i, j])
        proj[i], abs_sum[i] = acc, tot


@numba.njit(cache=True, nogil=True)
def _epoch_setup(ge, we, be, n, max_faults):  # pragma: no cover (compiled)
    """Per-epoch quantities of the Woodbury form (module docstring): P0, U = P0Gᵀ, H = GP0Gᵀ,
    W·Δρ, HWΔρ and UWΔρ, the row sums Σ_j|w_j H_xj| and Σ_j|w_j U_cj|, S0's E/N rows and
    Σ_j|S0_qj|; the clock columns with at most ``max_faults`` rows (``small``: a mode may drop
    them), each row's membership of one, and the number of unknowns."""
    m = ge.shape[1]
    m0 = np.zeros((m, m))
    for j in range(n):
        for r in range(m):
            for c in range(m):
                m0[r, c] += we[j] * ge[j, r] * ge[j, c]
    small_rows = np.full((m, 3), -1, np.int64)
    small_n = np.zeros(m, np.int64)
    in_small = np.zeros(n, np.bool_)
    columns = m  # position and non-empty clock columns: the unknowns
    for c in range(3, m):
        cnt = 0
        for j in range(n):
            if ge[j, c] != 0.0:
                if cnt < 3:
                    small_rows[c, cnt] = j
                cnt += 1
        if cnt == 0:  # no row at all: pinned, dropped from every solution
            m0[c, c] = 1.0
            columns -= 1
        elif cnt <= max_faults:
            small_n[c] = cnt
            for r in range(cnt):
                in_small[small_rows[c, r]] = True
    p0, det0, ok = _spd_inverse(m0, m)
    u = np.zeros((m, n))
    h = np.zeros((n, n))
    wb = np.empty(n)
    y, r_abs = np.zeros(n), np.zeros(n)
    yc, rc_abs = np.zeros(m), np.zeros(m)
    s0, a0 = np.empty((2, n)), np.zeros(2)
    if not ok or det0 <= 0.0:
        return (False, p0, u, h, wb, y, r_abs, yc, rc_abs, s0, a0, small_rows, small_n,
                in_small, columns)
    for r in range(m):
        for j in range(n):
            acc = 0.0
            for c in range(m):
                acc += p0[r, c] * ge[j, c]
            u[r, j] = acc
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for c in range(m):
                acc += ge[i, c] * u[c, j]
            h[i, j] = acc
            h[j, i] = acc
    for j in range(n):
        wb[j] = we[j] * be[j]
    _projections(h, we, wb, n, y, r_abs)  # per measurement row of H
    _projections(u, we, wb, n, yc, rc_abs)  # per clock row of U (the pseudo-rows)
    for q in range(2):
        for j in range(n):
            s0[q, j] = we[j] * u[q, j]
            a0[q] += abs(s0[q, j])
    return (True, p0, u, h, wb, y, r_abs, yc, rc_abs, s0, a0, small_rows, small_n, in_small,
            columns)


@numba.njit(cache=True, nogil=True, inline="always")
def _general_mode(ex, k, elim, n_elim, ctx, ws, out):  # pragma: no cover (compiled)
    """One mode by the d×d system (any k, dropped clock columns as pseudo-rows): writes
    (σᵢ²_E, σᵢ²_N, σ_ss²_E, σ_ss²_N, Δ_E, Δ_N, bound_E, bound_N, det(Mᵢ)/det(M0)) into
    ``out`` and v_q into ``ws``'s ``rhs``, and returns that determinant ratio (≤ 0: singular,
    ``out`` left as it was). ``ctx`` the epoch's (w, Δρ, H, U, P0, HWΔρ, UWΔρ, WΔρ, Σ|WH|,
    Σ|WU|, S0, Σ|S0|), ``ws`` (A, rhs, projected bias) scratch."""
    we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0 = ctx
    a, rhs, yv = ws
    d = _mode_system(ex, k, elim, n_elim, we, h, u, p0, a, rhs, yv, y, yc, wb)
    ratio = _solve_small(a, rhs, d) * (-1.0 if n_elim % 2 else 1.0)
    for t in range(k):
        ratio *= we[ex[t]]
    if not ratio > 0.0:
        return 0.0
    for q in range(2):
        quad, stat, bound = 0.0, 0.0, a0[q]
        for i in range(d):
            quad += rhs[i, q] * (u[q, ex[i]] if i < k else p0[q, elim[i - k]])
            stat += rhs[i, q] * yv[i]
            bound += abs(rhs[i, q]) * (r_abs[ex[i]] if i < k else rc_abs[elim[i - k]])
        for t in range(k):
            stat -= s0[q, ex[t]] * be[ex[t]]
            bound -= abs(s0[q, ex[t]])
        out[q] = p0[q, q] + quad
        out[2 + q] = quad
        out[4 + q] = stat
        out[6 + q] = bound
    out[8] = ratio
    return ratio


@numba.njit(cache=True, nogil=True, inline="always")
def _pair(a_, b_, n, ctx, ws, inv_w, in_small, small_rows, small_n, columns, mi, terms, excl,
          ex, elim, out):  # pragma: no cover (compiled)
    """The mode {a_, b_} into ``terms`` / ``excl`` column mi by its 2×2 system in closed form
    (v_q = B⁻¹ u_q); a mode that drops a clock column by :func:`_general_mode`."""
    we, be, h, u, p0, y, _yc, wb, r_abs, _rc, s0, a0 = ctx
    excl[0, mi], excl[1, mi], excl[2, mi] = a_, b_, -1
    terms[8, mi] = 0.0
    if in_small[a_] or in_small[b_]:
        ex[0], ex[1], ex[2] = a_, b_, -1
        n_elim = _dropped_columns(ex, 2, small_rows, small_n, elim)
        if n_elim > 0:
            if n - 2 >= columns - n_elim and _general_mode(ex, 2, elim, n_elim, ctx, ws,
                                                           out) > 0.0:
                for t in range(9):
                    terms[t, mi] = out[t]
            return
    if n - 2 < columns:
        return
    haa, hab, hbb = h[a_, a_], h[a_, b_], h[b_, b_]
    b11, b12, b22 = inv_w[a_] - haa, -hab, inv_w[b_] - hbb
    det_b = b11 * b22 - b12 * b12
    ratio = we[a_] * we[b_] * det_b
    if not ratio > 0.0:
        return
    i11, i12, i22 = b22 / det_b, -b12 / det_b, b11 / det_b
    ya = y[a_] - haa * wb[a_] - hab * wb[b_]
    yb = y[b_] - hab * wb[a_] - hbb * wb[b_]
    for q in range(2):
        uqa, uqb = u[q, a_], u[q, b_]
        va, vb = i11 * uqa + i12 * uqb, i12 * uqa + i22 * uqb
        quad = uqa * va + uqb * vb
        terms[q, mi] = p0[q, q] + quad
        terms[2 + q, mi] = quad
        terms[4 + q, mi] = va * ya + vb * yb - s0[q, a_] * be[a_] - s0[q, b_] * be[b_]
        terms[6 + q, mi] = (a0[q] - abs(s0[q, a_]) - abs(s0[q, b_]) + abs(va) * r_abs[a_]
                            + abs(vb) * r_abs[b_])
    terms[8, mi] = ratio


@numba.njit(cache=True, nogil=True, inline="always")
def _triples(a_, b_, n, ctx, ws, inv_w, h_diag, in_small, small_rows, small_n, columns, mi,
             terms, excl, ex, elim, out):  # pragma: no cover (compiled)
    """Every mode {a_, b_, c}, c > b_, into ``terms`` [9, M] (row 8: det(Mᵢ)/det(M0), 0 where
    singular) and ``excl`` [3, M] from column mi on: the 3×3 system by its 2×2 block of
    (a_, b_), shared by every c (the Schur complement of c's row), in one branch-free loop over
    c; the modes that drop a clock column are then redone by :func:`_general_mode`. Returns
    the next column."""
    we, be, h, u, p0, y, _yc, wb, r_abs, _rc, s0, a0 = ctx
    haa, hab, hbb = h[a_, a_], h[a_, b_], h[b_, b_]
    b11, b12, b22 = inv_w[a_] - haa, -hab, inv_w[b_] - hbb
    det_b = b11 * b22 - b12 * b12
    n_c = n - b_ - 1
    for r in range(n_c):
        excl[0, mi + r], excl[1, mi + r], excl[2, mi + r] = a_, b_, b_ + 1 + r
    if det_b == 0.0 or n - 3 < columns - 1:  # singular block, or too few rows in any case
        for r in range(n_c):
            terms[8, mi + r] = 0.0
    else:
        i11, i12, i22 = b22 / det_b, -b12 / det_b, b11 / det_b
        guard = we[a_] * we[b_] * det_b
        singular_rows = n - 3 < columns  # no dropped column: too few rows left
        ha, hb = h[a_], h[b_]
        for q in range(2):
            uqa, uqb = u[q, a_], u[q, b_]
            ta, tb = i11 * uqa + i12 * uqb, i12 * uqa + i22 * uqb  # B⁻¹ u_q(a, b)
            ya = y[a_] - haa * wb[a_] - hab * wb[b_]
            yb = y[b_] - hab * wb[a_] - hbb * wb[b_]
            base_bound = a0[q] - abs(s0[q, a_]) - abs(s0[q, b_])
            base_stat = s0[q, a_] * be[a_] + s0[q, b_] * be[b_]
            uq, s0q = u[q], s0[q]
            for r in range(n_c):  # branch-free: the compiler vectorises it
                c = b_ + 1 + r
                hac, hbc = ha[c], hb[c]
                z1 = -(i11 * hac + i12 * hbc)  # B⁻¹ h, h = (−H_ac, −H_bc)
                z2 = -(i12 * hac + i22 * hbc)
                sch = inv_w[c] - h_diag[c] + hac * z1 + hbc * z2  # α − hᵀB⁻¹h
                vc = (uq[c] + hac * ta + hbc * tb) / sch
                va = ta - z1 * vc
                vb = tb - z2 * vc
                quad = uqa * va + uqb * vb + uq[c] * vc
                k = mi + r
                terms[q, k] = p0[q, q] + quad
                terms[2 + q, k] = quad
                terms[4 + q, k] = (va * (ya - hac * wb[c]) + vb * (yb - hbc * wb[c])
                                   + vc * (y[c] - hac * wb[a_] - hbc * wb[b_] - h_diag[c] * wb[c])
                                   - base_stat - s0q[c] * be[c])
                terms[6 + q, k] = (base_bound - abs(s0q[c]) + abs(va) * r_abs[a_]
                                   + abs(vb) * r_abs[b_] + abs(vc) * r_abs[c])
                if q == 0:
                    terms[8, k] = 0.0 if singular_rows else guard * we[c] * sch
    for r in range(n_c):
        c = b_ + 1 + r
        k = mi + r
        if in_small[a_] or in_small[b_] or in_small[c]:
            ex[0], ex[1], ex[2] = a_, b_, c
            n_elim = _dropped_columns(ex, 3, small_rows, small_n, elim)
            if n_elim > 0:
                terms[8, k] = 0.0
                if n - 3 >= columns - n_elim and _general_mode(ex, 3, elim, n_elim, ctx, ws,
                                                               out) > 0.0:
                    for t in range(9):
                        terms[t, k] = out[t]
    return mi + n_c


@numba.njit(cache=True, nogil=True, inline="always")
def _exact_sabs(ex, k, elim, n_elim, rhs, n, we, h, u, s0, q):  # pragma: no cover
    """Σ_{j∉E} |Sᵢ,qj| of the mode whose v_q is ``rhs[:, q]``."""
    d = k + n_elim
    total = 0.0
    for j in range(n):
        sij = s0[q, j]
        for x in range(d):
            sij += rhs[x, q] * we[j] * (h[ex[x], j] if x < k else u[elim[x - k], j])
        total += abs(sij)
    for t in range(k):  # the excluded rows carry no weight in Sᵢ
        j = ex[t]
        sij = s0[q, j]
        for x in range(d):
            sij += rhs[x, q] * we[j] * (h[ex[x], j] if x < k else u[elim[x - k], j])
        total -= abs(sij)
    return total


@numba.njit(cache=True, nogil=True)
def _lone_rows(ge, we, n):  # pragma: no cover (compiled)
    """(rows kept [n_r], 1/w of the rows set aside): a row set aside is the only row of its
    clock column with no other clock entry, so that its own clock absorbs it. The solution
    without it and its column is the solution with both (position and every other clock), its
    S0 entries are zero, and a mode that also excludes it is the same solution: its
    determinant ratio is that mode's times 1/w (module docstring)."""
    m = ge.shape[1]
    lone = np.zeros(n, np.bool_)
    for c in range(3, m):
        cnt, row = 0, -1
        for j in range(n):
            if ge[j, c] != 0.0:
                cnt += 1
                row = j
        if cnt == 1:
            others = 0
            for c2 in range(3, m):
                if c2 != c and ge[row, c2] != 0.0:
                    others += 1
            if others == 0:
                lone[row] = True
    n_lone = 0
    for j in range(n):
        n_lone += lone[j]
    keep = np.empty(n - n_lone, np.int64)
    inv_w = np.empty(n_lone)
    i, t = 0, 0
    for j in range(n):
        if lone[j]:
            inv_w[t] = 1.0 / we[j]
            t += 1
        else:
            keep[i] = j
            i += 1
    return keep, inv_w


@numba.njit(cache=True, nogil=True, inline="always")
def _copies(ratio, k, n_all, lone_inv_w, max_faults, min_lone, sub):  # pragma: no cover
    """How many modes a reduced mode of k exclusions and determinant ratio ``ratio`` stands for:
    itself and itself with each set of ≥ ``min_lone`` set-aside rows, within ``max_faults``,
    leaving ≥ 4 measurements and solvable (ratio · Π 1/w > SOLVABLE_TOL); ``sub`` scratch."""
    n_lone = len(lone_inv_w)
    if n_lone == 0 or not ratio > 0.0:
        return 1 if min_lone == 0 and ratio > SOLVABLE_TOL else 0
    count = 0
    for size in range(min_lone, min(max_faults - k, n_lone) + 1):
        if n_all - k - size < 4:
            break
        for t in range(size):
            sub[t] = t
        more = True
        while more:
            r = ratio
            for t in range(size):
                r *= lone_inv_w[sub[t]]
            if r > SOLVABLE_TOL:
                count += 1
            more = size > 0 and _next_combination(sub, size, n_lone)
    return count


@numba.njit(cache=True, nogil=True, parallel=True)
def _mhss_kernel(g, w, bias, n_valid, max_faults, b_int, kmd0_tab, kmdi_tab, kfa_tab,
                 out_pl, out_fault, out_count, out_ok, out_excl,
                 out_ratio):  # pragma: no cover (compiled)
    for e in numba.prange(g.shape[0]):
        n_all = n_valid[e]
        out_pl[e, 0], out_pl[e, 1] = np.inf, np.inf
        out_fault[e], out_count[e], out_ok[e], out_ratio[e] = False, 0, False, 0.0
        out_excl[e, 0], out_excl[e, 1], out_excl[e, 2] = -1, -1, -1
        if n_all < 5:
            continue
        # a lone satellite of its constellation: its own clock absorbs it; set aside
        keep, lone_inv_w = _lone_rows(g[e], w[e], n_all)
        n = len(keep)
        ge, we, be = g[e][keep], w[e][keep], bias[e][keep]
        (ok, p0, u, h, wb, y, r_abs, yc, rc_abs, s0, a0, small_rows, small_n, in_small,
         columns) = _epoch_setup(ge, we, be, n, max_faults)
        if not ok:
            continue
        out_ok[e] = True
        # pass 1: every mode's σᵢ², σ_ss², test statistic, bound on Σ|Sᵢ| and det ratio (of
        # the set-aside rows: the modes also excluding some are the same solution)
        n_modes = 0
        for k in range(1, min(max_faults, n) + 1):
            if n_all - k >= 4:
                n_modes += _binom(n, k)
        terms = np.zeros((9, n_modes))
        solvable = np.zeros(n_modes, np.bool_)
        excl = np.full((3, n_modes), -1, np.int64)
        ex = np.full(3, -1, np.int64)
        elim = np.zeros(3, np.int64)
        a = np.zeros((6, 6))
        rhs = np.zeros((6, 2))
        yv = np.zeros(6)
        out = np.empty(9)
        ctx = (we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0)
        ws = (a, rhs, yv)
        inv_w = 1.0 / we[:n]
        h_diag = np.empty(n)
        for j in range(n):
            h_diag[j] = h[j, j]

        mi = 0
        if max_faults >= 1 and n_all - 1 >= 4:  # single exclusions, by the general path
            ex[0], ex[1], ex[2] = 0, -1, -1
            more = True
            while more:
                excl[0, mi], excl[1, mi], excl[2, mi] = ex[0], -1, -1
                n_elim = _dropped_columns(ex, 1, small_rows, small_n, elim)
                if n - 1 >= columns - n_elim and _general_mode(ex, 1, elim, n_elim, ctx, ws,
                                                               out) > 0.0:
                    for r in range(9):
                        terms[r, mi] = out[r]
                mi += 1
                more = _next_combination(ex, 1, n)
        pairs = max_faults >= 2 and n_all - 2 >= 4 and n >= 2
        triples = max_faults >= 3 and n_all - 3 >= 4 and n >= 3
        pair_mi = mi  # pairs in lexicographic order, then the triples
        if pairs:
            mi += _binom(n, 2)
        for a_ in range(n if pairs else 0):
            for b_ in range(a_ + 1, n):
                _pair(a_, b_, n, ctx, ws, inv_w, in_small, small_rows, small_n, columns,
                      pair_mi, terms, excl, ex, elim, out)
                pair_mi += 1
                if triples:
                    mi = _triples(a_, b_, n, ctx, ws, inv_w, h_diag, in_small, small_rows,
                                  small_n, columns, mi, terms, excl, ex, elim, out)
        count = 0
        for i in range(n_modes):
            k = 3 if excl[2, i] >= 0 else (2 if excl[1, i] >= 0 else 1)
            copies = _copies(terms[8, i], k, n_all, lone_inv_w, max_faults, 0, ex)
            solvable[i] = copies > 0
            count += copies
        # the modes of set-aside rows alone: the all-in-view solution, no separation
        alone = _copies(1.0, 0, n_all, lone_inv_w, max_faults, 1, ex)
        count += alone
        out_count[e] = count
        k_md0, k_mdi, k_fa = kmd0_tab[count], kmdi_tab[count], kfa_tab[count]
        best = np.empty(2)
        for q in range(2):
            best[q] = k_md0 * np.sqrt(p0[q, q]) + a0[q] * b_int
            if alone > 0:  # Sᵢ = S0, σ_ss = 0: K_MDi σ0 + Σ|S0| b_int
                best[q] = max(best[q], k_mdi * np.sqrt(p0[q, q]) + a0[q] * b_int)
        # fault test (squared: no root), each mode's PL less Σ|Sᵢ| b_int into terms[:, 0:2],
        # and per axis the mode whose bound is largest, to compute exactly first
        first = np.full(2, -1, np.int64)
        first_val = np.full(2, -np.inf)
        best_num, best_den, best_mode = 0.0, 1.0, -1  # the largest test ratio, as num/den
        k_fa2 = k_fa * k_fa
        fault = False
        for i in range(n_modes):
            if not solvable[i]:
                continue
            for q in range(2):
                quad = terms[2 + q, i]
                if quad > SEPARATION_RTOL * p0[q, q]:  # else no separation: nothing to test
                    stat2 = terms[4 + q, i] * terms[4 + q, i]
                    if stat2 > k_fa2 * quad:
                        fault = True
                    if stat2 * best_den > best_num * quad:
                        best_num, best_den, best_mode = stat2, quad, i
                base = k_mdi * np.sqrt(terms[q, i]) + k_fa * np.sqrt(max(quad, 0.0))
                terms[q, i] = base
                cand = base + b_int * terms[6 + q, i]
                if cand > first_val[q]:
                    first_val[q], first[q] = cand, i
        out_fault[e] = fault
        if best_mode >= 0:
            out_ratio[e] = np.sqrt(best_num / best_den) / k_fa
            for t in range(3):
                out_excl[e, t] = keep[excl[t, best_mode]] if excl[t, best_mode] >= 0 else -1
        # pass 2: Σ|Sᵢ| exactly where the bound could beat the best PL so far
        for sweep in range(3):
            for i in range(n_modes):
                if not solvable[i] or (sweep < 2 and i != first[sweep]):
                    continue
                need = False
                for q in range(2):
                    if ((terms[q, i] + b_int * terms[6 + q, i]) * (1.0 + PRUNE_RTOL)
                            + PRUNE_RTOL > best[q]):
                        need = True
                if not need:
                    continue
                k = 0
                for t in range(3):
                    ex[t] = excl[t, i]
                    if ex[t] >= 0:
                        k += 1
                n_elim = _dropped_columns(ex, k, small_rows, small_n, elim)
                _general_mode(ex, k, elim, n_elim, ctx, ws, out)
                for q in range(2):
                    pl_i = terms[q, i] + b_int * _exact_sabs(ex, k, elim, n_elim, rhs, n, we,
                                                             h, u, s0, q)
                    if pl_i > best[q]:
                        best[q] = pl_i
        out_pl[e, 0], out_pl[e, 1] = best[0], best[1]


@numba.njit(cache=True, nogil=True)
def _binom(n, k):  # pragma: no cover (compiled)
    r = 1
    for i in range(k):
        r = r * (n - i) // (i + 1)
    return r


# --------------------------------------------------------------------------- solve

def _compact(G, sigma, bias, valid):
    """Flatten leading dims and move each epoch's valid measurements to the front; also the
    input index of each compacted slot [E, n]."""
    n, m = G.shape[-2], G.shape[-1]
    g = G.reshape(-1, n, m)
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
    return (np.ascontiguousarray(g), np.ascontiguousarray(w), np.ascontiguousarray(b), n_valid,
            order)


def k_tables(params: IntegrityParams, max_modes: int) -> tuple[np.ndarray, ...]:
    """K_MD0, K_MDi and K_fa for every mode count 0..max_modes (DESIGN.md §3 "integrity")."""
    count = np.arange(max_modes + 1, dtype=float)
    k_md0 = norm.isf(np.minimum(params.p_hmi / (4.0 * (count + 1)), 0.5))
    k_mdi = norm.isf(np.minimum(params.p_hmi / (4.0 * params.p_f * (count + 1)), 0.5))
    k_fa = norm.isf(np.minimum(params.p_fa_hor / (4.0 * np.maximum(count, 1)), 0.5))
    return k_md0, k_mdi, k_fa


def solve(G: np.ndarray, sigma_m: np.ndarray, bias_m: np.ndarray,
          valid: np.ndarray | None = None, params: IntegrityParams = IntegrityParams(),
          system: np.ndarray | None = None) -> MHSSResult:
    """MHSS protection levels and fault prediction for a batch of epochs.

    Parameters
    ----------
    G : float[..., n, 3 + C] geometry rows (E, N, U, C clock columns, 1 ≤ C ≤ 5), see
        :func:`stages.mhss.geometry_rows` and :func:`stages.mhss.clock_columns`.
    sigma_m : float[..., n] measurement σ; bias_m : float[..., n] predicted biases (Δρ).
    valid : bool[..., n] present measurements (default: all; non-finite σ/G count as absent).
    params : :class:`IntegrityParams`; ``method="araim-add"`` runs
        :func:`stages.mhss.araim_add_pl`.
    system : int[n] or int[..., n], optional
        ARAIM only: the constellation of each row (its constellation-wide fault event; −1: a
        row of none, such as LTE); default the row's clock column.
    """
    G = np.asarray(G, dtype=float)
    if not 4 <= G.shape[-1] <= MAX_COLUMNS:
        raise ValueError(f"geometry rows have {G.shape[-1]} columns; expected 3 position "
                         f"columns and 1 to {MAX_COLUMNS - 3} clock columns")
    lead = G.shape[:-2]
    sigma = np.broadcast_to(np.asarray(sigma_m, dtype=float), G.shape[:-1])
    bias = np.broadcast_to(np.asarray(bias_m, dtype=float), G.shape[:-1])
    valid = (np.ones(G.shape[:-1], bool) if valid is None
             else np.broadcast_to(np.asarray(valid, bool), G.shape[:-1]))
    if params.method == "araim-add":
        from stages.mhss.araim import araim_add_pl

        return araim_add_pl(G, sigma, bias, valid, params, system)
    if params.method != "mhss":
        raise ValueError(f"unknown integrity method {params.method!r}")
    g, w, b, n_valid, order = _compact(G, sigma, bias, valid)
    e = len(g)
    tables = k_tables(params, mode_count_bound(g.shape[1], params.max_faults))
    pl = np.zeros((e, 2))
    fault, ok = np.zeros(e, bool), np.zeros(e, bool)
    count = np.zeros(e, np.int64)
    excl = np.full((e, 3), -1, np.int64)
    ratio = np.zeros(e)
    _mhss_kernel(g, w, b, n_valid.astype(np.int64), params.max_faults, params.b_int_m,
                 *tables, pl, fault, count, ok, excl, ratio)
    # compacted slot → input index
    excluded = np.where(excl >= 0, np.take_along_axis(order, np.maximum(excl, 0), 1), -1)
    clamped = params.p_hmi / (4.0 * params.p_f * (count + 1)) > 0.5
    hpl = np.hypot(pl[:, 0], pl[:, 1])
    return MHSSResult(hpl.reshape(lead), pl.reshape(*lead, 2), fault.reshape(lead),
                      count.reshape(lead), ok.reshape(lead), (clamped & ok).reshape(lead),
                      n_valid.reshape(lead), excluded.reshape(*lead, 3), ratio.reshape(lead))
