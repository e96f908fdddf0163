"""The Diagram of a run, built in one straight line by :func:`build_simulation`::

    PlanSource (x_ref, xi_ref, xi_step_ref, xi_dot_ref, tau_plan, mu_plan, Lam_ref, wrench_plan)
        |                                   plant_state
        v                                       |
    controller (feedforward: tau_plan itself) --actuation--> MultibodyPlant (discrete, SAP,
                                                             ball-constraint loops)
    PlatformWrenchSource (planned wrench + disturbance) --spatial_forces--> applied spatial force

plus a Simulator whose :class:`RunMonitor` logs every step and stops a run that goes singular.
The plant is built by :func:`add_plant`, apart from the controller wiring. With drives
(:mod:`.drives`) it also holds a rotor per drive, and a
:class:`~rrr_drake.simulation.gear_mesh.GearDrives` couples each rotor to its link i1 (plant state
in, generalized forces out)::

    MultibodyPlant --state--> GearDrives --generalized_force--> applied generalized force
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.dynamics.drives import has_drives, motor_torque_limits, motor_torques
from rrr_drake.dynamics.kinematics import DEFAULT_COND_LIMIT
from rrr_drake.errors import SimulationError
from rrr_drake.simulation.backlash import BacklashSummary
from rrr_drake.simulation.controllers import (
    ComputedTorqueController,
    FeedforwardPDController,
    PlanSource,
    PlatformWrenchSource,
    SampleHold,
)
from rrr_drake.simulation.drives import (
    DriveBodies,
    MotorSaturation,
    add_drive_bodies,
    make_gear_drives,
    set_loaded_start,
    set_rotor_rates,
)
from rrr_drake.simulation.log import RunLog
from rrr_drake.simulation.measure import StepMeasurements
from rrr_drake.simulation.monitor import RunMonitor
from rrr_drake.simulation.plan import Plan
from rrr_drake.simulation.settings import CONTROLLERS, Gains, initial_offset
from rrr_drake.simulation.state import ActualKinematics, StateMap


@dataclass
class SimulationSetup:
    """A built simulation: the Diagram, its Simulator and handles into it."""

    mech: Mechanism
    plan: Plan
    controller: str
    diagram: object
    simulator: object
    plant: object
    controller_system: object
    smap: StateMap
    kinematics: ActualKinematics
    cross_check: bool
    log: RunLog
    monitor: RunMonitor
    drives: DriveBodies | None = None
    gear: object = None
    loggers: dict = field(default_factory=dict)

    def logged(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(times (N,) s from the plan's start, samples (N, size)) of logger ``name``.

        Raises:
            SimulationError: the run was built without that logger (see ``log_period``).
        """
        if name not in self.loggers:
            raise SimulationError(
                f"no logger {name!r} in this run (loggers: {sorted(self.loggers)}; build "
                "with log_steps=True)"
            )
        log = self.loggers[name].FindLog(self.simulator.get_context())
        return np.array(log.sample_times()), np.array(log.data()).T


def add_plant(builder, mech: Mechanism, *, time_step: float, reactions: bool):
    """The mechanism's MultibodyPlant (discrete, SAP) in ``builder``, finalized.

    Args:
        reactions: the plant computes its output ports (reaction forces, accelerations) from
            the current state and input (``use_sampled_output_ports=False``), for the
            per-step joint-reaction check.

    Returns:
        (plant, drive bodies or None): with drives, joints i1 are passive, each drive is a
        rotor body on its own actuated joint, and the actuators are in chain order.
    """
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig

    from rrr_drake.reference.drake_model import add_mechanism_to_plant

    config = MultibodyPlantConfig(
        time_step=time_step,
        discrete_contact_approximation="sap",
        use_sampled_output_ports=not reactions,
    )
    plant, _scene_graph = AddMultibodyPlant(config, builder)
    bodies = None
    if has_drives(mech):
        bodies = add_drive_bodies(plant, mech)
    else:
        add_mechanism_to_plant(plant, mech)
    plant.Finalize()
    return plant, bodies


