"""The one place a sweep calls the Drake simulation (so a change of its API is one edit here)."""

from __future__ import annotations

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.errors import SimulationError

#: The closed-loop controller of a sweep's Drake run.
CONTROLLER = "computed-torque"


def simulate_design(mech: Mechanism, traj: Trajectory, *, time_step: float | None) -> dict:
    """A computed-torque Drake run of ``traj``: its largest position error and loop gap, m.

    Raises:
        SimulationError: the run stopped early (singular or torn configuration).
        AllocationError: the plan has no torques within the limits at some sample.
    """
    from rrr_drake import simulation

    kwargs = {} if time_step is None else {"time_step": time_step}
    res = simulation.simulate(mech, traj, controller=CONTROLLER, cross_check=False, **kwargs)
    if res.stopped is not None:
        raise SimulationError(res.stopped)
    return {"sim_max_error": res.max_position_error, "sim_max_loop_gap": res.max_loop_gap}
