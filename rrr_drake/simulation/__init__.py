"""Forward simulation in Drake: the closed-chain mechanism driven by the allocated torques.

Modules: :mod:`.settings` (controllers, gains, allocation, disturbance, time-step rules),
:mod:`.plan` (the planned motion and torques at the step times), :mod:`.state` (Drake's
coordinates, the Jacobian there, the assembled start), :mod:`.controllers` (the LeafSystems),
:mod:`.diagram` (the Diagram), :mod:`.measure` (per-step physics), :mod:`.monitor` (observes
and stops), :mod:`.log` (the streamed log and the result), :mod:`.runner` (run, simulate) and
:mod:`.replay` (the Meshcat page). Units: s, m, rad, N, N m; frames: W (world), O' the
platform's reference point.

Time stepping. The plant is discrete with step ``h`` (SAP: velocities implicit, positions
advanced with the new velocities) and evaluates its actuation once per step, at ``t_k = t0 +
k h``; each torque acts as a zero-order hold over its step. Open loop this leaves a tracking
error of first order in ``h``: a pure translation under a constant acceleration ``a`` lands
at ``a t (t + h) / 2``, ``a h t / 2`` ahead of the plan (1.96 mm at the end of the paper's
10 g move at h = 1e-3 s).

The heavy modules (they import pydrake) load on first use of one of their names.
"""

from __future__ import annotations

import importlib

from rrr_drake.simulation.settings import (
    CONTROLLERS,
    DEFAULT_BANDWIDTH_HZ,
    DEFAULT_DAMPING_RATIO,
    DEFAULT_MAX_STEPS,
    DEFAULT_TIME_STEP,
    FEEDBACK_CONTROLLERS,
    LOOP_GAP_LIMIT,
    STEP_DIVIDE_RTOL,
    AllocationSettings,
    Disturbance,
    Gains,
    InfeasiblePlanError,
    initial_offset,
    step_count,
)

_LAZY = {
    "Plan": "plan",
    "make_plan": "plan",
    "allocate_torques": "plan",
    "task_space_inertia": "plan",
    "sample_trajectory": "plan",
    "StateMap": "state",
    "ActualKinematics": "state",
    "PlanSource": "controllers",
    "FeedforwardPDController": "controllers",
    "ComputedTorqueController": "controllers",
    "PlatformWrenchSource": "controllers",
    "StepMeasurement": "measure",
    "StepMeasurements": "measure",
    "RunMonitor": "monitor",
    "RunLog": "log",
    "RunSummary": "log",
    "Replay": "log",
    "SimulationResult": "log",
    "csv_columns": "log",
    "MeshRow": "log",
    "BacklashSummary": "backlash",
    "DriveBodies": "drives",
    "add_drive_bodies": "drives",
    "check_drive_step": "drives",
    "MotorSaturation": "drives",
    "drive_step_warning": "drives",
    "loop_stability": "stability",
    "gains_for": "stability",
    "LoopStability": "stability",
    "SimulationSetup": "diagram",
    "add_plant": "diagram",
    "hold_steps": "diagram",
    "build_simulation": "diagram",
    "run": "runner",
    "simulate": "runner",
    "realtime_factor": "runner",
    "export_html": "replay",
    "external_urls": "replay",
    "replay_stride": "replay",
    "HTML_MIN_PLAYBACK": "replay",
    "HTML_FPS": "replay",
}

__all__ = [
    "CONTROLLERS",
    "DEFAULT_BANDWIDTH_HZ",
    "DEFAULT_DAMPING_RATIO",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_TIME_STEP",
    "FEEDBACK_CONTROLLERS",
    "LOOP_GAP_LIMIT",
    "STEP_DIVIDE_RTOL",
    "AllocationSettings",
    "Disturbance",
    "Gains",
    "InfeasiblePlanError",
    "initial_offset",
    "step_count",
    *_LAZY,
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rrr_drake.simulation' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"rrr_drake.simulation.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
