"""Brute-force MHSS, written from the equations without the fast path's algebra: a plain loop
over subsets with explicit S matrices and numpy.linalg.inv (DESIGN.md §3 "integrity")."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import norm


def mhss_reference(G, sigma, bias, valid, b_int=0.5, p_hmi=0.01, p_f=2e-4, p_fa=9e-8,
                   max_faults=3):
    """(hpl, pl[2], fault, n_modes, available, worst condition number of a mode) of an epoch."""
    idx = [j for j in range(len(sigma)) if valid[j]]
    g, s, b = G[idx], sigma[idx], bias[idx]
    n = len(idx)
    if n < 5:
        return np.inf, np.array([np.inf, np.inf]), False, 0, False, np.inf
    W = np.diag(1.0 / s**2)
    Winv = np.diag(s**2)
    M0 = g.T @ W @ g
    if np.linalg.cond(M0) > 1e12:
        return np.inf, np.array([np.inf, np.inf]), False, 0, False, np.inf
    S0 = np.linalg.inv(M0) @ g.T @ W
    modes = []
    worst = np.linalg.cond(M0)
    for k in range(1, max_faults + 1):
        for E in itertools.combinations(range(n), k):
            if n - k < 4:
                continue
            R = np.eye(n)
            R[list(E), list(E)] = 0.0
            Mi = g.T @ R @ W @ g
            # solvable: the subset normal matrix is not singular relative to M0
            if np.linalg.det(Mi) / np.linalg.det(M0) <= 1e-9:
                continue
            modes.append(np.linalg.inv(Mi) @ g.T @ R @ W)
            worst = max(worst, np.linalg.cond(Mi))
    N = len(modes)
    k_md0 = norm.isf(min(p_hmi / (4 * (N + 1)), 0.5))
    k_mdi = norm.isf(min(p_hmi / (4 * p_f * (N + 1)), 0.5))
    k_fa = norm.isf(min(p_fa / (4 * max(N, 1)), 0.5))
    sig0 = np.sqrt(np.diag(S0 @ Winv @ S0.T))
    pl = k_md0 * sig0[:2] + np.abs(S0[:2]).sum(1) * b_int
    fault = False
    for Si in modes:
        dS = Si - S0
        sig_ss = np.sqrt(np.diag(dS @ Winv @ dS.T))
        D = k_fa * sig_ss[:2]
        sigi = np.sqrt(np.diag(Si @ Winv @ Si.T))
        pli = k_mdi * sigi[:2] + np.abs(Si[:2]).sum(1) * b_int + D
        pl = np.maximum(pl, pli)
        if np.any(np.abs((dS @ b)[:2]) > D):
            fault = True
    return np.hypot(*pl), pl, fault, N, True, worst
