"""Workspace maps: conditioning of J over a grid of platform positions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.kinematics import (
    condition_number,
    inverse_kinematics,
    reachable,
    screw_jacobian,
)

#: Memory of the capability maps per grid point, bytes: `rrr-drake workspace --resolution
#: 801` peaked at 1.66 GB on the 4-RRR (641,601 points), about 2.6 KB a point.
GRID_POINT_BYTES = 2600
#: Largest grid of ``rrr-drake workspace`` and a sweep's ``[workspace] resolution``, points per
#: axis: 401 x 401 points stay near 0.4 GB; a finer grid resolves no more of the maps' figures.
MAX_RESOLUTION = 401


@dataclass(frozen=True)
class ConditioningMap:
    """cond(J) and the parallel-singularity measure on a grid (NaN where unreachable).

    Attributes:
        xs, ys: grid axes, m.
        phi: platform orientation of the map, rad.
        cond: cond(J), shape (len(ys), len(xs)).
        sigma_min_Jx: smallest singular value of J_x (zero on a parallel singularity).
        det_Jx: det(J_x) for a 3-chain mechanism (its zero level set is the singular curve),
            NaN otherwise.
    """

    xs: np.ndarray
    ys: np.ndarray
    phi: float
    cond: np.ndarray
    sigma_min_Jx: np.ndarray
    det_Jx: np.ndarray


def conditioning_map(
    mech: Mechanism, *, half_width: float = 0.15, resolution: int = 121, phi: float = 0.0
) -> ConditioningMap:
    """cond(J) over a square grid of positions centred on the origin (batched over the grid)."""
    xs = np.linspace(-half_width, half_width, resolution)
    ys = np.linspace(-half_width, half_width, resolution)
    X, Y = np.meshgrid(xs, ys)
    poses = np.stack((X.ravel(), Y.ravel(), np.full(X.size, phi)), -1)
    ok = reachable(mech, poses)
    cond = np.full(X.size, np.nan)
    smin = np.full(X.size, np.nan)
    det = np.full(X.size, np.nan)
    if np.any(ok):
        jac = screw_jacobian(mech, inverse_kinematics(mech, poses[ok], continuous=False))
        with np.errstate(divide="ignore", invalid="ignore"):
            cond[ok] = condition_number(jac.J)
        smin[ok] = np.linalg.svd(jac.J_x, compute_uv=False)[:, -1]
        if mech.n == 3:
            det[ok] = np.linalg.det(jac.J_x)
    shape = X.shape
    return ConditioningMap(
        xs, ys, phi, cond.reshape(shape), smin.reshape(shape), det.reshape(shape)
    )
