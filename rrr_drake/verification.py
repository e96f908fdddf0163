"""The verification suite: the paper's screw formulation held against the Drake reference.

A case is a TOML file (``verify/cases/*.toml``): a mechanism, a trajectory (a preset with its
parameters, a CSV file, or a single pose), an optional gravity override and constant external
wrench, and expectations. For every sample of every case it compares

* ``J``: the screw Jacobian (Eq. 4-8) with Drake's actuated rows of the velocity map;
* ``b``: the screw/virtual-work wrench (Eq. 9-16) with Drake's V^T tau_tree;
* ``tau``: the min-norm torques of both;
* ``loop-pos``, ``loop-vel``, ``loop-acc``: the loop residuals of the Drake reference;
* ``force-balance``: tau_tree - B tau - A^T lambda, the generalized-force equation;
* ``energy``: motor power sum(tau_i thetadot_i) against dT/dt - P_gravity - P_external, with T
  from Drake's CalcKineticEnergy and dT/dt by central differences of the analytic trajectory;
* ``cond`` (cases with ``expect_singular``): the conditioning, reported, not hidden.

Case file keys::

    name = "4rrr-paper"                   # default: the file name
    description = "..."
    mechanism = "4rrr"                    # preset, or a path (relative to the case file, then
                                          # to the repository root)
    gravity = [0.0, -9.81]                # optional: replaces the mechanism's gravity
    wrench = [2.0, -1.0, 0.1]             # optional: constant external wrench at O', world
    expect_singular = true                # optional, with expect_cond_min = 1000.0
    quick_samples = 41                    # optional: samples kept by --quick
    [trajectory]                          # either a preset with its keyword parameters ...
    preset = "circle"
    period = 0.5
    # csv = "path/to/file.csv"            # ... or a CSV (no energy check: it needs .at)
    [pose]                                # ... or a single pose instead of [trajectory]
    x = [0.0, 0.0, -0.82]
    xi = [0.05, -0.02, 0.3]               # default zero
    xi_dot = [1.0, 0.5, -2.0]             # default zero
    time_scale = 0.01                     # s: the finite-difference step is a fraction of it
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from rrr_drake.checks import CheckResult, compare
from rrr_drake.errors import InputError, RRRError
from rrr_drake.kinematics import DEFAULT_COND_LIMIT, perp, platform_points
from rrr_drake.mechanism import PRESETS as MECHANISM_PRESETS
from rrr_drake.mechanism import Mechanism, load_mechanism
from rrr_drake.progress import Progress
from rrr_drake.trajectory import Trajectory, load_trajectory
from rrr_drake.trajectory import preset as trajectory_preset

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Repository root (the suite's files live in ``verify/`` beside the package).
REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CASES_DIR = REPO_ROOT / "verify" / "cases"

# ------------------------------------------------------------------------ tolerances
# All relative errors are per sample: error / (largest magnitude of the Drake value in that
# sample), the scale floored at REL_FLOOR times the case's peak so that samples at rest (where
# both formulations give an exact zero) do not divide by zero.

#: Floor of the per-sample scale, as a fraction of the case's peak magnitude.
REL_FLOOR = 1.0e-6
#: J: two closed forms of the same rational function of the pose, each a handful of flops
#: from the IK angles; measured <= 1.2e-15 (a few eps) on every case. 1e-12 (~4500 eps) leaves
#: room for the amplification near a serial singularity and is 1000x tighter than the
#: project's goal of about 1e-9.
J_TOL = 1.0e-12
#: b: Newton-Euler + virtual work against Drake's recursive Newton-Euler and V^T projection;
#: measured <= 5e-15, same margin as J.
B_TOL = 1.0e-12
#: tau = (J^T)^+ b amplifies the J and b errors by up to cond(J); the id command stops at
#: cond(J) = 1e4, and 1e4 x ~1e-14 gives 1e-10. Measured ~1e-15 at cond ~20, 2e-14 at the
#: near-singular pose (cond ~4e3).
TAU_TOL = 1.0e-10
#: Loop gap |p_W(tip of link i2) - p_W(C_i)| over the longest link: IK closes the loop
#: exactly, Drake's pose composition leaves rounding (~1e-15 relative); 1e-13 ~ 500 eps.
LOOP_POSITION_TOL = 1.0e-13
#: |A v| and |A vdot + Adot v| over the case's peak speed / acceleration of the points C_i:
#: residuals of a direct solve of the chain block of A, rounding only (measured <= 6e-16).
LOOP_VELOCITY_TOL = 1.0e-12
LOOP_ACCELERATION_TOL = 1.0e-12
#: tau_tree - B tau - A^T lambda over the case's peak |tau_tree|: the platform rows are
#: J^T tau = b with the min-norm torques (rounding x cond(J)), the chain rows the lambda solve;
#: measured <= 2e-14, 1e-12 covers cond(J) up to ~1e3 more than the suite's worst.
FORCE_BALANCE_TOL = 1.0e-12
#: Central-difference step of dT/dt, as a fraction of the case's time scale (duration).
ENERGY_FD_STEP = 1.0e-4
#: Energy balance over the case's peak power term. dT/dt is the 5-point central difference
#: (error h^4 T^(5) / 30): with h = 1e-4 of the duration and the few harmonics of these smooth
#: trajectories, T^(5) ~ (2 pi k / duration)^4 T', k <~ 4, gives ~1e-11 of the peak power;
#: rounding adds ~eps T / h ~ 1e-12. Measured <= 5e-11 (the preload quintic, whose clipped ends
#: are only C^3); 1e-9 leaves a factor 20. Each row's note gives a Richardson estimate of the
#: FD error actually reached (D5(2h) against D5(h)).
ENERGY_TOL = 1.0e-9
#: Samples kept per case by ``--quick`` unless the case sets ``quick_samples``.
QUICK_MAX_SAMPLES = 41
#: A case with expect_singular and no expect_cond_min must reach at least this cond(J).
DEFAULT_EXPECT_COND_MIN = 1.0e3

TOLERANCES = {
    "J": J_TOL,
    "b": B_TOL,
    "tau": TAU_TOL,
    "loop-pos": LOOP_POSITION_TOL,
    "loop-vel": LOOP_VELOCITY_TOL,
    "loop-acc": LOOP_ACCELERATION_TOL,
    "force-balance": FORCE_BALANCE_TOL,
    "energy": ENERGY_TOL,
    "energy_fd_step_fraction": ENERGY_FD_STEP,
    "rel_floor_fraction": REL_FLOOR,
    "cond_limit": DEFAULT_COND_LIMIT,
}

#: One line per tolerance, printed under the table.
TOLERANCE_NOTES = (
    f"J, b: {J_TOL:.0e} relative per sample (measured errors are a few eps; the project asks "
    "for about 1e-9 or better)",
    f"tau: {TAU_TOL:.0e} (min-norm torques amplify J and b errors by up to cond(J))",
    f"loop-pos: {LOOP_POSITION_TOL:.0e} of the longest link; loop-vel, loop-acc: "
    f"{LOOP_VELOCITY_TOL:.0e} of the peak speed / acceleration of the points C_i",
    f"force-balance: {FORCE_BALANCE_TOL:.0e} of the peak generalized force",
    f"energy: {ENERGY_TOL:.0e} of the peak power term (5-point central difference of Drake's "
    f"T, h = {ENERGY_FD_STEP:.0e} x duration: truncation ~1e-11, rounding ~1e-12)",
    f"relative errors are per sample, the scale floored at {REL_FLOOR:.0e} x the case's peak",
)


class CaseError(InputError):
    """A verification case file is malformed."""


# ------------------------------------------------------------------------ cases

_CASE_KEYS = {
    "name",
    "description",
    "mechanism",
    "gravity",
    "wrench",
    "trajectory",
    "pose",
    "expect_singular",
    "expect_cond_min",
    "quick_samples",
}
_POSE_KEYS = {"x", "xi", "xi_dot", "time_scale"}


@dataclass(frozen=True)
class Case:
    """One verification case, loaded and resolved.

    Attributes:
        name, description: labels.
        mechanism: the mechanism (gravity override applied).
        trajectory: the full trajectory (wrench applied).
        time_scale: s; the energy check's finite-difference step is ENERGY_FD_STEP times this.
        expect_singular: the case sits near a singularity on purpose (adds a ``cond`` row).
        expect_cond_min: the cond(J) that such a case must reach.
        quick_samples: samples kept in quick mode.
        source: the case file.
        mechanism_spec, trajectory_spec: what the file said (for the report).
    """

    name: str
    description: str
    mechanism: Mechanism
    trajectory: Trajectory
    time_scale: float
    expect_singular: bool = False
    expect_cond_min: float = DEFAULT_EXPECT_COND_MIN
    quick_samples: int = QUICK_MAX_SAMPLES
    source: str = "<memory>"
    mechanism_spec: str = ""
    trajectory_spec: str = ""

    def __post_init__(self) -> None:
        if not (self.time_scale > 0 and math.isfinite(self.time_scale)):
            raise CaseError(f"{self.source}: time_scale must be positive, got {self.time_scale}")
        if self.quick_samples < 1:
            raise CaseError(f"{self.source}: quick_samples must be >= 1")

    def sampled(self, max_samples: int | None) -> Trajectory:
        """The trajectory, subsampled evenly to at most ``max_samples`` (ends kept)."""
        traj = self.trajectory
        if max_samples is None or traj.n_samples <= max_samples:
            return traj
        step = math.ceil((traj.n_samples - 1) / max(max_samples - 1, 1))
        return traj.subsample(step)


def _resolve(spec: str, base: Path) -> Path:
    for root in (base, REPO_ROOT):
        p = (root / spec).resolve()
        if p.exists():
            return p
    return (base / spec).resolve()


def _vector(value: Any, n: int, where: str) -> np.ndarray:
    ok = isinstance(value, list) and len(value) == n
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if not ok or not all(math.isfinite(float(v)) for v in value):
        raise CaseError(f"{where}: expected an array of {n} finite numbers, got {value!r}")
    return np.array(value, dtype=float)


def _pose_trajectory(x0: np.ndarray, xi0: np.ndarray, a0: np.ndarray, name: str) -> Trajectory:
    """One sample at t = 0 of the motion x0 + xi0 t + a0 t^2 / 2 (so ``.at`` works)."""

    def fn(t):
        t = np.asarray(t, dtype=float)[:, None]
        return (
            x0 + xi0 * t + 0.5 * a0 * t**2,
            xi0 + a0 * t,
            np.broadcast_to(a0, (t.shape[0], 3)).copy(),
        )

    x, xi, xi_dot = fn(np.zeros(1))
    return Trajectory(t=np.zeros(1), x=x, xi=xi, xi_dot=xi_dot, name=name, evaluator=fn)


def case_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Case:
    """Build a :class:`Case` from a parsed case file.

    Raises:
        CaseError: unknown or missing keys, wrong types; MechanismError / TrajectoryError
            from the mechanism and trajectory they name.
    """
    unknown = sorted(set(data) - _CASE_KEYS)
    if unknown:
        raise CaseError(
            f"{source}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(_CASE_KEYS))})"
        )
    base = Path(source).parent if source not in ("<dict>", "<memory>") else Path.cwd()
    name = data.get("name", Path(source).stem)
    description = data.get("description", "")
    for key, v in (("name", name), ("description", description)):
        if not isinstance(v, str):
            raise CaseError(f"{source}: {key}: expected a string, got {type(v).__name__}")
    if "mechanism" not in data or not isinstance(data["mechanism"], str):
        raise CaseError(f"{source}: mechanism: expected a preset name or a path string")
    mech_spec = data["mechanism"]
    mech = load_mechanism(
        mech_spec if mech_spec in MECHANISM_PRESETS else _resolve(mech_spec, base)
    )
    if "gravity" in data:
        g = _vector(data["gravity"], 2, f"{source}: gravity")
        mech = dataclasses.replace(mech, gravity=(float(g[0]), float(g[1])))

    has_traj, has_pose = "trajectory" in data, "pose" in data
    if has_traj == has_pose:
        raise CaseError(f"{source}: give exactly one of [trajectory] and [pose]")
    if has_traj:
        t = data["trajectory"]
        if not isinstance(t, Mapping):
            raise CaseError(f"{source}: trajectory: expected a table")
        if ("preset" in t) == ("csv" in t):
            raise CaseError(f"{source}: trajectory: give exactly one of preset and csv")
        if "csv" in t:
            if len(t) != 1 or not isinstance(t["csv"], str):
                raise CaseError(f"{source}: trajectory: csv takes a path string and no parameters")
            traj_spec = t["csv"]
            traj = load_trajectory(_resolve(traj_spec, base))
        else:
            params = {k: tuple(v) if isinstance(v, list) else v for k, v in t.items()}
            traj_spec = params.pop("preset")
            if not isinstance(traj_spec, str):
                raise CaseError(f"{source}: trajectory.preset: expected a string")
            try:
                traj = trajectory_preset(traj_spec, **params)
            except TypeError as exc:
                raise CaseError(
                    f"{source}: trajectory: bad parameter for {traj_spec}: {exc}"
                ) from None
            if params:
                traj_spec += "(" + ", ".join(f"{k}={v}" for k, v in params.items()) + ")"
        time_scale = float(traj.t[-1] - traj.t[0]) if traj.n_samples > 1 else 1.0
    else:
        p = data["pose"]
        if not isinstance(p, Mapping):
            raise CaseError(f"{source}: pose: expected a table")
        bad = sorted(set(p) - _POSE_KEYS)
        if bad:
            raise CaseError(f"{source}: pose: unknown key {bad[0]!r}")
        if "x" not in p:
            raise CaseError(f"{source}: pose: missing key 'x'")
        x0 = _vector(p["x"], 3, f"{source}: pose.x")
        xi0 = _vector(p.get("xi", [0.0, 0.0, 0.0]), 3, f"{source}: pose.xi")
        a0 = _vector(p.get("xi_dot", [0.0, 0.0, 0.0]), 3, f"{source}: pose.xi_dot")
        time_scale = p.get("time_scale", 1.0)
        if isinstance(time_scale, bool) or not isinstance(time_scale, (int, float)):
            raise CaseError(f"{source}: pose.time_scale: expected a number")
        traj = _pose_trajectory(x0, xi0, a0, name)
        traj_spec = f"pose {tuple(float(v) for v in x0)}"
    if "wrench" in data:
        traj = traj.with_wrench(_vector(data["wrench"], 3, f"{source}: wrench"))

    expect_singular = data.get("expect_singular", False)
    if not isinstance(expect_singular, bool):
        raise CaseError(f"{source}: expect_singular: expected true or false")
    cond_min = data.get("expect_cond_min", DEFAULT_EXPECT_COND_MIN)
    if isinstance(cond_min, bool) or not isinstance(cond_min, (int, float)):
        raise CaseError(f"{source}: expect_cond_min: expected a number")
    quick = data.get("quick_samples", QUICK_MAX_SAMPLES)
    if isinstance(quick, bool) or not isinstance(quick, int) or quick < 1:
        raise CaseError(f"{source}: quick_samples: expected a positive integer, got {quick!r}")
    return Case(
        name=name,
        description=description,
        mechanism=mech,
        trajectory=traj,
        time_scale=float(time_scale),
        expect_singular=expect_singular,
        expect_cond_min=float(cond_min),
        quick_samples=quick,
        source=source,
        mechanism_spec=mech_spec,
        trajectory_spec=traj_spec,
    )


def load_case(path: str | Path) -> Case:
    """Load one case file."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise CaseError(f"{path}: cannot read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: not valid TOML: {exc}") from None
    return case_from_dict(data, source=str(path))


