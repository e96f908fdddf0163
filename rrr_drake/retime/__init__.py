"""Time-optimal path parameterisation under the motor limits (``rrr-drake retime``).

One module per job: :mod:`~rrr_drake.retime.path` (the path x(s)),
:mod:`~rrr_drake.retime.constraints` (the stage constraints and their projection),
:mod:`~rrr_drake.retime.topp_ra` (TOPP-RA, the main algorithm),
:mod:`~rrr_drake.retime.convex` (the convex programme that certifies it) and
:mod:`~rrr_drake.retime.solve` (settings, the solve, the retimed trajectory).
"""

from rrr_drake.retime.constraints import Limits, StageConstraints, StageDynamics
from rrr_drake.retime.path import GRID_DEFAULT, GRID_MAX, GRID_MIN, Path, path_from_trajectory
from rrr_drake.retime.solve import (
    AGREE_REL,
    RetimeResult,
    RetimeSettings,
    active_runs,
    certify,
    retime,
    retime_path,
)

__all__ = [
    "AGREE_REL",
    "GRID_DEFAULT",
    "GRID_MAX",
    "GRID_MIN",
    "Limits",
    "Path",
    "RetimeResult",
    "RetimeSettings",
    "StageConstraints",
    "StageDynamics",
    "active_runs",
    "certify",
    "path_from_trajectory",
    "retime",
    "retime_path",
]
