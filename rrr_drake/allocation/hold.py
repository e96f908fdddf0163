"""Hold mode: one sign pattern along the whole move (backlash-safe), by a shortest path."""

from __future__ import annotations

import numpy as np


def hold_path(ok: np.ndarray, cost: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Fewest pattern switches, then least total sum_k w_k cost_k, over samples x patterns.

    A dynamic programme over the samples: for every pattern the best (switches, total) of a
    path ending in it, lexicographically. Samples where no pattern is feasible are skipped (a
    change across them counts as a switch).

    Args:
        ok: (N, P) feasible sub-problems; cost: (N, P) their costs; w: (N,) sample weights
            (trapezoid weights in t for the allocation).

    Returns:
        (N,) the pattern index per sample, -1 where none is feasible.
    """
    N, P = ok.shape
    rows = np.flatnonzero(ok.any(axis=1))
    path = np.full(N, -1)
    if rows.size == 0:
        return path
    big = N + 1
    wc = np.where(ok, cost * w[:, None], np.inf)
    sw = np.where(ok[rows[0]], 0, big)
    tot = wc[rows[0]].copy()
    back = np.zeros((rows.size, P), dtype=int)
    stay = 1 - np.eye(P, dtype=int)
    for j in range(1, rows.size):
        k = rows[j]
        cand_sw = sw[:, None] + stay  # (from, to)
        best = cand_sw.min(axis=0)
        cand_tot = np.where(cand_sw == best, tot[:, None], np.inf)
        arg = np.argmin(cand_tot, axis=0)
        back[j] = arg
        sw = np.where(ok[k], best, big)
        tot = np.where(ok[k], cand_tot[arg, np.arange(P)] + wc[k], np.inf)
    end_sw = sw.min()
    p = int(np.argmin(np.where(sw == end_sw, tot, np.inf)))
    for j in range(rows.size - 1, -1, -1):
        path[rows[j]] = p
        p = int(back[j, p])
    return path
