"""The preload's half-spaces of the reachable wrenches: mu_j >= mu_min projected to wrench space.

Every torque of the balance is ``tau = P b + Nb mu`` with ``P = J (J^T J)^-1``, mu = Nb^+ tau
in R^q (q = n - 3) and Nb the allocation's null basis (:func:`rrr_drake.allocation.null_basis`,
measured against its reference chains; for n = 4 the unit null direction B). The preload asks
every ``mu_j >= mu_min``. Each motor k bounds ``sigma tau_k <= h_k`` (sigma = +-1, h_k the
output limit l_k or, with a motor limit, ``N_k L_k - sigma N_k r_k``, N_k the gear ratio), a
row whose part in mu is ``sigma n_k`` (n_k the k-th row of Nb); the preload rows are
``-mu_j <= -mu_min``, part ``-e_j``.
The wrenches (and rotor terms r) for which some mu meets all rows are the projection of that
polytope in (b, r, mu) onto (b, r): by Fourier-Motzkin (Chernikov), it is cut out by the
combinations ``lambda >= 0`` of rows whose mu parts cancel, and the extreme ones suffice. An
extreme combination uses rows whose mu parts are minimally dependent (a circuit: a one-
dimensional null space), at most one level of each motor and never both signs of one (those
give the zonotope's own rows). So for every set K of motors and set Q of preload rows, with
``z`` the null vector of the columns (n_k for k in K, e_j for j in Q), oriented so that
``z_j <= 0`` on Q (the preload rows' multipliers ``-z_j`` must be >= 0; a circuit whose z_j
have both signs gives nothing), the combination is

.. math:: \\sum_{k \\in K} z_k P_k b + \\sum_{k \\in S} z_k N_k r_k
          \\le \\sum_{k \\in K \\setminus S} |z_k| l_k + \\sum_{k \\in S} |z_k| N_k L_k
          + \\mu_{min} \\sum_{j \\in Q} z_j

for every set S of the motors in K whose motor limit is taken. With Q empty these are the
zonotope's facets (normal to pairs of generators), which
:func:`~rrr_drake.studies.capability.limit_halfspaces` already holds; here Q is not empty and
|K| + |Q| <= n - 2 (q + 1 columns in R^q always have a null vector; fewer have one only where
Nb is structured: the basis column of a chain outside the reference is zero on the other such
chains, so that chain's motor and its preload row alone form a circuit). For n = 4 (q = 1) the
circuits are the pairs {motor k, the preload row}, z = sign(B_k) (1, -|B_k|):
``sign(B_k) P_k b <= l_k - mu_min |B_k|``.

Which sets can be circuits follows from Nb's zeros alone (:func:`_structural_circuits`); the
rank of each such set is then decided per pose from its singular values against
:data:`CIRCUIT_TOL`, and a set that is no circuit at a pose, or whose z_j have both signs there,
gives ``h = inf`` there (a set that gives nothing at every pose of the batch gives no row).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import combinations

import numpy as np

from rrr_drake.allocation import null_basis, null_direction, reference_chains

#: A singular value of a column set (unit columns: Nb's columns are unit and its rows at most 1)
#: below this counts as zero. Measured over the 21 x 21 maps of asym5, asym6 and a geared
#: asymmetric 5-chain: the zero singular value of the structural circuits is at most 1.5e-16
#: (Nb's zeros are exact), the nonzero ones they need at least 3.3e-3, so the decision is far
#: from both.
CIRCUIT_TOL = 1.0e-9

#: A preload multiplier -z_j of a unit null vector z counts as >= 0 above -this (rounding of
#: an exact zero), and is then taken as 0.
SIGN_TOL = 1.0e-12


def preload_basis(J: np.ndarray, reference: tuple[int, int, int] | None = None) -> np.ndarray:
    """The null basis N (N, n, n - 3) the allocation measures mu in: for n = 4 its unit null
    direction B (whatever the reference, valid wherever J has full rank), for n > 4
    ``null_basis(J, reference)`` (``reference_chains(J)`` when None)."""
    if J.shape[1] == 4:
        return null_direction(J)[:, :, None]
    return null_basis(J, reference_chains(J) if reference is None else reference)


def column_sets(n: int) -> Iterator[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every (motors K, preload rows Q) with K, Q not empty and |K| + |Q| <= n - 2."""
    q = n - 3
    for size in range(2, n - 1):
        for nq in range(1, min(q, size - 1) + 1):
            for Q in combinations(range(q), nq):
                for K in combinations(range(n), size - nq):
                    yield K, Q


def preload_row_count(n: int, motor: np.ndarray) -> int:
    """The most rows :func:`preload_rows` gives for n chains (motor: which have a motor limit)."""
    if n < 4:
        return 0
    return sum(2 ** int(np.sum(motor[list(K)])) for K, _ in column_sets(n))


def _columns(Nb: np.ndarray, Ks: np.ndarray, Qs: np.ndarray) -> np.ndarray:
    """The mu parts of column sets (G of them, motors Ks (G, nk), preload rows Qs (G, nq)):
    (N, G, q, nk + nq), the motors' rows of N, then unit vectors."""
    N_poses, _, q = Nb.shape
    G, nq = Qs.shape
    e = np.broadcast_to(np.eye(q)[Qs].transpose(0, 2, 1), (N_poses, G, q, nq))
    return np.concatenate((Nb[:, Ks, :].transpose(0, 1, 3, 2), e), axis=3)