def build_simulation(
    mech: Mechanism,
    plan: Plan,
    *,
    controller: str = "feedforward",
    gains: Gains | None = None,
    disturbance=None,
    cross_check: bool = True,
    cond_limit: float = DEFAULT_COND_LIMIT,
    progress=None,
    offset=(0.0, 0.0, 0.0),
    stream=None,
    keep_series: bool = True,
    replay_stride: int | None = None,
    control_period: float | None = None,
    model: Mechanism | None = None,
    log_steps: bool = False,
) -> SimulationSetup:
    """Build the Diagram and its Simulator, started at the plan's first pose plus ``offset``.

    Args:
        controller: one of :data:`CONTROLLERS`.
        cross_check: rebuild the motor torques from Drake's joint reactions every step.
        progress: a :class:`rrr_drake.progress.Progress` advanced once per step, or None.
        offset: (dx, dy, dphi) added to the plan's first pose, m, m, rad; the mechanism is
            assembled there (IK) with loop-consistent rates for the plan's first twist.
        stream, keep_series, replay_stride: see :class:`RunLog`.
        control_period: the feedback controllers compute a command every this many seconds
            (a multiple of h) and hold it in between; None: every step.
        model: the controllers' model of the mechanism (see :func:`rrr_drake.simulation.simulate`);
            ``plan`` should be made from it. None: ``mech``.
        log_steps: Drake's ``LogVectorOutput`` records, after every step (at the context the
            controller reads next), the plant state (``plant_state``), the controller's ``tau``
            and ``actuation``, for computed-torque its ``a_cmd``, and with drives the rotor
            friction torques the gear meshes apply over the step, ``tau_friction`` (read them with
            :meth:`SimulationSetup.logged`). Memory grows with the run: for studies and tests.
            (A periodic logger at a multiple of h would add steps of its own: its event times,
            k (m h), differ in the last bit from the plant's k h.)
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from rrr_drake.reference.drake_model import ModelNames

    if controller not in CONTROLLERS:
        raise SimulationError(
            f"unknown controller {controller!r} (controllers: {', '.join(CONTROLLERS)})"
        )
    if controller == "feedforward-pd" and plan.Lam is None:
        raise SimulationError("feedforward-pd needs the plan's task-space inertia (with_inertia)")
    t_last = float(plan.t[-1])
    if disturbance is not None and disturbance.start >= t_last:
        d = disturbance
        raise SimulationError(
            f"disturbance {d.start:g},{d.duration:g},{','.join(f'{v:g}' for v in d.wrench)}: "
            f"starts at t = {d.start:.6g} s, when the run has ended (t = {t_last:.6g} s): it "
            "would never act",
            param="disturbance",
        )
    gains = gains or Gains()
    offset = initial_offset(offset)
    hold = SampleHold(plan.h, hold_steps(control_period, plan.h))
    builder = DiagramBuilder()
    plant, bodies = add_plant(builder, mech, time_step=plan.h, reactions=cross_check)
    smap = StateMap.of(plant, mech.n)
    kin = ActualKinematics(mech, smap, plan.reference)
    model = model or mech
    if model.n != mech.n:
        raise SimulationError("the controller's model must have the mechanism's chains")
    gear = tau_motor = motor_v = None
    if bodies is not None:
        motor_v = np.array([j.velocity_start() for j in bodies.motor_joints], dtype=int)
        gear = builder.AddSystem(make_gear_drives(plant, mech, bodies))
        builder.Connect(plant.get_state_output_port(), gear.GetInputPort("state"))
        builder.Connect(
            gear.GetOutputPort("generalized_force"),
            plant.get_applied_generalized_force_input_port(),
        )
        tau_motor = motor_torques(model, plan.tau, plan.theta_dot, plan.theta_ddot)
    source = builder.AddSystem(PlanSource(plan, tau_motor=tau_motor))
    ctrl = None
    if controller == "feedforward":
        actuation = source.GetOutputPort("tau_motor_plan")
        tau_port = source.GetOutputPort("tau_plan")
    elif controller == "feedforward-pd":
        ctrl = builder.AddSystem(FeedforwardPDController(kin, gains, motor_v=motor_v, hold=hold))
        for name in ("x_ref", "xi_ref", "tau_plan", "tau_motor_plan", "Lam_ref"):
            builder.Connect(source.GetOutputPort(name), ctrl.GetInputPort(name))
    else:
        ctrl = builder.AddSystem(
            ComputedTorqueController(
                kin,
                gains,
                wrench=plan.wrench is not None,
                motor_v=motor_v,
                hold=hold,
                model=model,
            )
        )
        builder.Connect(source.GetOutputPort("xi_step_ref"), ctrl.GetInputPort("xi_ref"))
        for name in ("x_ref", "xi_dot_ref", "mu_plan", "wrench_plan"):
            builder.Connect(source.GetOutputPort(name), ctrl.GetInputPort(name))
    if ctrl is not None:
        builder.Connect(plant.get_state_output_port(), ctrl.GetInputPort("plant_state"))
        actuation = ctrl.GetOutputPort("actuation")
        tau_port = ctrl.GetOutputPort("tau")
    command_port = limits = None
    if bodies is not None and np.isfinite(motor_torque_limits(mech)).any():
        limits = motor_torque_limits(mech)
        amp = builder.AddSystem(MotorSaturation(limits))
        builder.Connect(actuation, amp.GetInputPort("command"))
        command_port, actuation = actuation, amp.GetOutputPort("actuation")
    builder.Connect(actuation, plant.get_actuation_input_port())
    loggers = {}
    if log_steps:
        from pydrake.systems.primitives import LogVectorOutput

        ports = {"plant_state": plant.get_state_output_port(), "tau": tau_port}
        ports["actuation"] = actuation
        if controller == "computed-torque":
            ports["a_cmd"] = ctrl.GetOutputPort("a_cmd")
        if gear is not None:
            ports["tau_friction"] = gear.GetOutputPort("tau_friction")
        for name, port in ports.items():
            loggers[name] = LogVectorOutput(port, builder)  # per step: at every step's end
            loggers[name].set_name(f"log_{name}")
    wrench_port = None
    if plan.wrench is not None or disturbance is not None:
        body = plant.GetBodyByName(ModelNames(mech.n).platform).index()
        wrench = builder.AddSystem(PlatformWrenchSource(body, float(plan.t[0]), disturbance))
        builder.Connect(source.GetOutputPort("wrench_plan"), wrench.GetInputPort("wrench_plan"))
        builder.Connect(
            wrench.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port()
        )
        wrench_port = wrench.GetOutputPort("wrench")
    diagram = builder.Build()
    diagram.set_name(f"{mech.name}_{controller}")

    simulator = Simulator(diagram)
    pc = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    q0, v0 = smap.assembled_state(mech, plan.x[0] + offset, plan.xi[0])
    plant.SetPositions(pc, q0)
    plant.SetVelocities(pc, v0)
    backlash = None
    if bodies is not None:
        set_rotor_rates(plant, pc, bodies)
        root = simulator.get_mutable_context()
        tau0 = tau_port.Eval(tau_port.get_system().GetMyContextFromRoot(root))
        set_loaded_start(plant, pc, bodies, np.array(tau0), plan.tau)
        backlash = BacklashSummary(
            geared=np.array([c.drive is not None for c in mech.chains]),
            impact_steps=impact_window_steps(mech, plan.h),
            h=plan.h,
        )
    log = RunLog(
        plan, smap.nq, stream=stream, keep_series=keep_series, replay_stride=replay_stride,
        backlash=backlash,
    )  # fmt: skip
    measurements = StepMeasurements(plant, mech, kin, reactions=cross_check)
    monitor = RunMonitor(
        plant, measurements, log, wrench_port=wrench_port, cond_limit=cond_limit,
        label=controller, progress=progress, tau_port=tau_port, drives=bodies, gear=gear,
        divergence=ctrl is not None and bodies is not None, command_port=command_port,
        limits=limits,
    )  # fmt: skip
    simulator.set_monitor(monitor)
    return SimulationSetup(
        mech=mech,
        plan=plan,
        controller=controller,
        diagram=diagram,
        simulator=simulator,
        plant=plant,
        controller_system=ctrl,
        smap=smap,
        kinematics=kin,
        cross_check=cross_check,
        log=log,
        monitor=monitor,
        drives=bodies,
        gear=gear,
        loggers=loggers,
    )


#: A control period must be this close (in steps) to a whole number of plant steps.
CONTROL_PERIOD_RTOL = 1e-9


def hold_steps(control_period: float | None, h: float) -> int:
    """The plant steps per control period (1 for None).

    Raises:
        SimulationError: the period is not a positive whole multiple of h.
    """
    if control_period is None:
        return 1
    r = float(control_period) / h
    m = int(round(r))
    if not (m >= 1 and abs(r - m) <= CONTROL_PERIOD_RTOL * max(r, 1.0)):
        raise SimulationError(
            f"--control-period {control_period!r} s must be a whole multiple (>= 1) of the "
            f"time step {h:g} s"
        )
    return m


def impact_window_steps(mech: Mechanism, h: float) -> np.ndarray:
    """Per chain, one period 2 pi / omega of its mesh mode in steps (0 for a direct drive)."""
    from rrr_drake.simulation.gear_mesh import mesh_frequency

    out = np.zeros(mech.n, dtype=int)
    for i, c in enumerate(mech.chains):
        if c.drive is not None:
            w = mesh_frequency(c.drive, float(mech.I1_proximal[i]))
            out[i] = int(np.ceil(2 * np.pi / w / h))
    return out
