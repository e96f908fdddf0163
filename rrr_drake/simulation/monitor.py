"""The Simulator monitor: it observes every step and stops the run on a bad state.

Per step it reads Drake's context once: the measurements (:mod:`.measure`) go to the run log
(:mod:`.log`), and the run ends with ``EventStatus.ReachedTermination`` when the mechanism is
singular (cond(J) above the limit), a chain has passed through alignment into the other
working mode, or a loop has come apart (gap above :data:`LOOP_GAP_LIMIT`). Under feedback it
also stops a run that diverges: the platform's tracking error past
:data:`DIVERGENCE_POSITION_ERROR` or :data:`DIVERGENCE_ORIENTATION_ERROR` (the stop message
then starts ``diverged at t = ...``; the command exits 1 and marks its CSV). The log keeps every
complete row before the stop. With motor torque limits, the steps at which a motor's command
was saturated are counted per motor (:class:`~rrr_drake.simulation.backlash.BacklashSummary`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus

from rrr_drake.simulation.controllers import step_index, wrap_angle
from rrr_drake.simulation.log import MeshRow, RunLog
from rrr_drake.simulation.measure import StepMeasurement, StepMeasurements
from rrr_drake.simulation.settings import LOOP_GAP_LIMIT

#: A feedback run whose platform is this far from the plan (m) has diverged: 10 times the
#: 1 mm a closed loop of these mechanisms is asked to track within; the stable loops of the
#: drive study stay within 2.4 mm (unloaded meshes ringing included), an unstable one passes
#: 10 mm within tenths of a second and keeps growing (85 mm and more).
DIVERGENCE_POSITION_ERROR = 1.0e-2
#: The same for the orientation, rad (0.1 rad = 5.7 deg; the stable runs stay below 0.01).
DIVERGENCE_ORIENTATION_ERROR = 0.1
#: The stop message of a diverged run starts with this.
DIVERGED = "diverged"


def stop_reason(m: StepMeasurement, mode0: np.ndarray, cond_limit: float) -> str | None:
    """Why the state ``m`` ends a run that started in working mode ``mode0``, or None."""
    if np.any(m.mode != mode0):
        i = int(np.argmax(m.mode != mode0)) + 1
        return (
            f"chain {i}'s links passed through alignment (a singularity at the edge of its "
            "reach) into the other working mode"
        )
    if not m.cond <= cond_limit:
        return f"singular pose: cond(J) = {m.cond:.3g} > limit {cond_limit:.3g}"
    if not m.gap <= LOOP_GAP_LIMIT:
        return (
            f"a loop came apart: gap {m.gap:.3g} m > {LOOP_GAP_LIMIT:g} m (torn, or the time "
            "step is too coarse for this motion)"
        )
    return None


class RunMonitor:
    """Called by the Simulator after initialisation and after every step.

    Args:
        plant: the MultibodyPlant.
        measurements: what to measure per step.
        log: where the rows go.
        wrench_port: the output port of the platform wrench (for the external work), or None.
        cond_limit: stop above this cond(J).
        label: the controller's name, for the stop message.
        progress: a :class:`rrr_drake.progress.Progress` advanced once per step, or None.
        tau_port: the output port of the commanded output-side torques tau_i (the controller's
            ``tau``), or None when the actuation is tau itself.
        drives, gear: with drives, the :class:`~rrr_drake.simulation.drives.DriveBodies` and
            the :class:`~rrr_drake.simulation.gear_mesh.GearDrives` system whose outputs are logged.
        divergence: stop a run whose tracking error passes the divergence bounds (feedback).
        command_port: the output port of the unsaturated motor commands (motor limits), or
            None; limits: the per-motor limits, (n,), N m.
    """

    def __init__(self, plant, measurements: StepMeasurements, log: RunLog, *, wrench_port,
                 cond_limit: float, label: str, progress=None, tau_port=None, drives=None,
                 gear=None, divergence=False, command_port=None,
                 limits=None) -> None:  # fmt: skip
        self.plant, self.measurements, self.log = plant, measurements, log
        self.wrench_port = wrench_port
        self.tau_port, self.drives, self.gear = tau_port, drives, gear
        self._actuation_port = plant.get_actuation_input_port()
        self._tau_system = None if tau_port is None else tau_port.get_system()
        if drives is not None:
            self._geared = drives.geared
            self._direct = np.setdiff1d(np.arange(measurements.mech.n), drives.geared)
            self._motor_q = drives.motor_positions()
        self.cond_limit, self.label, self.progress = cond_limit, label, progress
        self.divergence, self.diverged = bool(divergence), False
        self._e0 = None
        self.command_port, self.limits = command_port, limits
        self._command_system = None if command_port is None else command_port.get_system()
        self.stopped: str | None = None  # the one-line message; when and why:
        self.stopped_at, self.stop_reason = float("nan"), None
        self._mode0 = None
        self._q1 = measurements.kinematics.smap.q1
        self._zero = np.zeros(3)

    def __call__(self, root_context):
        plan = self.log.plan
        k = step_index(root_context.get_time(), plan.h, plan.steps)
        pc = self.plant.GetMyContextFromRoot(root_context)
        u = self._actuation_port.Eval(pc)
        tau = u
        if self.tau_port is not None:
            tau = self.tau_port.Eval(self._tau_system.GetMyContextFromRoot(root_context))
        m = self.measurements(pc, tau)
        if self._mode0 is None:
            self._mode0 = m.mode
        why = stop_reason(m, self._mode0, self.cond_limit)
        if why is None and self.divergence:
            why = self._divergence(m.x, plan.x[k])
        if why is not None and why.startswith(DIVERGED):
            self.diverged = True
            self.stopped_at = float(plan.t[k])
            self.stop_reason = why
            detail = why[len(DIVERGED) + 2 :]
            self.stopped = f"{DIVERGED} at t = {plan.t[k]:.6g} s ({self.label}): {detail}"
            return EventStatus.ReachedTermination(None, self.stopped)
        if why is not None:
            x = m.x
            self.stopped_at = float(plan.t[k])
            self.stop_reason = f"{why}; platform at ({x[0]:.6g} m, {x[1]:.6g} m, {x[2]:.6g} rad)"
            self.stopped = (
                f"simulation stopped at t = {plan.t[k]:.6g} s ({self.label}): {self.stop_reason}"
            )
            return EventStatus.ReachedTermination(None, self.stopped)
        w = self._zero
        if self.wrench_port is not None:
            w = self.wrench_port.Eval(
                self.wrench_port.get_system().GetMyContextFromRoot(root_context)
            )
        mesh = None if self.drives is None else self._mesh_row(root_context, m.q, u, tau)
        if self.command_port is not None and self.log.summary.backlash is not None:
            cmd = self.command_port.Eval(self._command_system.GetMyContextFromRoot(root_context))
            self.log.summary.backlash.add_saturation(np.abs(cmd) > self.limits)
        self.log.add(k, m, tau, w, m.q[self._q1], mesh)
        if self.progress is not None:
            self.progress.update()
        return EventStatus.Succeeded()

    def _divergence(self, x: np.ndarray, x_ref: np.ndarray) -> str | None:
        """``"diverged: ..."`` when the tracking error has grown past a divergence bound above
        the start's (an initial offset is not a divergence), else None."""
        e = float(np.hypot(*(x[:2] - x_ref[:2])))
        e_phi = abs(wrap_angle(float(x[2] - x_ref[2])))
        if self._e0 is None:
            self._e0 = (e, e_phi)
        grown = (e - self._e0[0], e_phi - self._e0[1])
        if grown[0] > DIVERGENCE_POSITION_ERROR or grown[1] > DIVERGENCE_ORIENTATION_ERROR:
            return (
                f"{DIVERGED}: the tracking error grew to {e * 1e3:.4g} mm, {e_phi:.3g} rad, past "
                f"the bound of {DIVERGENCE_POSITION_ERROR * 1e3:g} mm or "
                f"{DIVERGENCE_ORIENTATION_ERROR:g} rad above the start's (the closed loop is "
                "unstable, or its meshes ring; no figure of this run is a result)"
            )
        return None

    def _mesh_row(self, root_context, q: np.ndarray, u: np.ndarray, tau: np.ndarray) -> MeshRow:
        """The drive trains' row, per chain: a direct chain has no play, its flank is the sign
        of its torque and it delivers tau_i itself."""
        gc = self.gear.GetMyContextFromRoot(root_context)
        g, d = self._geared, self._direct
        n = u.shape[0]
        play, flank, tau_mesh = np.zeros(n), np.zeros(n), np.zeros(n)
        play[g], flank[g], tau_mesh[g] = self.gear.readout(gc)
        flank[d], tau_mesh[d] = np.sign(tau[d]), tau[d]
        return MeshRow(
            u_motor=np.array(u), theta_motor=q[self._motor_q], play=play, flank=flank,
            tau_mesh=tau_mesh,
        )  # fmt: skip
