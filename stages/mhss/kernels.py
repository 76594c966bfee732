"""The MHSS kernels (Numba, parallel over epochs): per epoch the all-in-view solution and the
hat matrix once, then every fault mode by the Woodbury identity (pairs in closed form, triples
by a 2 × 2 block), the exact Σ|Sᵢ| only where its bound could beat the largest PL so far, and
the copies of a lone satellite set aside (:mod:`stages.mhss.solver`'s docstring has the
equations).

The helpers take the epoch's arrays one by one, never as a tuple: unpacking a tuple of arrays
costs Numba a reference count per array, ~0.1 µs a call, which had been most of the pairs' time
(4,000 multi-GNSS epochs of the 10k procedural city, 2026-12-24)."""

from __future__ import annotations

import numba
import numpy as np

from stages.mhss.linalg import binom, next_combination, solve_small, spd_inverse
from stages.sky import SYSTEMS

SOLVABLE_TOL = 1e-9  # det(Mᵢ)/det(M0) below this: the subset geometry is singular
SEPARATION_RTOL = 1e-9  # σ_ss² below this fraction of σ0²: the mode's solution is the
# all-in-view one (it excludes only rows their own clock absorbs) and tests nothing
PRUNE_RTOL = 1e-12  # a bound within this of the best PL is computed exactly (rounding)
MAX_COLUMNS = 3 + len(SYSTEMS)  # 3 position + a clock column per constellation
# Numba's parallel kernels: OpenMP before TBB (an older system TBB is tried first otherwise and
# only warns that it is too old; the result is the same, the warning is noise)
numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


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
    p0, det0, ok = spd_inverse(m0, m)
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
def _general_mode(ex, k, elim, n_elim, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0,
                  a, rhs, yv, out):  # pragma: no cover (compiled)
    """One mode by the d×d system (any k, dropped clock columns as pseudo-rows): writes
    (σᵢ²_E, σᵢ²_N, σ_ss²_E, σ_ss²_N, Δ_E, Δ_N, bound_E, bound_N, det(Mᵢ)/det(M0)) into
    ``out`` and v_q into ``rhs``, and returns that determinant ratio (≤ 0: singular, ``out``
    left as it was). The epoch's arrays (:func:`_epoch_setup`): w, Δρ, H, U, P0, HWΔρ, UWΔρ,
    WΔρ, Σ|WH|, Σ|WU|, S0, Σ|S0|; ``a``, ``rhs``, ``yv`` (A, right-hand sides, projected bias)
    scratch."""
    d = _mode_system(ex, k, elim, n_elim, we, h, u, p0, a, rhs, yv, y, yc, wb)
    ratio = solve_small(a, rhs, d) * (-1.0 if n_elim % 2 else 1.0)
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
def _pair(a_, b_, n, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0, a, rhs, yv, inv_w,
          in_small, small_rows, small_n, columns, mi, terms, excl, ex, elim,
          out):  # pragma: no cover (compiled)
    """The mode {a_, b_} into ``terms`` / ``excl`` column mi by its 2×2 system in closed form
    (v_q = B⁻¹ u_q); a mode that drops a clock column by :func:`_general_mode` (its arrays)."""
    excl[0, mi], excl[1, mi], excl[2, mi] = a_, b_, -1
    terms[8, mi] = 0.0
    if in_small[a_] or in_small[b_]:
        ex[0], ex[1], ex[2] = a_, b_, -1
        n_elim = _dropped_columns(ex, 2, small_rows, small_n, elim)
        if n_elim > 0:
            if n - 2 >= columns - n_elim and _general_mode(
                    ex, 2, elim, n_elim, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0,
                    a, rhs, yv, out) > 0.0:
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
def _triples(a_, b_, n, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0, a, rhs, yv,
             inv_w, h_diag, in_small, small_rows, small_n, columns, mi, terms, excl, ex, elim,
             out):  # pragma: no cover (compiled)
    """Every mode {a_, b_, c}, c > b_, into ``terms`` [9, M] (row 8: det(Mᵢ)/det(M0), 0 where
    singular) and ``excl`` [3, M] from column mi on: the 3×3 system by its 2×2 block of
    (a_, b_), shared by every c (the Schur complement of c's row), in one branch-free loop over
    c; the modes that drop a clock column are then redone by :func:`_general_mode`. Returns
    the next column."""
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
        ya = y[a_] - haa * wb[a_] - hab * wb[b_]
        yb = y[b_] - hab * wb[a_] - hbb * wb[b_]
        for q in range(2):
            uqa, uqb = u[q, a_], u[q, b_]
            ta, tb = i11 * uqa + i12 * uqb, i12 * uqa + i22 * uqb  # B⁻¹ u_q(a, b)
            base_bound = a0[q] - abs(s0[q, a_]) - abs(s0[q, b_])
            base_stat = s0[q, a_] * be[a_] + s0[q, b_] * be[b_]
            for r in range(n_c):  # branch-free: the compiler vectorises it
                c = b_ + 1 + r
                hac, hbc = h[a_, c], h[b_, c]
                z1 = -(i11 * hac + i12 * hbc)  # B⁻¹ h, h = (−H_ac, −H_bc)
                z2 = -(i12 * hac + i22 * hbc)
                sch = inv_w[c] - h_diag[c] + hac * z1 + hbc * z2  # α − hᵀB⁻¹h
                vc = (u[q, c] + hac * ta + hbc * tb) / sch
                va = ta - z1 * vc
                vb = tb - z2 * vc
                quad = uqa * va + uqb * vb + u[q, c] * vc
                k = mi + r
                terms[q, k] = p0[q, q] + quad
                terms[2 + q, k] = quad
                terms[4 + q, k] = (va * (ya - hac * wb[c]) + vb * (yb - hbc * wb[c])
                                   + vc * (y[c] - hac * wb[a_] - hbc * wb[b_] - h_diag[c] * wb[c])
                                   - base_stat - s0[q, c] * be[c])
                terms[6 + q, k] = (base_bound - abs(s0[q, c]) + abs(va) * r_abs[a_]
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
                if n - 3 >= columns - n_elim and _general_mode(
                        ex, 3, elim, n_elim, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0,
                        a0, a, rhs, yv, out) > 0.0:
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
            more = size > 0 and next_combination(sub, size, n_lone)
    return count


@numba.njit(cache=True, nogil=True, parallel=True)
def mhss_kernel(g, w, bias, n_valid, max_faults, b_int, kmd0_tab, kmdi_tab, kfa_tab,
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
                n_modes += binom(n, k)
        terms = np.zeros((9, n_modes))
        solvable = np.zeros(n_modes, np.bool_)
        excl = np.full((3, n_modes), -1, np.int64)
        ex = np.full(3, -1, np.int64)
        elim = np.zeros(3, np.int64)
        a = np.zeros((6, 6))
        rhs = np.zeros((6, 2))
        yv = np.zeros(6)
        out = np.empty(9)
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
                if n - 1 >= columns - n_elim and _general_mode(
                        ex, 1, elim, n_elim, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0,
                        a0, a, rhs, yv, out) > 0.0:
                    for r in range(9):
                        terms[r, mi] = out[r]
                mi += 1
                more = next_combination(ex, 1, n)
        pairs = max_faults >= 2 and n_all - 2 >= 4 and n >= 2
        triples = max_faults >= 3 and n_all - 3 >= 4 and n >= 3
        pair_mi = mi  # pairs in lexicographic order, then the triples
        if pairs:
            mi += binom(n, 2)
        for a_ in range(n if pairs else 0):
            for b_ in range(a_ + 1, n):
                _pair(a_, b_, n, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0, a0, a, rhs,
                      yv, inv_w, in_small, small_rows, small_n, columns, pair_mi, terms, excl,
                      ex, elim, out)
                pair_mi += 1
                if triples:
                    mi = _triples(a_, b_, n, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs, s0,
                                  a0, a, rhs, yv, inv_w, h_diag, in_small, small_rows,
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
        # each mode's PL less Σ|Sᵢ| b_int into terms[:, 0:2] (branch-free: the roots vectorise;
        # an unsolvable mode's value is never read)
        for q in range(2):
            for i in range(n_modes):
                terms[q, i] = (k_mdi * np.sqrt(terms[q, i])
                               + k_fa * np.sqrt(max(terms[2 + q, i], 0.0)))
        # fault test (squared: no root), and per axis the mode whose bound is largest, to
        # compute exactly first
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
                cand = terms[q, i] + b_int * terms[6 + q, i]
                if cand > first_val[q]:
                    first_val[q], first[q] = cand, i
        out_fault[e] = fault
        if best_mode >= 0:
            out_ratio[e] = np.sqrt(best_num / best_den) / k_fa
            for t in range(3):
                out_excl[e, t] = keep[excl[t, best_mode]] if excl[t, best_mode] >= 0 else -1
        # pass 2: Σ|Sᵢ| exactly where the bound could beat the best PL so far
        for sweep in range(3):  # the two largest bounds first, then every mode
            lo, hi = (max(first[sweep], 0), first[sweep] + 1) if sweep < 2 else (0, n_modes)
            for i in range(lo, hi):
                if not solvable[i]:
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
                _general_mode(ex, k, elim, n_elim, we, be, h, u, p0, y, yc, wb, r_abs, rc_abs,
                              s0, a0, a, rhs, yv, out)
                for q in range(2):
                    pl_i = terms[q, i] + b_int * _exact_sabs(ex, k, elim, n_elim, rhs, n, we,
                                                             h, u, s0, q)
                    if pl_i > best[q]:
                        best[q] = pl_i
        out_pl[e, 0], out_pl[e, 1] = best[0], best[1]