def case_files(paths: Iterable[str | Path] | None = None) -> list[Path]:
    """Case files: every ``*.toml`` of the given directories, plus the given files (sorted)."""
    out: list[Path] = []
    for p in [DEFAULT_CASES_DIR] if paths is None else paths:
        p = Path(p)
        if p.is_dir():
            out += sorted(p.glob("*.toml"))
        elif p.is_file():
            out.append(p)
        else:
            raise CaseError(f"{p}: no such case file or directory")
    if not out:
        raise CaseError(f"no case files (*.toml) in {', '.join(str(p) for p in paths or [])}")
    return out


# ------------------------------------------------------------------------ running a case


@dataclass(frozen=True)
class CaseResult:
    """The checks of one case, and (for suite cases) the time series the report plots.

    Attributes:
        name, mechanism, trajectory, n_samples, description: as in the JSON.
        checks: the check rows.
        kind: ``"suite"`` for a case file, ``"sim_studies"`` for rows from that module.
        t, b_screw, b_drake, tau_screw, tau_drake, cond: per-sample arrays (suite cases only);
            b (N, 3), tau (N, n), cond (N,). Not written to the JSON.
        seconds: wall time of the case.
    """

    name: str
    mechanism: str | None
    trajectory: str | None
    n_samples: int | None
    description: str
    checks: tuple[CheckResult, ...]
    kind: str = "suite"
    t: np.ndarray | None = field(default=None, repr=False)
    b_screw: np.ndarray | None = field(default=None, repr=False)
    b_drake: np.ndarray | None = field(default=None, repr=False)
    tau_screw: np.ndarray | None = field(default=None, repr=False)
    tau_drake: np.ndarray | None = field(default=None, repr=False)
    cond: np.ndarray | None = field(default=None, repr=False)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "mechanism": self.mechanism,
            "trajectory": self.trajectory,
            "n_samples": self.n_samples,
            "description": self.description,
            "checks": [c.to_dict() for c in self.checks],
        }


