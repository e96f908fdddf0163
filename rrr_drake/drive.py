"""Drive trains of the actuated joints: gear ratio, rotor inertia, backlash, mesh, friction.

A chain may carry a :class:`Drive` (``drive = { ... }`` in its ``[[chains]]`` table); a chain
without one is a direct drive (N = 1, no rotor, no play, no friction). Conventions (SI units):

* Output side = the actuated joint at O_i (link i1); motor side = the motor shaft.
  The motor angle is N times the output angle (N = ``gear_ratio`` >= 1).
* ``tau`` (tau_i) is the output-side torque: the torque the tooth contact delivers to link i1.
  It is what the allocation distributes and what the preload's sign constraints apply to.
* ``tau_motor`` is the torque at the motor shaft:

  .. math:: \\tau_{m,i} = \\tau_i / N + I_r N \\ddot\\theta_i
            + c\\,\\tanh(N \\dot\\theta_i / \\omega_s) + d\\,N \\dot\\theta_i

  with theta_i the actuated joint angle, I_r the rotor inertia about the motor shaft, c the
  Coulomb and d the viscous friction at the motor shaft (speed N thetadot_i), omega_s the
  drive's ``stiction_velocity``. One friction law (:func:`friction_at_motor`) serves the
  inverse dynamics, the controllers and the simulated plant: the tanh is a stiction-free
  regularisation of sign(omega) of width omega_s (0 at rest; static friction would be
  anywhere in [-c, c] there).
* The output-equivalent (joint-side) torque of a frictionless drive is
  N tau_motor = tau_i + N^2 I_r thetaddot_i: Drake's reflected inertia N^2 I_r on the joint.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from rrr_drake.errors import MechanismError

if TYPE_CHECKING:  # pragma: no cover
    from rrr_drake.mechanism import Mechanism

#: Keys of a ``drive`` table: (minimum, strict, required, unit). Optional keys take the
#: :class:`Drive` defaults (0; ``stiction_velocity`` :data:`DEFAULT_STICTION_VELOCITY`),
#: except those of :data:`_UNLIMITED` (absent: no limit).
_SPEC: dict[str, tuple[float, bool, bool, str]] = {
    "gear_ratio": (1.0, False, True, "1"),
    "rotor_inertia": (0.0, False, True, "kg m^2"),
    "backlash": (0.0, False, True, "rad"),
    "mesh_stiffness": (0.0, True, True, "N m/rad"),
    "mesh_damping": (0.0, False, False, "N m s/rad"),
    "coulomb": (0.0, False, False, "N m"),
    "viscous": (0.0, False, False, "N m s/rad"),
    "motor_speed_limit": (0.0, True, False, "rad/s"),
    "stiction_velocity": (0.0, True, False, "rad/s"),
}
#: Default width omega_s of the smooth Coulomb law, rad/s at the motor shaft (about 10 rpm,
#: 0.3 % of a 3000 rpm servo motor's rated speed). It is a chosen regularisation, not a
#: catalogue value (datasheets give no Stribeck velocity): wide enough that an explicit step
#: of h <= 1e-4 s stays monotone on the presets' rotors (h c / (omega_s I_r) <= 1/2 needs
#: omega_s >= 0.29 rad/s there), narrow against the motor speeds of the moves (tens to
#: hundreds of rad/s), so the law is the sign law except within a few rpm of a reversal.
DEFAULT_STICTION_VELOCITY = 1.0
#: Optional keys whose absence means "no limit" (None), not 0.
_UNLIMITED = ("motor_speed_limit",)


def _checked(value: Any, where: str, minimum: float, strict: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MechanismError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise MechanismError(f"{where}: expected a finite number, got {value!r}")
    if strict and v <= minimum:
        raise MechanismError(f"{where}: must be > {minimum:g}, got {v:g}")
    if not strict and v < minimum:
        raise MechanismError(f"{where}: must be >= {minimum:g}, got {v:g}")
    return v


@dataclass(frozen=True)
class Drive:
    """The drive train of one actuated joint (a gearmotor).

    Attributes:
        gear_ratio: N >= 1, motor angle / output angle (dimensionless).
        rotor_inertia: I_r >= 0, rotor (and input-stage) inertia about the motor shaft, kg m^2.
        backlash: b >= 0, total angular play at the output, rad (the gap is [-b/2, b/2]).
        mesh_stiffness: k > 0, torsional stiffness of the tooth contact at the output, N m/rad.
        mesh_damping: c >= 0, damping of the tooth contact at the output, N m s/rad.
        coulomb: Coulomb friction torque at the motor shaft, N m (>= 0).
        viscous: viscous friction at the motor shaft, N m s/rad (>= 0), per rad/s of motor speed.
        motor_speed_limit: largest motor-shaft speed N |thetadot|, rad/s (> 0), or None (no
            limit); the time-optimal retiming keeps every motor below it.
        stiction_velocity: omega_s > 0, the width of the smooth Coulomb law
            c tanh(omega / omega_s), rad/s at the motor shaft
            (default :data:`DEFAULT_STICTION_VELOCITY`).
    """

    gear_ratio: float
    rotor_inertia: float
    backlash: float
    mesh_stiffness: float
    mesh_damping: float = 0.0
    coulomb: float = 0.0
    viscous: float = 0.0
    stiction_velocity: float = DEFAULT_STICTION_VELOCITY
    motor_speed_limit: float | None = None

    def __post_init__(self) -> None:
        for key, (minimum, strict, _, _) in _SPEC.items():
            if key in _UNLIMITED and getattr(self, key) is None:
                continue
            _checked(getattr(self, key), f"drive.{key}", minimum, strict)

    @property
    def reflected_inertia(self) -> float:
        """N^2 I_r, the rotor inertia seen at the output, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia

    def to_toml(self) -> str:
        """The inline TOML table (round-trips with :func:`drive_from_dict`)."""
        return (
            "{ "
            + ", ".join(
                f"{f.name} = {float(getattr(self, f.name))!r}"
                for f in fields(self)
                if getattr(self, f.name) is not None
            )
            + " }"
        )


