"""Verification cases: the case file format, loading and validation.

A case is a TOML file (``verify/cases/*.toml``): a mechanism, a trajectory (a preset with its
parameters, a CSV file, or a single pose), an optional gravity override and constant external
wrench, and expectations. Case file keys::

    name = "4rrr-paper"                   # default: the file name
    description = "..."
    mechanism = "4rrr"                    # preset, or a path relative to the case file
                                          # ("../mechanisms/x.toml"); a path from the suite's
                                          # root ("verify/mechanisms/x.toml") is also found
    gravity = [0.0, -9.81]                # optional: replaces the mechanism's gravity
    wrench = [2.0, -1.0, 0.1]             # optional: constant external wrench at O', world
    expect_singular = true                # optional, with expect_cond_min = 1000.0
    expect_tau = [1.0, -2.0, 0.5]         # optional: torques derived by hand, N m (one per chain)
    quick_samples = 41                    # optional: samples kept by --quick
    [trajectory]                          # either a preset with its keyword parameters ...
    preset = "circle"
    period = 0.5
    # csv = "path/to/file.csv"            # ... or a CSV (no FD rows: they need .at)
    [pose]                                # ... or a single pose instead of [trajectory]
    x = [0.0, 0.0, -0.82]
    xi = [0.05, -0.02, 0.3]               # default zero
    xi_dot = [1.0, 0.5, -2.0]             # default zero
    time_scale = 0.1                      # s: the finite-difference steps are fractions of it
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import rrr_drake
from rrr_drake.description.mechanism import PRESETS as MECHANISM_PRESETS
from rrr_drake.description.mechanism import Mechanism, load_mechanism, preset_path
from rrr_drake.description.trajectory import Trajectory, load_trajectory
from rrr_drake.description.trajectory import preset as trajectory_preset
from rrr_drake.errors import InputError
from rrr_drake.verification.tolerances import DEFAULT_EXPECT_COND_MIN, QUICK_MAX_SAMPLES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Repository root of a clone (the suite's files live in ``verify/`` beside the package).
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Where an installed (non-editable) package carries a copy of ``verify/``: the wheel's build
#: step (``setup.py``) copies the suite's cases and mechanisms into the package.
INSTALLED_SUITE = Path(rrr_drake.__file__).resolve().parent / "verify"


def suite_root() -> Path:
    """The directory that holds the suite's ``verify/``: the installed package's copy when it
    has one, else the clone's (a source tree or an editable install)."""
    return INSTALLED_SUITE.parent if INSTALLED_SUITE.is_dir() else REPO_ROOT


DEFAULT_CASES_DIR = suite_root() / "verify" / "cases"


class CaseError(InputError):
    """A verification case file is malformed."""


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
    "expect_tau",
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
        time_scale: s; the finite-difference steps of the FD rows and the floors of their and
            the loop residuals' speed / acceleration scales are fractions of it
            (the duration of a trajectory, given for a single pose).
        expect_singular: the case sits near a singularity on purpose (adds a ``cond`` row).
        expect_cond_min: the cond(J) that such a case must reach.
        quick_samples: samples kept in quick mode.
        expect_tau: torques the case file states (derived by hand), N m, (n,); adds a
            ``tau-expected`` row.
        source: the case file.
        mechanism_spec, trajectory_spec: what the file said (for the report).
        mechanism_file: the mechanism's TOML file (a preset's file in the package, or the
            path the case names); the model audit reads it directly.
        gravity_override: the case file's ``gravity`` as written (None without one).
    """

    name: str
    description: str
    mechanism: Mechanism
    trajectory: Trajectory
    time_scale: float
    expect_singular: bool = False
    expect_cond_min: float = DEFAULT_EXPECT_COND_MIN
    quick_samples: int = QUICK_MAX_SAMPLES
    expect_tau: tuple[float, ...] | None = None
    source: str = "<memory>"
    mechanism_spec: str = ""
    trajectory_spec: str = ""
    mechanism_file: Path | None = None
    gravity_override: tuple[float, float] | None = None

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
    """A path of a case file: relative to the file's directory ``base``; failing that, from the
    suite's root (the older form ``verify/mechanisms/x.toml``), wherever the suite lies."""
    for root in (base, suite_root()):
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
    """One sample at t = 0 of the motion x0 + xi0 t + a0 t^2 / 2, defined at every t (so the
    finite differences in time have a short trajectory around the pose)."""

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
    mech_file = preset_path(mech_spec) if mech_spec in MECHANISM_PRESETS else None
    mech = load_mechanism(mech_spec if mech_file else _resolve(mech_spec, base))
    mech_file = mech_file or _resolve(mech_spec, base)
    gravity_override = None
    if "gravity" in data:
        g = _vector(data["gravity"], 2, f"{source}: gravity")
        gravity_override = (float(g[0]), float(g[1]))
        mech = dataclasses.replace(mech, gravity=gravity_override)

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
    expect_tau = None
    if "expect_tau" in data:
        expect_tau = tuple(
            float(v) for v in _vector(data["expect_tau"], mech.n, f"{source}: expect_tau")
        )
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
        expect_tau=expect_tau,
        source=source,
        mechanism_spec=mech_spec,
        trajectory_spec=traj_spec,
        mechanism_file=mech_file,
        gravity_override=gravity_override,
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
        elif p == DEFAULT_CASES_DIR:  # a package built without the suite's files
            raise CaseError(
                f"{p}: no such directory: this installation lacks the verification cases "
                "(verify/cases); reinstall from a clone with `pip install .` (or `-e .`), "
                "or pass --cases FILE"
            )
        else:
            raise CaseError(f"{p}: no such case file or directory")
    if not out:
        raise CaseError(f"no case files (*.toml) in {', '.join(str(p) for p in paths or [])}")
    return out
