"""Vogler's multiple knife-edge attenuation: exact within the scalar paraxial (Fresnel)
approximation, for any number of edges.

L. E. Vogler, "An attenuation function for multiple knife-edge diffraction", Radio Science
17(6), 1541–1546, 1982: for N edges with spacings r_1 … r_{N+1} (terminal → edge 1 → … → edge
N → terminal) and diffraction angles θ_m (positive where the path bends over the edge, i.e. the
edge obstructs), the field relative to free space is

    A = C_N e^{σ_N} π^{−N/2} ∫_{β_1}^∞ … ∫_{β_N}^∞ exp(2f − Σ x_m²) dx_1 … dx_N,   (Vogler eq. 5)
    f = Σ_{m=1}^{N−1} α_m (x_m − β_m)(x_{m+1} − β_{m+1}),
    α_m = √(r_m r_{m+2} / ((r_m + r_{m+1})(r_{m+1} + r_{m+2}))),
    β_m = θ_m √(i k r_m r_{m+1} / (2 (r_m + r_{m+1}))),   σ_N = Σ β_m²,
    C_1 = 1,  C_N = √(r_2 ⋯ r_N (r_1 + ⋯ + r_{N+1}) / ((r_1 + r_2) ⋯ (r_N + r_{N+1}))).

Expanding e^{2f} in powers of its N − 1 terms turns the integral into a sum over k_1 … k_{N−1} ≥
0 of Π_m (2α_m)^{k_m}/k_m! · Π_j J(k_{j−1} + k_j, β_j) (k_0 = k_N = 0), with
J(n, β) = ∫_β^∞ (x − β)^n e^{−x²} dx = (√π/2) n! iⁿerfc(β), the repeated error-function
integrals Vogler's series uses. The sum is a chain: it is evaluated as N − 1 products of
(K + 1) × (K + 1) matrices with a vector, O(N K²), where Vogler's nested loops are
O(K^{N−1}), string by string in a compiled loop (the matrices never stored), for a batch of
strings with N edges at once. The factorial growth is taken out of the matrices: with
J(n) = Ĵ(n) Γ((n+1)/2) and Γ((k'+k+1)/2) = T(k', k) √(Γ(k'+½) Γ(k+½)) (T ≤ 1, log-convexity of
Γ, fixed), each step multiplies by the Hankel matrix Ĵ(k' + k) T(k', k) and a diagonal, and
each string keeps a running scale. Its terms fall
as α^k; K grows until the last ones are below :data:`SERIES_TOL`.

J(n, β) follows from J(n + 1) = (n/2) J(n − 1) − β J(n) (integration by parts; J(0) =
(√π/2) erfc β), run downward from far above the largest n needed (Miller's algorithm: upward it
is unstable where Re β > 0, the shadow) and normalised to J(0), upward for a lit edge, or near
β = 0 from its power series (:func:`log_repeated_integrals`), all vectorised over the batch.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
from scipy.special import erfcx, gammaln

SERIES_TOL = 1e-6  # one index's tail α^K below this share of its sum: converged (≪ 0.01 dB)
MAX_TERMS = 400  # most terms per index (α = 0.966, edges 24 m apart between 700 m spans: 400)
BATCH_ENTRIES = 4e6  # strings × (K + 1)² per chain batch: bounds its J tables [P, N, 2K + 1]
TERMS_PER_EDGE = 8  # and the chain's weight moves up this many orders per edge
LIT_BETA_MAX = 0.5  # a lit edge (θ < 0) beyond this |β|: the series' terms cancel (measured: a
# row of screens lit at g_p = 0.4, |β| = 0.71, gives |A| ≫ 1)
MILLER_MARGIN = 80  # the downward recursion starts this far above twice the largest n needed
# two edges this close (α ≥ 0.998: 1 m apart between 500 m spans, 0.2 m between 100 m) are
# one: the series, 400 terms, errs there by 0.14–1.4 dB and by 3–6 dB at α = 0.9996, while
# merging them errs by at most 0.6 dB against the direct quadrature (measured, 2026-12-24, in
# bench/rooftop.py's close-edges sweep)
ALPHA_MERGE = 0.998
SMALL_BETA = 0.45  # below, J by its power series in β (Miller converges slowly near β = 0)
SERIES_TERMS = 200


def edge_geometry(d_m: np.ndarray, z_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spacings r [..., N + 1] and diffraction angles θ [..., N] (rad; > 0: the edge obstructs)
    of profiles: distances ``d_m`` [..., N + 2] along the path and heights ``z_m``, the
    terminals first and last (paraxial: r the horizontal spacings, θ the change of slope)."""
    d, z = np.asarray(d_m, float), np.asarray(z_m, float)
    r = np.diff(d, axis=-1)
    slope = np.diff(z, axis=-1) / r
    return r, np.arctan(slope[..., :-1]) - np.arctan(slope[..., 1:])