def drive_from_dict(data: Any, where: str) -> Drive:
    """A validated :class:`Drive` from a parsed ``drive`` table.

    Args:
        data: the table (a mapping).
        where: the location for messages, e.g. ``"file.toml: chains[2].drive"``.

    Raises:
        MechanismError: one line naming ``where``, the key and what is wrong (an unknown key
            with the closest known one).
    """
    if not isinstance(data, Mapping):
        raise MechanismError(f"{where}: expected an inline table, got {type(data).__name__}")
    for key in data:
        if key not in _SPEC:
            close = difflib.get_close_matches(str(key), list(_SPEC), n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"allowed: {', '.join(_SPEC)}"
            raise MechanismError(f"{where}: unknown key {key!r} ({hint})")
    values = {}
    for key, (minimum, strict, required, unit) in _SPEC.items():
        if key not in data:
            if required:
                raise MechanismError(f"{where}: missing key {key!r} (expected a number, {unit})")
            continue
        values[key] = _checked(data[key], f"{where}.{key}", minimum, strict)
    return Drive(**values)


# --------------------------------------------------------------------------- per-chain arrays


def has_drives(mech: Mechanism) -> bool:
    """Whether any chain carries a drive."""
    return any(c.drive is not None for c in mech.chains)


#: A chain without a drive: N = 1, no rotor, no play, no friction (the mesh is rigid).
_DIRECT = {
    "gear_ratio": 1.0,
    "rotor_inertia": 0.0,
    "backlash": 0.0,
    "mesh_damping": 0.0,
    "coulomb": 0.0,
    "viscous": 0.0,
    "reflected_inertia": 0.0,
    "motor_speed_limit": math.inf,
    "stiction_velocity": DEFAULT_STICTION_VELOCITY,
}


def _column(mech: Mechanism, attr: str) -> np.ndarray:
    """Per-chain drive attribute (n,), the direct-drive value where a chain has no drive."""
    values = [_DIRECT[attr] if c.drive is None else getattr(c.drive, attr) for c in mech.chains]
    return np.array([_DIRECT[attr] if v is None else v for v in values], dtype=float)


def gear_ratios(mech: Mechanism) -> np.ndarray:
    """N per chain, (n,)."""
    return _column(mech, "gear_ratio")


def reflected_inertias(mech: Mechanism) -> np.ndarray:
    """N^2 I_r per chain, (n,), kg m^2 (0 for a direct drive)."""
    return _column(mech, "reflected_inertia")


def motor_speed_limits(mech: Mechanism) -> np.ndarray:
    """Per-motor shaft speed limit N |thetadot|, rad/s, inf where none is given, (n,)."""
    return _column(mech, "motor_speed_limit")


def motor_torque_limits(mech: Mechanism) -> np.ndarray:
    """Per-motor shaft torque limit, N m, inf where none is given, (n,)."""
    return np.array(
        [math.inf if c.motor_torque_limit is None else c.motor_torque_limit for c in mech.chains]
    )


# --------------------------------------------------------------------------- inverse dynamics


def friction_at_motor(omega_m, coulomb, viscous, stiction_velocity) -> np.ndarray:
    """The friction torque the motor must overcome, c tanh(omega_m / omega_s) + d omega_m, N m.

    The one friction law of a drive (the plant's rotor feels its negative).

    Args:
        omega_m: motor-shaft speed, rad/s; coulomb c (N m), viscous d (N m s/rad) and
            stiction_velocity omega_s (rad/s): scalars or arrays that broadcast with it.
    """
    omega_m = np.asarray(omega_m, dtype=float)
    return coulomb * np.tanh(omega_m / stiction_velocity) + viscous * omega_m


def motor_torques(
    mech: Mechanism, tau: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> np.ndarray:
    """Motor-shaft torques tau_i / N + I_r N thetaddot_i + friction at N thetadot_i.

    Args:
        tau: output-side torques, (N, n), N m.
        theta_dot, theta_ddot: actuated joint rates (rad/s) and accelerations (rad/s^2), (N, n)
            (the rates drive the friction, :func:`friction_at_motor` at N thetadot_i).

    Returns:
        (N, n) N m.
    """
    N, I_r = _column(mech, "gear_ratio"), _column(mech, "rotor_inertia")
    c, visc = _column(mech, "coulomb"), _column(mech, "viscous")
    w_s = _column(mech, "stiction_velocity")
    theta_dot = np.asarray(theta_dot, dtype=float)
    return (
        np.asarray(tau, dtype=float) / N
        + (I_r * N) * np.asarray(theta_ddot, dtype=float)
        + friction_at_motor(N * theta_dot, c, visc, w_s)
    )


def joint_torques(mech: Mechanism, tau: np.ndarray, theta_ddot: np.ndarray) -> np.ndarray:
    """Output-equivalent torques of frictionless drives, tau_i + N^2 I_r thetaddot_i, (N, n).

    This is what Drake's joint actuator with rotor inertia and gear ratio takes as its input.
    """
    return np.asarray(tau, dtype=float) + reflected_inertias(mech) * np.asarray(theta_ddot)


def rotor_wrench(mech: Mechanism, J: np.ndarray, theta_ddot: np.ndarray) -> np.ndarray:
    """J^T (N^2 I_r thetaddot): the platform wrench at O' that the rotors' inertia adds, (N, 3).

    With it, J^T (tau + N^2 I_r thetaddot) = b + rotor_wrench for any tau with J^T tau = b.
    """
    return np.einsum("kij,ki->kj", np.asarray(J), reflected_inertias(mech) * theta_ddot)


@dataclass(frozen=True)
class MotorTorqueViolations:
    """Where the motor-shaft torque exceeds ``motor_torque_limit``.

    Attributes:
        tau_motor: the motor torques, (N, n), N m.
        limit: per-motor limit, (n,), N m (inf where none).
        mask: (N, n), True where |tau_motor| > limit.
    """

    tau_motor: np.ndarray
    limit: np.ndarray
    mask: np.ndarray

    @property
    def any(self) -> bool:
        return bool(self.mask.any())

    def first(self, t: np.ndarray | None = None) -> str | None:
        """One line naming the first violation (sample, motor, value, limit), or None."""
        if not self.any:
            return None
        k, i = (int(a[0]) for a in np.nonzero(self.mask))
        when = f"sample {k}" if t is None else f"sample {k} (t = {t[k]:.6g} s)"
        return (
            f"motor {i + 1}: |tau_motor| = {abs(self.tau_motor[k, i]):.4g} N m exceeds "
            f"motor_torque_limit {self.limit[i]:.4g} N m at {when}"
        )


def motor_torque_violations(
    mech: Mechanism, tau: np.ndarray, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> MotorTorqueViolations:
    """Check the motor torques of output-side ``tau`` against ``motor_torque_limit``.

    Args:
        tau, theta_dot, theta_ddot: as in :func:`motor_torques`, (N, n).
    """
    tau_m = motor_torques(mech, tau, theta_dot, theta_ddot)
    limit = motor_torque_limits(mech)
    return MotorTorqueViolations(tau_motor=tau_m, limit=limit, mask=np.abs(tau_m) > limit)


def output_torque_bounds(
    mech: Mechanism, theta_dot: np.ndarray, theta_ddot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Output-side bounds (lo, hi), (N, n) N m, equivalent to |tau_motor| <= motor_torque_limit.

    tau_motor is affine in tau_i with slope 1/N > 0, so the motor limit L is the box
    N (-L - r) <= tau_i <= N (L - r), r = the rotor and friction terms (inf where no limit).
    """
    N = gear_ratios(mech)
    r = motor_torques(mech, np.zeros_like(theta_dot, dtype=float), theta_dot, theta_ddot)
    L = motor_torque_limits(mech)
    return N * (-L - r), N * (L - r)


def drake_actuated_accelerations(ref, result) -> np.ndarray:
    """Actuated joint accelerations (N, n) from a Drake reference solve (its own vdot).

    Args:
        ref: a :class:`~rrr_drake.drake_reference.DrakeReference`.
        result: its :class:`~rrr_drake.drake_reference.DrakeIDResult`.
    """
    idx = [
        ref.plant.GetJointByName(ref.names.joint(i, 1), ref.model).velocity_start()
        for i in range(1, ref.mech.n + 1)
    ]
    return result.vdot[:, idx]


def without_drives(mech: Mechanism) -> Mechanism:
    """``mech`` with every chain a direct drive (the links and platform alone)."""
    from dataclasses import replace

    return replace(mech, chains=tuple(replace(c, drive=None) for c in mech.chains))