def _structural_circuits(Nb: np.ndarray) -> dict:
    """The column sets that are circuits for N's pattern of zeros, by shape (nk, nq):
    ``{(nk, nq): (Ks (G, nk), Qs (G, nq))}``.

    A set is kept where a random basis with the zeros of N (over the batch) has a one-
    dimensional null space whose vector uses every column: with probability one exactly the
    sets that are circuits at every pose but a set of measure zero. The per-pose test of
    :func:`preload_rows` then runs on these alone (17 of 35 sets for n = 5, 54 of 192 for
    n = 6, 393 of 3818 for n = 8).
    """
    n, q = Nb.shape[1:]
    pattern = np.any(Nb != 0, axis=0)  # (n, q)
    rng = np.random.default_rng(0)
    generic = pattern * rng.uniform(0.5, 1.5, (n, q)) * rng.choice((-1.0, 1.0), (n, q))
    groups: dict[tuple[int, int], list] = {}
    for K, Q in column_sets(n):
        groups.setdefault((len(K), len(Q)), []).append((K, Q))
    out = {}
    for (nk, nq), sets in groups.items():
        Ks = np.array([K for K, _ in sets])
        Qs = np.array([Q for _, Q in sets])
        _, sv, Vh = np.linalg.svd(_columns(generic[None], Ks, Qs)[0], full_matrices=True)
        rank = (sv > CIRCUIT_TOL).sum(axis=1)
        full = np.all(np.abs(Vh[:, -1, :]) > CIRCUIT_TOL, axis=1)
        keep = (rank == nk + nq - 1) & full
        if keep.any():
            out[(nk, nq)] = (Ks[keep], Qs[keep])
    return out


def preload_rows(
    J: np.ndarray,
    lim: np.ndarray,
    ratio: np.ndarray,
    NL: np.ndarray,
    motor: np.ndarray,
    mu_min: float,
    *,
    reference: tuple[int, int, int] | None = None,
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]]:
    """The preload's rows in groups ``(c (N, G, 3), d (N, G, n), h (N, G), binds (G,))``:
    ``c^T b + d^T r <= h``. Batched over the poses and over the column sets of one size.

    Args:
        J: (N, n, 3), n >= 4.
        lim, ratio, NL, motor: output limits l, gear ratios N, N L and which motors have a
            motor limit, (n,) each.
        mu_min: every mu_j >= mu_min, N m.
        reference: the null basis' reference chains (0-based); None:
            :func:`rrr_drake.allocation.reference_chains` of ``J``.

    Raises:
        AllocationError: J has fewer than 4 chains or is rank deficient, or (n > 4) the
            reference chains are singular at a pose.
    """
    N_poses, n = J.shape[:2]
    Nb = preload_basis(J, reference)  # (N, n, n - 3)
    P = np.einsum("nik,nkl->nil", J, np.linalg.inv(np.einsum("nik,nil->nkl", J, J)))
    for (nk, nq), (Ks, Qs) in _structural_circuits(Nb).items():
        s = nk + nq
        V = _columns(Nb, Ks, Qs)
        _, sv, Vh = np.linalg.svd(V, full_matrices=True)
        rank = (sv > CIRCUIT_TOL).sum(axis=2)
        z = Vh[..., -1, :]  # (N, G, s): the null vector where the rank is s - 1
        z = np.where((z[..., nk:].sum(axis=2) > 0)[..., None], -z, z)  # preload parts <= 0
        zq = z[..., nk:]
        ok = (rank == s - 1) & np.all(zq <= SIGN_TOL, axis=2) & np.any(zq < -SIGN_TOL, axis=2)
        keep = np.flatnonzero(ok.any(axis=0))
        if not keep.size:
            continue
        Ks, ok, zq = Ks[keep], ok[:, keep], zq[:, keep]
        zk = np.where(ok[..., None], z[:, keep, :nk], 0.0)  # (N, G', nk)
        cut = float(mu_min) * np.minimum(zq, 0.0).sum(axis=2)  # mu_min sum_j z_j <= 0
        c = np.einsum("ngk,ngkl->ngl", zk, P[:, Ks, :])
        with np.errstate(invalid="ignore"):  # inf * 0: no limit on a motor z does not use
            out_terms = np.where(zk == 0, 0.0, np.abs(zk) * lim[Ks])
            mot_terms = np.where(zk == 0, 0.0, np.abs(zk) * NL[Ks])
        has_motor = motor[Ks]  # (G', nk)
        for mask in range(2**nk):
            use = np.array([(mask >> (nk - 1 - i)) & 1 for i in range(nk)], dtype=bool)
            g = np.flatnonzero(np.all(has_motor[:, use], axis=1))  # sets that can take it
            if not g.size:
                continue
            hh = np.where(use, mot_terms[:, g], out_terms[:, g]).sum(axis=2) + cut[:, g]
            d = np.zeros((N_poses, g.size, n))
            for i in np.flatnonzero(use):
                d[:, np.arange(g.size), Ks[g, i]] = zk[:, g, i] * ratio[Ks[g, i]]
            bind = "output" if not use.any() else "motor" if use.all() else "output+motor"
            yield c[:, g], d, np.where(ok[:, g], hh, np.inf), (bind,) * g.size