def log_repeated_integrals(beta, n_max: int) -> np.ndarray:
    """log J(n, β), J(n, β) = ∫_β^∞ (x − β)^n e^{−x²} dx, for n = 0 … n_max: complex logs
    [..., n_max + 1] for β [...].

    Near β = 0 (|β| < :data:`SMALL_BETA`) by the power series
    J(n, β) = e^{−β²} Σ_j (−2β)^j / j! · Γ((n + j + 1)/2) / 2 (expanding e^{−2βt}); beyond, for
    an obstructing edge (Re β > 0) by Miller's downward recursion from 2 n_max +
    :data:`MILLER_MARGIN` + 4|β|², for a lit one by the (then stable) upward recursion. Series
    and Miller are within 1e-3 of a direct quadrature up to n = 300 and 1e-8 up to n = 60
    (measured, 2026-12-24).
    """
    beta = np.asarray(beta, complex)
    flat = beta.reshape(-1)
    out = np.empty((len(flat), n_max + 1), complex)
    small = np.abs(flat) < SMALL_BETA
    lit = ~small & (flat.real < 0)
    rest = ~small & ~lit
    if small.any():
        out[small] = _by_series(flat[small], n_max)
    if lit.any():
        out[lit] = _upward(flat[lit], n_max)
    if rest.any():
        out[rest] = _miller(flat[rest], n_max)
    return out.reshape(*beta.shape, n_max + 1)


def _log_j0(beta: np.ndarray) -> np.ndarray:
    return np.log(np.sqrt(np.pi) / 2 * erfcx(beta)) - beta * beta  # erfc = erfcx e^{−β²}


def _by_series(beta: np.ndarray, n_max: int) -> np.ndarray:
    """The power series in β: Σ_j x^j e^{b(j, n)}, x = −2β, as one matrix product."""
    weights, top = _series_weights(n_max)
    powers = (-2 * beta[:, None]) ** np.arange(SERIES_TERMS)[None, :]
    return np.log(powers @ weights) + top - (beta * beta)[:, None]