def _peak(*arrays: np.ndarray) -> float:
    return max(float(np.max(np.abs(a))) if np.size(a) else 0.0 for a in arrays)


def _residual_row(
    case: str, check: str, res: np.ndarray, scale: float, tol: float, note: str
) -> CheckResult:
    """A residual (ideally 0) against a scale: max_abs = max residual, max_rel = / scale."""
    max_abs = float(np.max(res))
    max_rel = max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else math.inf)
    return CheckResult(case, check, max_abs, max_rel, tol, bool(max_rel <= tol), note)


def _point_kinematics(mech: Mechanism, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Speed and acceleration magnitudes of the points C_i from the platform motion, (N, n)."""
    _, r = platform_points(mech, traj.x)  # r = C_i - O' in W
    perp_r = perp(r)
    w, al = traj.xi[:, 2, None, None], traj.xi_dot[:, 2, None, None]
    v = traj.xi[:, None, :2] + w * perp_r
    a = traj.xi_dot[:, None, :2] + al * perp_r - w**2 * r
    return np.linalg.norm(v, axis=2), np.linalg.norm(a, axis=2)


def run_case(
    case: Case, *, max_samples: int | None = None, references: dict | None = None
) -> CaseResult:
    """Run every check of one case.

    Args:
        max_samples: subsample the trajectory to at most this many samples (None: all).
        references: a cache {mechanism: DrakeReference} shared between cases.

    Raises:
        RRRError: the case cannot be evaluated (unreachable pose, model error, ...).
    """
    from rrr_drake.drake_reference import DrakeReference
    from rrr_drake.drive import has_drives, rotor_wrench
    from rrr_drake.screw import inverse_dynamics, min_norm_torques

    t0 = time.perf_counter()
    mech, traj, name = case.mechanism, case.sampled(max_samples), case.name
    refs = {} if references is None else references
    ref = refs.get(mech)
    if ref is None:
        ref = refs[mech] = DrakeReference(mech)

    dyn = inverse_dynamics(mech, traj.x, traj.xi, traj.xi_dot, traj.wrench, t=traj.t)
    b_s = dyn.b  # with drives, plus the rotors' reflected inertia that Drake's model carries:
    if has_drives(mech):
        b_s = dyn.b + rotor_wrench(mech, dyn.J, dyn.theta_ddot)
    tau_s = min_norm_torques(dyn.J, b_s)
    dr = ref.solve_trajectory(traj)
    rows: list[CheckResult] = []

    worst_cond = float(np.max(dr.cond))
    rows.append(
        compare(
            name,
            "J",
            dyn.J,
            dr.J,
            tol=J_TOL,
            scale=REL_FLOOR * _peak(dr.J),
            note=f"screw J (Eq. 4-8) vs Drake B^T V; worst cond(J) = {worst_cond:.3g}",
        )
    )
    rows.append(
        compare(
            name,
            "b",
            b_s,
            dr.b,
            tol=B_TOL,
            scale=REL_FLOOR * _peak(dr.b),
            note=f"virtual-work b (Eq. 9-16) vs Drake V^T tau_tree; peak |b| = {_peak(dr.b):.4g}",
        )
    )
    rows.append(
        compare(
            name,
            "tau",
            tau_s,
            dr.tau,
            tol=TAU_TOL,
            scale=REL_FLOOR * _peak(dr.tau),
            note=f"min-norm torques, screw vs Drake; peak |tau| = {_peak(dr.tau):.4g} N m",
        )
    )
    L = float(max(np.max(mech.l1), np.max(mech.l2)))
    rows.append(
        _residual_row(
            name,
            "loop-pos",
            dr.loop_position_residual,
            L,
            LOOP_POSITION_TOL,
            f"max |p_W(tip of link i2) - p_W(C_i)| from Drake's poses, m; rel. to {L:g} m",
        )
    )
    v_C, a_C = _point_kinematics(mech, traj)
    rows.append(
        _residual_row(
            name,
            "loop-vel",
            dr.loop_velocity_residual,
            _peak(v_C),
            LOOP_VELOCITY_TOL,
            f"max |A_i v|, m/s; rel. to the peak speed of C_i, {_peak(v_C):.3g} m/s",
        )
    )
    rows.append(
        _residual_row(
            name,
            "loop-acc",
            dr.loop_acceleration_residual,
            _peak(a_C),
            LOOP_ACCELERATION_TOL,
            f"max |A_i vdot + Adot_i v|, m/s^2; rel. to the peak acceleration of C_i, "
            f"{_peak(a_C):.3g} m/s^2",
        )
    )
    rows.append(
        _residual_row(
            name,
            "force-balance",
            dr.force_residual,
            _peak(dr.tau_tree),
            FORCE_BALANCE_TOL,
            "max |tau_tree - B tau - A^T lambda| (N, N m); rel. to the peak |tau_tree|",
        )
    )
    energy = _energy_row(case, traj, ref, tau_s, dyn.theta_dot, dr)
    if energy is not None:
        rows.append(energy)
    if case.expect_singular:
        rows.append(_cond_row(case, dr.cond, rows))
    return CaseResult(
        name=name,
        mechanism=mech.name,
        trajectory=case.trajectory_spec or traj.name,
        n_samples=traj.n_samples,
        description=case.description,
        checks=tuple(rows),
        t=traj.t,
        b_screw=b_s,
        b_drake=dr.b,
        tau_screw=tau_s,
        tau_drake=dr.tau,
        cond=dr.cond,
        seconds=time.perf_counter() - t0,
    )


def _energy_row(case, traj, ref, tau, theta_dot, dr) -> CheckResult | None:
    """Motor power against dT/dt - P_gravity - P_external (None for a sampled trajectory)."""
    if traj.evaluator is None:
        return None
    h = ENERGY_FD_STEP * case.time_scale

    def T_at(dt: float) -> np.ndarray:
        x, xi, _ = traj.at(traj.t + dt)
        return ref.kinetic_energy(x, xi)

    T = {k: T_at(k * h) for k in (-4, -2, -1, 1, 2, 4)}

    def d5(m: int) -> np.ndarray:  # 5-point central difference with step m h, O(h^4)
        return (8.0 * (T[m] - T[-m]) - (T[2 * m] - T[-2 * m])) / (12.0 * m * h)

    dT = d5(1)
    fd_err = np.abs(d5(2) - dT) / 15.0  # Richardson: the O(h^4) error of dT
    P_motor = np.einsum("ni,ni->n", tau, theta_dot)
    expected = dT - dr.gravity_power - dr.external_power
    scale = _peak(dT, dr.gravity_power, dr.external_power)
    row = compare(
        case.name,
        "energy",
        P_motor[:, None],
        expected[:, None],
        tol=ENERGY_TOL,
        scale=scale,
        note="",
    )
    note = (
        f"sum tau_i thetadot_i (screw) vs dT/dt - P_g - P_ext (Drake T, 5-point central "
        f"difference, h = {h:.3g} s); rel. to the peak power {scale:.3g} W; Richardson "
        f"estimate of the FD error {(float(np.max(fd_err)) / scale if scale > 0 else 0.0):.1e}"
    )
    return dataclasses.replace(row, note=note)


def _cond_row(case: Case, cond: np.ndarray, rows: Sequence[CheckResult]) -> CheckResult:
    worst = float(np.max(cond))
    tau_rel = next((r.max_rel for r in rows if r.check == "tau"), math.nan)
    reached = worst >= case.expect_cond_min
    note = (
        f"near-singular pose reported, not hidden: cond(J) = {worst:.3g} "
        f"({'>=' if reached else 'BELOW'} the expected {case.expect_cond_min:.3g}; "
        f"`rrr-drake id` stops above {DEFAULT_COND_LIMIT:.0e}); relative errors grow with "
        f"cond(J): tau agrees to {tau_rel:.1e} here (a few 1e-15 on well-conditioned poses)"
    )
    ratio = worst / DEFAULT_COND_LIMIT
    return CheckResult(case.name, "cond", worst, ratio, 1.0, bool(reached and ratio <= 1.0), note)


# ------------------------------------------------------------------------ the suite


@dataclass(frozen=True)
class VerificationReport:
    """Everything ``rrr-drake verify`` prints and writes."""

    cases: tuple[CaseResult, ...]
    tolerances: dict
    environment: dict

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.cases)

    @property
    def checks(self) -> list[CheckResult]:
        return [r for c in self.cases for r in c.checks]

    def worst(self, check: str) -> CheckResult | None:
        """The row of ``check`` with the largest relative error over all suite cases."""
        rows = [r for c in self.cases if c.kind == "suite" for r in c.checks if r.check == check]
        return max(rows, key=lambda r: r.max_rel) if rows else None

    def to_dict(self) -> dict:
        return {
            "passed": self.passed,
            "cases": [c.to_dict() for c in self.cases],
            "tolerances": dict(self.tolerances),
            "environment": dict(self.environment),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"


def environment() -> dict:
    """Versions (:func:`rrr_drake.bench.versions`) and date of this run."""
    from rrr_drake.bench import versions

    v = versions()
    env = {k: v[k] for k in ("drake", "numpy", "scipy", "python")}  # the JSON's keys, unchanged
    return {**env, "date": datetime.now(timezone.utc).isoformat(timespec="seconds")}


def sim_study_results(quick: bool) -> list[CaseResult]:
    """Rows of ``rrr_drake.sim_studies.verification_checks``, grouped by case (if it exists)."""
    try:
        spec = importlib.util.find_spec("rrr_drake.sim_studies")
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return []
    try:
        module = importlib.import_module("rrr_drake.sim_studies")
        rows = list(module.verification_checks(quick=quick))
    except Exception as exc:  # report a broken study as a failed row, do not hide it
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        rows = [
            CheckResult(
                "sim_studies", "run", math.nan, math.nan, 0.0, False, f"{type(exc).__name__}: {msg}"
            )
        ]
    groups: dict[str, list[CheckResult]] = {}
    for r in rows:
        groups.setdefault(r.case, []).append(r)
    return [
        CaseResult(
            name=case,
            mechanism=None,
            trajectory=None,
            n_samples=None,
            description="simulation study (rrr_drake.sim_studies)",
            checks=tuple(group),
            kind="sim_studies",
        )
        for case, group in groups.items()
    ]


def _merge(results: list[CaseResult], extra: list[CaseResult]) -> list[CaseResult]:
    """Append ``extra`` groups; a group named like a suite case joins that case's rows."""
    index = {c.name: k for k, c in enumerate(results)}
    out = list(results)
    for group in extra:
        if group.name in index:
            k = index[group.name]
            out[k] = dataclasses.replace(out[k], checks=out[k].checks + group.checks)
        else:
            index[group.name] = len(out)
            out.append(group)
    return out


def run_verification(
    case_paths: Iterable[str | Path] | None = None,
    *,
    quick: bool = False,
    progress: bool = True,
    max_samples: int | None = None,
    sim_studies: bool = True,
) -> VerificationReport:
    """Run the suite: every case, then the simulation studies' rows if that module exists.

    Simulation rows are grouped by their ``case``; a group named like a suite case is appended
    to that case's checks, any other becomes an entry of its own (``kind = "sim_studies"``).

    Args:
        case_paths: case files or directories (default ``verify/cases``).
        quick: subsample every case to its ``quick_samples`` and ask the simulation studies
            for their quick variant.
        progress: show a progress bar (on a terminal only).
        max_samples: subsample every case to at most this many samples (overrides ``quick``'s
            per-case count).
        sim_studies: include ``rrr_drake.sim_studies.verification_checks``.

    Raises:
        RRRError: a case file is malformed or a case cannot be evaluated.
    """
    cases = [load_case(p) for p in case_files(case_paths)]
    results: list[CaseResult] = []
    refs: dict = {}
    with Progress(
        len(cases) + int(sim_studies), "verify", enabled=None if progress else False
    ) as bar:
        for case in cases:
            limit = (
                max_samples if max_samples is not None else (case.quick_samples if quick else None)
            )
            try:
                results.append(run_case(case, max_samples=limit, references=refs))
            except RRRError as exc:
                raise type(exc)(f"case {case.name} ({case.source}): {exc}") from None
            bar.update()
        if sim_studies:
            results = _merge(results, sim_study_results(quick))
            bar.update()
    return VerificationReport(
        cases=tuple(results), tolerances=dict(TOLERANCES), environment=environment()
    )


# ------------------------------------------------------------------------ text output


def _num(v: float) -> str:
    return f"{v:10.2e}" if math.isfinite(v) else f"{'n/a' if math.isnan(v) else v:>10}"


def format_table(report: VerificationReport, *, notes: bool = False) -> str:
    """One row per case and check: case, check, max abs, max rel, tol, PASS/FAIL."""
    w = max([len("case")] + [len(c.name) for c in report.cases])
    wc = max([13] + [len(r.check) for r in report.checks])
    lines = [f"{'case':<{w}}  {'check':<{wc}} {'max abs':>10} {'max rel':>10} {'tol':>10}  result"]
    for c in report.cases:
        for r in c.checks:
            lines.append(
                f"{c.name:<{w}}  {r.check:<{wc}} {_num(r.max_abs)} {_num(r.max_rel)} "
                f"{_num(r.tol)}  {'PASS' if r.passed else 'FAIL'}"
            )
            if r.note and (notes or not r.passed or r.check == "cond"):
                lines.append(f"{'':<{w}}    note: {r.note}")
    return "\n".join(lines)


def format_summary(report: VerificationReport) -> str:
    """The J/b agreement statement, the tolerances and the verdict."""
    lines = []
    wj, wb = report.worst("J"), report.worst("b")
    suite = [c for c in report.cases if c.kind == "suite"]
    n_samples = sum(c.n_samples or 0 for c in suite)
    if wj is not None and wb is not None:
        ok = wj.max_rel <= J_TOL and wb.max_rel <= B_TOL
        lines.append(
            f"J and b, screw vs Drake, on every sample of every case ({len(suite)} cases, "
            f"{n_samples} samples): worst relative error J {wj.max_rel:.1e} ({wj.case}), "
            f"b {wb.max_rel:.1e} ({wb.case}); "
            + (
                f"both within {J_TOL:.0e}, i.e. about 1e-9 relative or better, as required."
                if ok
                else "NOT within the tolerance."
            )
        )
    lines.append("tolerances:")
    lines += [f"  {t}" for t in TOLERANCE_NOTES]
    failed = [r for r in report.checks if not r.passed]
    n = len(report.checks)
    lines.append(
        f"verify: {'PASS' if not failed else 'FAIL'} ({len(report.cases)} cases, {n} checks"
        + (f", {len(failed)} failed" if failed else "")
        + ")"
    )
    return "\n".join(lines)
