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

The functions of a whole mechanism's drives (gear ratios, reflected inertia, motor torques,
limits) are in :mod:`rrr_drake.dynamics.drives`.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from rrr_drake.errors import MechanismError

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