@functools.lru_cache(maxsize=64)
def _series_weights(n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """e^{b(j, n) − top(n)} [SERIES_TERMS, n_max + 1] and top(n) of :func:`_by_series`,
    b(j, n) = ln Γ((n + j + 1)/2) − ln 2 − ln j!."""
    j = np.arange(SERIES_TERMS)[:, None]
    base = gammaln((np.arange(n_max + 1)[None, :] + j + 1) / 2) - np.log(2.0) - gammaln(j + 1)
    top = base.max(axis=0)
    return _read_only(np.exp(base - top), top)


def _miller(beta: np.ndarray, n_max: int) -> np.ndarray:
    """Miller's downward recursion, each β from its own start, normalised to J(0)."""
    start = 2 * n_max + MILLER_MARGIN + (4 * np.abs(beta) ** 2).astype(np.int64)
    out = _miller_kernel(np.ascontiguousarray(beta), n_max, start)
    return out + (_log_j0(beta) - out[:, 0])[:, None]


@numba.njit(cache=True, nogil=True)
def _miller_kernel(beta, n_max, start):  # pragma: no cover (compiled)
    """log J(n) up to a common constant per β, n = 0 … n_max: J(n − 1) = 2 (J(n + 1) + β J(n))
    / n downward from J(start + 1) = 0, J(start) = 1, rescaled to stay in range."""
    out = np.empty((len(beta), n_max + 1), np.complex128)
    for i in range(len(beta)):
        upper, value, log_scale = 0j, 1.0 + 0j, 0.0
        b = beta[i]
        for n in range(start[i], 0, -1):
            upper, value = value, 2.0 * (upper + b * value) / n
            size = abs(value)
            if size > 1e200 or size < 1e-200:
                upper /= size
                value /= size
                log_scale += np.log(size)
            if n - 1 <= n_max:
                out[i, n - 1] = np.log(value) + log_scale
    return out


def _upward(beta: np.ndarray, n_max: int) -> np.ndarray:
    """log J(n, β) from J(0) and J(1) = e^{−β²}/2 − β J(0) upward (Re β < 0)."""
    log_j0 = _log_j0(beta)
    return _upward_kernel(np.ascontiguousarray(beta), n_max, log_j0, np.exp(log_j0))


@numba.njit(cache=True, nogil=True)
def _upward_kernel(beta, n_max, log_j0, j0):  # pragma: no cover (compiled)
    """:func:`_upward` β by β: J(n + 1) = (n/2) J(n − 1) − β J(n), rescaled every step."""
    out = np.empty((len(beta), n_max + 1), np.complex128)
    for i in range(len(beta)):
        b = beta[i]
        lower, value = j0[i], 0.5 * np.exp(-b * b) - b * j0[i]  # J(0), J(1)
        log_scale = 0.0
        out[i, 0] = log_j0[i]
        for n in range(1, n_max + 1):
            out[i, n] = np.log(value) + log_scale
            lower, value = value, 0.5 * n * lower - b * value  # J(n), J(n + 1)
            size = abs(value)
            lower, value, log_scale = lower / size, value / size, log_scale + np.log(size)
    return out


def vogler_attenuation(r_m: np.ndarray, theta_rad: np.ndarray, wavelength_m: float):
    """The field A relative to free space behind N knife edges (Vogler 1982, module docstring),
    for one string or a batch of strings with the same N.

    Parameters
    ----------
    r_m : ndarray [..., N + 1]
        Spacings terminal → edge 1 → … → edge N → terminal, m.
    theta_rad : ndarray [..., N]
        Diffraction angle at each edge (> 0: it obstructs; < 0: it is lit, where the series
        cancels: |β| ≤ :data:`LIT_BETA_MAX` only), rad.
    wavelength_m : float
        λ, m.

    Returns
    -------
    complex or ndarray of complex [...]
        A; the diffraction loss is −20 log10 |A| dB.
    """
    r, theta = np.asarray(r_m, float), np.asarray(theta_rad, float)
    shape = theta.shape[:-1]
    r, theta = r.reshape(-1, r.shape[-1]), theta.reshape(-1, theta.shape[-1])
    n = theta.shape[1]
    beta = _beta(r, theta, wavelength_m)
    if n > 1 and ((theta < 0) & (np.abs(beta) > LIT_BETA_MAX)).any():
        raise ValueError(f"vogler_attenuation: a lit edge with |β| > {LIT_BETA_MAX} (the "
                         f"series cancels there)")
    log_c = 0.0 if n == 1 else 0.5 * (np.log(r[:, 1:-1]).sum(1) + np.log(r.sum(1))
                                      - np.log(r[:, :-1] + r[:, 1:]).sum(1))
    log_pre = log_c + (beta ** 2).sum(1) - n / 2 * np.log(np.pi)
    if n == 1:
        a = np.exp(log_pre + log_repeated_integrals(beta[:, 0], 0)[:, 0])
    else:
        alpha = np.sqrt(r[:, :-2] * r[:, 2:] / ((r[:, :-2] + r[:, 1:-1]) * (r[:, 1:-1] + r[:, 2:])))
        terms = _terms_needed(alpha)
        log_sum = np.empty(len(beta), complex)
        for k in np.unique(terms):  # strings of one order bound together, in bounded batches
            rows = np.flatnonzero(terms == k)
            step = max(1, int(BATCH_ENTRIES // (k + 1) ** 2))
            for lo in range(0, len(rows), step):
                sel = rows[lo:lo + step]
                log_sum[sel] = _log_chain(beta[sel], alpha[sel], int(k))
        a = np.exp(log_pre + log_sum)
    return complex(a[0]) if shape == () else a.reshape(shape)


def _log_chain(beta: np.ndarray, alpha: np.ndarray, terms: int) -> np.ndarray:
    """log Σ_k Π (2α_m)^{k_m}/k_m! Π J(k_{j−1} + k_j, β_j) [P] (module docstring) for β [P, N],
    α [P, N − 1], ``terms`` + 1 orders per index."""
    kk = np.arange(terms + 1)
    log_j = log_repeated_integrals(beta, 2 * terms)  # [P, N, 2K + 1]
    log_gamma_j, half, log_factorial, t = _chain_constants(terms)
    j_hat = np.exp(log_j - log_gamma_j)  # |Ĵ| ≤ 1/2 for Re β ≥ 0
    log_a = kk[None, :] * np.log(2 * alpha[..., None]) - log_factorial  # [P, N − 1, K + 1]
    # u(k) = v(k) Γ(k + ½)^{1/2}: v_1(k) = J_1(k) a_1(k); then u ← (u · Ĵ_m(k' + k) T) · diag
    u = j_hat[:, 0, :terms + 1] * np.exp(log_gamma_j[:terms + 1] + log_a[:, 0] + half)
    diag = np.exp(2 * half + log_a[:, 1:])  # [P, N − 2, K + 1]
    closing = np.exp(log_gamma_j[:terms + 1] - half)
    return _chain_kernel(np.ascontiguousarray(u), np.ascontiguousarray(j_hat), t, diag, closing)


@functools.lru_cache(maxsize=64)
def _chain_constants(terms: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ln Γ((n + 1)/2) [2K + 1], ½ ln Γ(k + ½) [K + 1], ln k! [K + 1] and T(k′, k) [K + 1,
    K + 1] of :func:`_log_chain` for K = ``terms``."""
    kk = np.arange(terms + 1)
    half = 0.5 * gammaln(kk + 0.5)
    t = np.exp(gammaln((kk[:, None] + kk[None, :] + 1) / 2) - half[:, None] - half[None, :])
    return _read_only(gammaln((np.arange(2 * terms + 1) + 1) / 2), half, gammaln(kk + 1), t)


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The cached tables, locked: every caller shares them."""
    for a in arrays:
        a.flags.writeable = False
    return arrays


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _chain_kernel(u0, j_hat, t, diag, closing):  # pragma: no cover (compiled)
    """The chain of :func:`_log_chain`, string by string: u ← (Σ_i u_i Ĵ_m(i + j) T(i, j))
    diag_m(j) for the middle edges m, rescaled to its largest entry, closed by Σ_j u_j
    Ĵ_N(j) closing(j); log of the sum [P].

    The products in real and imaginary parts, summed in whatever order vectorises
    (``fastmath`` reassociation and fused multiply–adds): 4.4 × faster, within 3e-14 of the
    ordered complex sums in log on the 10k procedural city's strings (2026-12-25)."""
    n_str, size = u0.shape
    n_mid = j_hat.shape[1] - 2
    out = np.empty(n_str, np.complex128)
    u_re, u_im = np.empty(size), np.empty(size)
    next_re, next_im = np.empty(size), np.empty(size)
    j_re, j_im = np.empty(j_hat.shape[2]), np.empty(j_hat.shape[2])
    for p in range(n_str):
        for i in range(size):
            u_re[i], u_im[i] = u0[p, i].real, u0[p, i].imag
        log_scale = 0.0
        for m in range(n_mid):
            for i in range(j_hat.shape[2]):
                j_re[i], j_im[i] = j_hat[p, m + 1, i].real, j_hat[p, m + 1, i].imag
            top = 0.0
            for j in range(size):
                acc_re = acc_im = 0.0
                for i in range(size):  # T symmetric: row j contiguous
                    acc_re += (u_re[i] * j_re[i + j] - u_im[i] * j_im[i + j]) * t[j, i]
                    acc_im += (u_re[i] * j_im[i + j] + u_im[i] * j_re[i + j]) * t[j, i]
                acc = complex(acc_re, acc_im) * diag[p, m, j]
                next_re[j], next_im[j] = acc.real, acc.imag
                top = max(top, abs(acc))
            for j in range(size):
                u_re[j], u_im[j] = next_re[j] / top, next_im[j] / top
            log_scale += np.log(top)
        last = 0j
        for j in range(size):
            last += complex(u_re[j], u_im[j]) * j_hat[p, -1, j] * closing[j]
        out[p] = np.log(last) + log_scale
    return out


def _terms_needed(alpha: np.ndarray) -> np.ndarray:
    """Terms per index of each string [P] for α [P, N − 1]: its index's tail, α_max^K <
    :data:`SERIES_TOL`, plus :data:`TERMS_PER_EDGE` per further edge (the chain's weight moves
    up order by order edge after edge), rounded up to a multiple of 16 (strings share batches),
    at most :data:`MAX_TERMS`."""
    a = np.clip(alpha.max(axis=-1), 1e-12, 1 - 1e-12)
    tail = np.maximum(20, np.ceil(np.log(SERIES_TOL) / np.log(a)) + 10)
    k = tail + TERMS_PER_EDGE * (alpha.shape[-1] - 1)
    return np.minimum(MAX_TERMS, 16 * np.ceil(k / 16)).astype(np.int64)


def merged_profile(d_m: np.ndarray, z_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A profile [N + 2] with every pair of edges closer than the series resolves (α >
    :data:`ALPHA_MERGE`) replaced by one edge where the leg into the first and the leg out of
    the second meet (the higher edge alone where they do not meet between them); repeated until
    no such pair is left. Two edges that close act as one: the merged loss is within 0.6 dB of
    the integral by direct quadrature where the series is off by up to 6 dB (module docstring of
    :data:`ALPHA_MERGE`)."""
    d, z = list(np.asarray(d_m, float)), list(np.asarray(z_m, float))
    while len(d) > 3:
        r = np.diff(d)
        alpha = np.sqrt(r[:-2] * r[2:] / ((r[:-2] + r[1:-1]) * (r[1:-1] + r[2:])))
        m = int(np.argmax(alpha))
        if alpha[m] <= ALPHA_MERGE:
            break
        i = m + 1  # the pair is profile points i, i + 1
        s_in = (z[i] - z[i - 1]) / (d[i] - d[i - 1])
        s_out = (z[i + 2] - z[i + 1]) / (d[i + 2] - d[i + 1])
        meet = None
        if abs(s_in - s_out) > 1e-12:
            x = (z[i + 1] - z[i] - s_out * (d[i + 1] - d[i])) / (s_in - s_out)
            if 0.0 <= x <= d[i + 1] - d[i]:
                meet = (d[i] + x, z[i] + s_in * x)
        if meet is None:
            meet = (d[i], z[i]) if z[i] >= z[i + 1] else (d[i + 1], z[i + 1])
        d[i:i + 2], z[i:i + 2] = [meet[0]], [meet[1]]
    return np.array(d), np.array(z)


def _beta(r: np.ndarray, theta: np.ndarray, wavelength_m: float) -> np.ndarray:
    """Vogler's β_m = θ_m √(jk r_m r_{m+1} / (2 (r_m + r_{m+1}))) [P, N] of spacings r [P, N + 1]
    and angles θ [P, N] (module docstring)."""
    k = 2 * np.pi / wavelength_m
    return theta * np.sqrt(1j * k * r[:, :-1] * r[:, 1:] / (2 * (r[:, :-1] + r[:, 1:])))


def _lit_beyond_reach(d: np.ndarray, z: np.ndarray, wavelength_m: float) -> np.ndarray:
    """|β| of each edge of profiles [P, N + 2] that is lit (θ < 0) beyond the series' reach
    (|β| > :data:`LIT_BETA_MAX`: what :func:`vogler_attenuation` refuses), 0 for every other
    edge: [P, N]."""
    r, theta = edge_geometry(d, z)
    beta = np.abs(_beta(r, theta, wavelength_m))
    return np.where((theta < 0) & (beta > LIT_BETA_MAX), beta, 0.0)


def within_series_reach(d_m: np.ndarray, z_m: np.ndarray, wavelength_m: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """A profile [N + 2] (merged first, :func:`merged_profile`) less, one at a time and the
    largest |β| first, the lit edges the series cannot take (θ < 0, |β| >
    :data:`LIT_BETA_MAX`): a lit edge that far below its neighbours' line costs at most the
    Fresnel ripple of a clearance ν < −0.4 (under 3 dB as a single edge), which is then not
    counted."""
    d, z = merged_profile(d_m, z_m)
    while len(d) > 3:
        beyond = _lit_beyond_reach(d[None], z[None], wavelength_m)[0]
        if not beyond.any():
            break
        i = int(np.argmax(beyond)) + 1
        d, z = np.delete(d, i), np.delete(z, i)
    return d, z


def vogler_loss_db(d_m: np.ndarray, z_m: np.ndarray, wavelength_m: float):
    """Multiple knife-edge diffraction loss (dB; below 0 where the edges focus) of profiles'
    edges (:func:`edge_geometry`, :func:`vogler_attenuation`): a float for one profile
    [N + 2], an array [P] for a batch [P, N + 2]. Profiles with edges closer than the series
    resolves, or lit beyond its reach (after a merge, or as given), are first made fit for it
    (:func:`within_series_reach`)."""
    d, z = np.asarray(d_m, float), np.asarray(z_m, float)
    if d.ndim == 1:
        return float(vogler_loss_db(d[None], z[None], wavelength_m)[0])
    loss = np.empty(len(d))
    r = np.diff(d, axis=1)
    close = np.zeros(len(d), bool)
    if d.shape[1] > 3:
        alpha = np.sqrt(r[:, :-2] * r[:, 2:] / ((r[:, :-2] + r[:, 1:-1]) * (r[:, 1:-1] + r[:, 2:])))
        close = (alpha > ALPHA_MERGE).any(axis=1)
        close |= _lit_beyond_reach(d, z, wavelength_m).any(axis=1)
    if (~close).any():
        rr, theta = edge_geometry(d[~close], z[~close])
        loss[~close] = -20 * np.log10(np.abs(vogler_attenuation(rr, theta, wavelength_m)))
    for row in np.flatnonzero(close):  # rare: thin or touching structures, far-lit edges
        rr, theta = edge_geometry(*within_series_reach(d[row], z[row], wavelength_m))
        loss[row] = -20 * np.log10(abs(vogler_attenuation(rr, theta, wavelength_m)))
    return loss
