"""Run a built simulation; plan, build and run in one call; the real-time factor."""

from __future__ import annotations

import os
import time

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT
from rrr_drake.errors import (
    AllocationError,
    SimulationError,
    SingularityError,
    UnreachablePoseError,
)
from rrr_drake.simulation.diagram import SimulationSetup, build_simulation
from rrr_drake.simulation.drives import check_drive_step
from rrr_drake.simulation.log import SimulationResult
from rrr_drake.simulation.plan import make_plan
from rrr_drake.simulation.settings import (
    DEFAULT_DAMPING_RATIO,
    DEFAULT_MAX_STEPS,
    DEFAULT_TIME_STEP,
    AllocationSettings,
    Disturbance,
    Gains,
)

#: What a failing step raises: Drake's solver errors, and the controllers' own physics at a
#: state the model cannot handle (unreachable pose, singular J).
_STEP_FAILURES = (
    RuntimeError,
    np.linalg.LinAlgError,
    UnreachablePoseError,
    SingularityError,
    AllocationError,
)


def run(setup: SimulationSetup) -> SimulationResult:
    """Initialise and step to the end of the plan (or until the monitor stops the run)."""
    sim = setup.simulator
    monitor = setup.monitor
    stopped = reason = None
    t_stop = float("nan")
    t_wall = time.perf_counter()
    try:
        sim.Initialize()
        if monitor.stopped is None:
            sim.AdvanceTo(setup.plan.duration)
    except _STEP_FAILURES as exc:
        if monitor.stopped is None:
            t_stop = float(setup.plan.t[0] + sim.get_context().get_time())
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            reason = f"the step failed: {first}"
            stopped = f"simulation stopped at t = {t_stop:.6g} s ({setup.controller}): {reason}"
    wall = time.perf_counter() - t_wall
    return setup.log.result(
        wall_time=wall,
        stopped=monitor.stopped or stopped,
        stopped_at=monitor.stopped_at if monitor.stopped else t_stop,
        stop_reason=monitor.stop_reason if monitor.stopped else reason,
        controller=setup.controller,
        mechanism=setup.mech.name,
    )


def simulate(
    mech: Mechanism,
    traj: Trajectory,
    *,
    controller: str = "feedforward",
    time_step: float = DEFAULT_TIME_STEP,
    allocation: AllocationSettings | None = None,
    gains: Gains | None = None,
    disturbance: Disturbance | None = None,
    t_end: float | None = None,
    cross_check: bool = True,
    cond_limit: float = DEFAULT_COND_LIMIT,
    progress=None,
    offset=(0.0, 0.0, 0.0),
    stream=None,
    keep_series: bool = True,
    replay_stride: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    model: Mechanism | None = None,
    control_period: float | None = None,
) -> SimulationResult:
    """Plan, build and run one simulation (see :func:`build_simulation` for the arguments).

    A run the monitor stops returns normally with ``result.stopped`` set and the rows logged
    up to then; a bad plan raises before anything is simulated.

    Args:
        model: the controller's model of the mechanism (same geometry; masses, inertias and
            drives may differ from ``mech``, which is simulated): the plan and the controllers'
            inverse dynamics and motor torques use it. None: ``mech`` itself.
        control_period: see :func:`build_simulation`.
        gains: the task-space PD; None: the default, with drives under feedback
            :data:`~rrr_drake.simulation.stability.STABILITY_MARGIN` x the largest stable
            bandwidth of the linearised loop (:func:`~rrr_drake.simulation.stability.gains_for`).

    Raises:
        SimulationError: with drives, requested gains at which the linearised closed loop is
            unstable (before anything is simulated).
    """
    from rrr_drake.simulation.diagram import hold_steps
    from rrr_drake.simulation.stability import gains_for

    check_drive_step(mech, time_step)
    plan = make_plan(
        model or mech, traj, time_step=time_step, allocation=allocation, t_end=t_end,
        cond_limit=cond_limit, with_inertia=controller == "feedforward-pd", max_steps=max_steps,
    )  # fmt: skip
    gains, _ = gains_for(
        mech, plan, controller=controller,
        bandwidth_hz=None if gains is None else gains.bandwidth_hz,
        damping_ratio=DEFAULT_DAMPING_RATIO if gains is None else gains.damping_ratio,
        hold_steps=hold_steps(control_period, time_step), model=model,
    )  # fmt: skip
    setup = build_simulation(
        mech, plan, controller=controller, gains=gains, disturbance=disturbance,
        cross_check=cross_check, cond_limit=cond_limit, progress=progress, offset=offset,
        stream=stream, keep_series=keep_series, replay_stride=replay_stride,
        control_period=control_period, model=model,
    )  # fmt: skip
    return run(setup)


def realtime_factor(
    mech: Mechanism,
    *,
    time_step: float,
    duration: float,
    controller: str = "computed-torque",
    trajectory: str = "circle",
    cross_check: bool = True,
    allocation: AllocationSettings | None = None,
    control_period: float | None = None,
) -> float:
    """Real-time factor of a run of ``duration`` s of a trajectory preset (for the bench).

    Only the stepping is timed (the plan and the build are not); every per-step measurement
    and the CSV row (written to the null device) are included, as in ``rrr-drake simulate``.
    """
    from rrr_drake.description.trajectory import preset

    traj = preset(trajectory)
    with open(os.devnull, "w") as sink:
        res = simulate(
            mech,
            traj,
            controller=controller,
            time_step=time_step,
            t_end=float(traj.t[0]) + duration,
            cross_check=cross_check,
            stream=sink,
            keep_series=False,
            allocation=allocation,
            control_period=control_period,
        )
    if res.stopped:
        raise SimulationError(res.stopped)
    return res.realtime_factor
