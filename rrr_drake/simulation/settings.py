"""Settings of a simulation: controllers, gains, allocation, disturbance, the time-step rules.

Units: s, m, rad, N, N m. Every setting is a frozen dataclass validated on construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.errors import AllocationError, SimulationError

#: Default time step of the discrete plant, s.
DEFAULT_TIME_STEP = 1.0e-4
#: ``feedforward``: the plan's torques, open loop; ``feedforward-pd``: plus a task-space PD
#: through the planned inertia; ``computed-torque``: inverse dynamics at the measured state.
CONTROLLERS = ("feedforward", "feedforward-pd", "computed-torque")
#: Controllers with a task-space PD (they take :class:`Gains`).
FEEDBACK_CONTROLLERS = ("feedforward-pd", "computed-torque")
#: Default bandwidth of the task-space PD, Hz, and its damping ratio. 40 Hz (w = 251 rad/s)
#: keeps w h <= 0.25 at the coarsest step of the studies (1e-3 s), well inside the stability
#: limit of a sampled PD (w h ~ 1).
DEFAULT_BANDWIDTH_HZ = 40.0
DEFAULT_DAMPING_RATIO = 1.0
#: A loop gap above this (m) stops the run. SAP's gap is h^2 |a_rel| (see sim_studies): about
#: 1 um at h = 1e-4 s and 0.1 mm at 1e-3 s at the end of the 10 g move, so 1 mm means a loop
#: torn open or a step far too coarse for the motion.
LOOP_GAP_LIMIT = 1.0e-3
#: Most steps a run may take unless raised (``--max-steps``): 2e6 steps are 2000 s of motion at
#: h = 1e-3 s, about half an hour of computed-torque stepping on a 2-vCPU machine, and a plan
#: of about 0.8 GB (it holds ~0.4 kB per step; the streamed log adds nothing per step).
DEFAULT_MAX_STEPS = 2_000_000
#: The plant is discrete with one fixed step (a last, shorter step is impossible), so the step
#: must divide the simulated duration: D / h within this relative distance of an integer.
STEP_DIVIDE_RTOL = 1.0e-9


def step_count(duration: float, h: float, *, max_steps: int = DEFAULT_MAX_STEPS) -> int:
    """The number of steps K = D / h of a run, checked before anything is computed.

    Raises:
        SimulationError: h is not a positive finite number, D / h is not an integer (within
            :data:`STEP_DIVIDE_RTOL`; the message names the nearest steps that divide D), the
            duration is shorter than one step, or K exceeds ``max_steps``.
    """
    h = float(h)
    if not (math.isfinite(h) and h > 0):
        raise SimulationError(
            f"time_step {h:g}: the time step of the discrete plant must be a positive "
            "number of seconds",
            param="time_step",
        )
    D = float(duration)
    ratio = D / h
    if ratio < 1.0 - STEP_DIVIDE_RTOL:
        raise SimulationError(f"duration {D:.6g} s is shorter than one time step h = {h:g} s")
    if ratio > max_steps * (1.0 + STEP_DIVIDE_RTOL):
        raise SimulationError(
            f"time_step {h:g} s: {ratio:.4g} steps for {D:.6g} s exceed the limit of "
            f"{max_steps} steps (raise it with max_steps)",
            param="time_step",
            mentions=("max_steps",),
        )
    K = int(round(ratio))
    if abs(ratio - K) > STEP_DIVIDE_RTOL * ratio:
        lo, hi = D / math.ceil(ratio), D / math.floor(ratio)
        raise SimulationError(
            f"time_step {h:g} s does not divide the {D:.6g} s to simulate ({ratio:.6g} "
            f"steps) and a fixed-step plant cannot take a shorter last step: nearest steps "
            f"that do are {lo:.12g} s and {hi:.12g} s",
            param="time_step",
        )
    return K


@dataclass(frozen=True)
class AllocationSettings:
    """How the planned torques are allocated: the options of ``rrr-drake allocate``.

    They are passed to :func:`rrr_drake.allocation.allocate`, which validates them; ``None``
    means that function's default (``preload_min``: 0.2 N m for ``power``, none otherwise;
    ``tau_max``: the mechanism's torque limits). The backend defaults to the closed form,
    which is batched (a plan has one sample per time step).
    """

    method: str = "min-norm"
    tau_min: float = 0.0
    tau_max: float | None = None
    preload_min: float | None = None
    preload_sign: str = "positive"
    weights: tuple[float, ...] | None = None
    hold_pattern: bool = False
    backend: str = "closed-form"

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or not self.method:
            raise AllocationError(f"allocation method: expected a name, got {self.method!r}")

    def describe(self) -> str:
        parts = [self.method]
        if self.preload_min is not None:
            parts.append(f"preload {self.preload_sign} {self.preload_min:g} N m")
        if self.weights is not None:
            parts.append(f"weights {','.join(f'{w:g}' for w in self.weights)}")
        if self.tau_min:
            parts.append(f"tau_min {self.tau_min:g} N m")
        if self.tau_max is not None:
            parts.append(f"tau_max {self.tau_max:g} N m")
        if self.hold_pattern:
            parts.append("held pattern")
        return ", ".join(parts)


class InfeasiblePlanError(AllocationError):
    """The allocation has no torques at some sample of the plan (an infeasible result)."""


@dataclass(frozen=True)
class Gains:
    """Task-space PD: bandwidth (Hz) and damping ratio; Kp = w^2, Kd = 2 zeta w."""

    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ
    damping_ratio: float = DEFAULT_DAMPING_RATIO

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0):
            raise SimulationError(
                f"bandwidth_hz {self.bandwidth_hz:g}: the gains' bandwidth must be > 0 Hz",
                param="bandwidth_hz",
            )
        if not (math.isfinite(self.damping_ratio) and self.damping_ratio >= 0):
            raise SimulationError(
                f"damping_ratio {self.damping_ratio:g}: the gains' damping ratio must be >= 0",
                param="damping_ratio",
            )

    @property
    def w(self) -> float:
        """Bandwidth, rad/s."""
        return 2 * math.pi * self.bandwidth_hz

    @property
    def kp(self) -> float:
        """w^2, 1/s^2."""
        return self.w**2

    @property
    def kd(self) -> float:
        """2 zeta w, 1/s."""
        return 2 * self.damping_ratio * self.w


@dataclass(frozen=True)
class Disturbance:
    """An external wrench pulse on the platform: ``wrench`` (f_x, f_y, m_z) at O', world frame,
    applied for ``start <= t < start + duration`` (trajectory time, s)."""

    start: float
    duration: float
    wrench: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.duration) and self.duration > 0):
            raise SimulationError(
                f"disturbance: need a finite start and a duration > 0, got "
                f"start {self.start!r}, duration {self.duration!r}"
            )
        if len(self.wrench) != 3 or not all(math.isfinite(float(v)) for v in self.wrench):
            raise SimulationError(f"disturbance: wrench must be 3 finite numbers: {self.wrench!r}")

    def at(self, t: np.ndarray) -> np.ndarray:
        """The pulse at times ``t``, (N, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        on = (t >= self.start) & (t < self.start + self.duration)
        return on[:, None] * np.asarray(self.wrench, dtype=float)


def initial_offset(values) -> np.ndarray:
    """A start offset (dx, dy, dphi) in m, m, rad, validated: three finite numbers."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SimulationError(f"initial offset: expected DX,DY,DPHI (m, m, rad), got {values!r}")
    return v
