"""The geometric path of a trajectory: the pose x(s) against an arc parameter s, on a grid.

Only the path of the trajectory is kept (its timing is what retiming replaces). The arc
parameter is the length of the pose curve with a rotation counted at :data:`ROTATION_LENGTH`
per radian,

.. math:: ds = \\sqrt{dx^2 + dy^2 + (\\rho\\, d\\phi)^2},

computed as the chord length through the trajectory's samples; x(s) is the cubic spline through
them (not-a-knot; a straight line is reproduced exactly). The time-optimal motion does not
depend on the parameter chosen (a re-parameterisation only rescales s' and s''); a parameter of
nearly unit speed keeps the stage problems well scaled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rrr_drake.description.trajectory import Trajectory
from rrr_drake.errors import TrajectoryError

#: rho, m per rad: a rotation of the platform counts as the arc of a point this far from O'
#: (the platform radius of the presets, 50 mm). Any positive value gives the same optimum.
ROTATION_LENGTH = 0.05

#: Fewest and most stages (intervals of s) a retime accepts. On coarse grids TOPP-RA's greedy
#: forward pass is not the optimum of the discrete problem where velocity-dependent limits
#: bind (it can take a higher s' that leaves a lower one reachable next): on the circle the
#: convex programme was up to 4.7 % faster at 20 stages and 0.75 % at 30-40, at most 0.21 % at
#: 60 (3rrr-geared, 4rrr, the asymmetric test mechanism, free and held), inside the 0.5 % the
#: two must agree to. Above 5,000 the projected rows (up to m + m^2 per stage, ~460 with
#: drives and a held pattern) take hundreds of MB while the time moved by < 0.05 % from 400
#: to 800.
GRID_MIN = 60
GRID_MAX = 5_000
#: The default: the presets' minimum time moves by less than 0.1 % from 400 to 800 stages
#: (docs/retime.md, "Answers").
GRID_DEFAULT = 400

#: Consecutive samples whose pose chord is below this fraction of the path length are one point
#: (a dwell of the source trajectory: the path does not move there).
SAME_POSE_REL = 1.0e-12


@dataclass(frozen=True)
class Path:
    """A path sampled on a uniform grid of its arc parameter.

    Attributes:
        s: grid, (K + 1,), m (arc parameter, see the module docstring), s[0] = 0.
        x: poses x(s), (K + 1, 3), m and rad.
        dx: x'(s) = dx/ds, (K + 1, 3), 1 and rad/m.
        ddx: x''(s), (K + 1, 3), 1/m and rad/m^2.
        wrench: external wrench on the platform at O' as a function of the pose, (K + 1, 3)
            (N, N, N m), or None.
        name: the source trajectory's name.
    """

    s: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray
    wrench: np.ndarray | None = None
    name: str = "path"

    @property
    def stages(self) -> int:
        """K, the number of intervals."""
        return int(self.s.shape[0]) - 1

    @property
    def length(self) -> float:
        return float(self.s[-1])


def check_grid(grid: int) -> int:
    """``grid`` if it is an accepted number of stages, else one-line :class:`TrajectoryError`."""
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)):
        raise TrajectoryError(f"grid: expected an integer number of stages, got {grid!r}")
    if not GRID_MIN <= grid <= GRID_MAX:
        raise TrajectoryError(
            f"grid {grid}: must be between {GRID_MIN} and {GRID_MAX} stages (fewer do not "
            "resolve the optimum)"
        )
    return int(grid)


def arc_parameter(x: np.ndarray) -> np.ndarray:
    """Cumulative chord length of poses (N, 3), rotation weighted by ROTATION_LENGTH, (N,)."""
    d = np.diff(x, axis=0) * np.array([1.0, 1.0, ROTATION_LENGTH])
    return np.r_[0.0, np.cumsum(np.linalg.norm(d, axis=1))]


def _check_no_reversal(traj: Trajectory, pose: np.ndarray, index: np.ndarray) -> None:
    """Refuse a path whose direction reverses (a cusp, or a path that retraces itself).

    There the arc parameter's tangent flips: consecutive chords (rotation weighted by
    ROTATION_LENGTH) have a negative dot product, a turn of more than 90 degrees between two
    samples. A rest-to-rest profile along such a path would need s' = 0 at the turn; one
    profile over the whole arc passes it at speed, a jump of the velocity.

    Args:
        pose: the distinct poses kept (unwrapped), (N, 3); index: their rows in ``traj``.
    """
    d = np.diff(pose, axis=0) * np.array([1.0, 1.0, ROTATION_LENGTH])
    turn = np.flatnonzero(np.einsum("ij,ij->i", d[:-1], d[1:]) < 0.0)
    if turn.size == 0:
        return
    row = int(index[turn[0] + 1])
    x, y, phi = traj.x[row]
    raise TrajectoryError(
        f"{traj.name}: the path reverses its direction at sample {row} (t = {traj.t[row]:.6g} s, "
        f"x = {1e3 * x:.4g} mm, y = {1e3 * y:.4g} mm, phi = {np.degrees(phi):.4g} deg"
        f"{'' if turn.size == 1 else f'; {turn.size} reversals in all'}); retime one "
        "profile per segment between reversals (each starts and stops at rest)"
    )


def path_from_trajectory(traj: Trajectory, *, grid: int = GRID_DEFAULT) -> Path:
    """The path of ``traj`` on ``grid`` stages of uniform arc parameter.

    Raises:
        TrajectoryError: a bad grid, a trajectory whose pose does not move, or a path that
            reverses its direction (:func:`_check_no_reversal`).
    """
    from scipy.interpolate import CubicSpline

    K = check_grid(grid)
    pose = traj.x.copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    s_k = arc_parameter(pose)
    L = float(s_k[-1])
    if not L > 0:
        raise TrajectoryError(f"{traj.name}: the pose does not move; there is no path to retime")
    keep = np.r_[True, np.diff(s_k) > SAME_POSE_REL * L]
    s_k, pose = s_k[keep], pose[keep]
    if s_k.shape[0] < 2:
        raise TrajectoryError(f"{traj.name}: the path needs at least two distinct poses")
    _check_no_reversal(traj, pose, np.flatnonzero(keep))
    spline = CubicSpline(s_k, pose, axis=0) if s_k.shape[0] > 2 else None
    s = np.linspace(0.0, L, K + 1)
    if spline is None:  # two poses: the straight segment between them
        d = (pose[1] - pose[0]) / L
        x, dx, ddx = pose[0] + s[:, None] * d, np.tile(d, (K + 1, 1)), np.zeros((K + 1, 3))
    else:
        x, dx, ddx = spline(s), spline(s, 1), spline(s, 2)
    wrench = None
    if traj.wrench is not None:
        w = traj.wrench[keep]
        wrench = np.stack([np.interp(s, s_k, w[:, j]) for j in range(3)], -1)
    return Path(s=s, x=x, dx=dx, ddx=ddx, wrench=wrench, name=traj.name)


def straight_line(*, start, end, grid: int = GRID_DEFAULT, name: str = "line") -> Path:
    """The straight path from pose ``start`` to pose ``end`` (exact x', x'' = 0)."""
    K = check_grid(grid)
    x0, x1 = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    L = float(arc_parameter(np.stack((x0, x1)))[-1])
    if not L > 0:
        raise TrajectoryError(f"{name}: start and end are the same pose")
    s = np.linspace(0.0, L, K + 1)
    d = (x1 - x0) / L
    return Path(
        s=s,
        x=x0 + s[:, None] * d,
        dx=np.tile(d, (K + 1, 1)),
        ddx=np.zeros((K + 1, 3)),
        name=name,
    )
