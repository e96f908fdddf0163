"""Platform trajectories as sampled arrays: t, x, xdot (= xi_p), xddot, optional wrench.

Presets (all analytic, so they can also be evaluated at any time with :meth:`Trajectory.at`):

* ``paper``: Gao & Zhang (2014) Sec. 3.1: constant acceleration 98 m/s^2 (10 g) along +x from
  rest at the origin for 0.04 s. The paper says the platform reaches (80 mm, 0); a constant
  10 g from rest covers 0.5 * 98 * 0.04^2 = 78.4 mm, which the paper rounds to 80 mm.
* ``preload``: a rest-to-rest quintic move from (0, 0) to (80 mm, 0) in 6 s (the slow case of
  the paper's Sec. 3.2, Fig. 4-5, whose duration the text does not give).
* ``circle``: a circle of radius 30 mm about the origin in 2 s with the platform rotating
  phi = 0.3 sin(2 pi t / 2 s) rad.

CSV files: header ``t,x,y,phi,vx,vy,omega,ax,ay,alpha`` and optional ``fx,fy,mz``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rrr_drake.errors import TrajectoryError

CSV_COLUMNS = ("t", "x", "y", "phi", "vx", "vy", "omega", "ax", "ay", "alpha")
WRENCH_COLUMNS = ("fx", "fy", "mz")
PRESETS = ("paper", "preload", "circle")

#: The paper's acceleration, m/s^2 (98,000 mm/s^2, Sec. 3.1) and duration, s.
PAPER_ACCELERATION = 98.0
PAPER_DURATION = 0.04

Evaluator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Trajectory:
    """A sampled platform trajectory.

    Attributes:
        t: sample times, (N,), strictly increasing, s.
        x: poses (x, y, phi), (N, 3).
        xi: twists (v_x, v_y, omega) of O', (N, 3).
        xi_dot: accelerations (a_x, a_y, alpha), (N, 3).
        wrench: external wrench on the platform at O', world frame, (N, 3), or None.
        name: a label.
        evaluator: for analytic trajectories, t -> (x, xi, xi_dot) at any times.
    """

    t: np.ndarray
    x: np.ndarray
    xi: np.ndarray
    xi_dot: np.ndarray
    wrench: np.ndarray | None = None
    name: str = "trajectory"
    evaluator: Evaluator | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        N = self.t.shape[0]
        for key in ("x", "xi", "xi_dot") + (("wrench",) if self.wrench is not None else ()):
            a = getattr(self, key)
            if a.shape != (N, 3):
                raise TrajectoryError(f"{self.name}: {key} has shape {a.shape}, expected ({N}, 3)")
        if N < 1:
            raise TrajectoryError(f"{self.name}: no samples")
        dt = np.diff(self.t)
        if np.any(~(dt > 0)):
            k = int(np.argmax(~(dt > 0))) + 1
            raise TrajectoryError(
                f"{self.name}: times must be strictly increasing; sample {k} has t = "
                f"{self.t[k]:.9g} s after t = {self.t[k - 1]:.9g} s"
            )

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, xi, xi_dot) at arbitrary times (analytic trajectories only)."""
        if self.evaluator is None:
            raise TrajectoryError(
                f"{self.name}: a sampled trajectory cannot be evaluated off its samples"
            )
        return self.evaluator(np.asarray(t, dtype=float))

    def subsample(self, step: int) -> Trajectory:
        """Every ``step``-th sample (the last one always kept)."""
        idx = np.unique(np.r_[np.arange(0, self.n_samples, step), self.n_samples - 1])
        return Trajectory(
            t=self.t[idx],
            x=self.x[idx],
            xi=self.xi[idx],
            xi_dot=self.xi_dot[idx],
            wrench=None if self.wrench is None else self.wrench[idx],
            name=self.name,
            evaluator=self.evaluator,
        )

    def with_wrench(self, wrench: np.ndarray) -> Trajectory:
        w = np.broadcast_to(np.asarray(wrench, dtype=float), self.x.shape).copy()
        return Trajectory(self.t, self.x, self.xi, self.xi_dot, w, self.name, self.evaluator)


def _from_evaluator(name: str, fn: Evaluator, t: np.ndarray) -> Trajectory:
    x, xi, xi_dot = fn(t)
    return Trajectory(t=t, x=x, xi=xi, xi_dot=xi_dot, name=name, evaluator=fn)


def constant_acceleration(
    *,
    acceleration: tuple[float, float, float] = (PAPER_ACCELERATION, 0.0, 0.0),
    duration: float = PAPER_DURATION,
    n_samples: int = 401,
    start=(0.0, 0.0, 0.0),
    name: str = "paper",
) -> Trajectory:
    """Constant acceleration from rest at ``start``: the paper's 10 g move by default."""
    if not duration > 0 or n_samples < 2:
        raise TrajectoryError(f"{name}: need duration > 0 and n_samples >= 2")
    acc = np.asarray(acceleration, dtype=float)
    x0 = np.asarray(start, dtype=float)

    def fn(t):
        t = np.asarray(t, dtype=float)[:, None]
        return x0 + 0.5 * acc * t**2, acc * t, np.broadcast_to(acc, (t.shape[0], 3)).copy()

    return _from_evaluator(name, fn, np.linspace(0.0, duration, n_samples))


def point_to_point(
    *,
    start=(0.0, 0.0, 0.0),
    end=(0.08, 0.0, 0.0),
    duration: float = 6.0,
    n_samples: int = 601,
    name: str = "preload",
) -> Trajectory:
    """Rest-to-rest quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 from ``start`` to ``end``."""
    if not duration > 0 or n_samples < 2:
        raise TrajectoryError(f"{name}: need duration > 0 and n_samples >= 2")
    x0, x1 = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    d = x1 - x0

    def fn(t):
        tau = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)[:, None]
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
        return x0 + s * d, ds * d, dds * d

    return _from_evaluator(name, fn, np.linspace(0.0, duration, n_samples))


def circle(
    *,
    radius: float = 0.03,
    period: float = 2.0,
    phi_amplitude: float = 0.3,
    center=(0.0, 0.0),
    n_samples: int = 401,
    name: str = "circle",
) -> Trajectory:
    """One turn of a circle about ``center`` with the platform rotating phi = A sin(w t)."""
    if not period > 0 or n_samples < 2:
        raise TrajectoryError(f"{name}: need period > 0 and n_samples >= 2")
    w = 2 * np.pi / period
    cx, cy = center

    def fn(t):
        t = np.asarray(t, dtype=float)
        c, s = np.cos(w * t), np.sin(w * t)
        x = np.stack((cx + radius * c, cy + radius * s, phi_amplitude * s), -1)
        xi = np.stack((-radius * w * s, radius * w * c, phi_amplitude * w * c), -1)
        xi_dot = np.stack((-radius * w**2 * c, -radius * w**2 * s, -phi_amplitude * w**2 * s), -1)
        return x, xi, xi_dot

    return _from_evaluator(name, fn, np.linspace(0.0, period, n_samples))


def preset(name: str, **kwargs) -> Trajectory:
    """A built-in trajectory by name (``paper``, ``preload``, ``circle``)."""
    if name == "paper":
        return constant_acceleration(**kwargs)
    if name == "preload":
        return point_to_point(**kwargs)
    if name == "circle":
        return circle(**kwargs)
    raise TrajectoryError(f"unknown trajectory preset {name!r} (presets: {', '.join(PRESETS)})")


def parse_trajectory_csv(text: str, *, source: str = "<csv>") -> Trajectory:
    """Parse a trajectory CSV (see the module docstring for the columns).

    Raises:
        TrajectoryError: missing columns, non-numeric or non-finite values, or times that are
            not strictly increasing, naming the row (1 = first data row) and column.
    """
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise TrajectoryError(f"{source}: empty file") from None
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise TrajectoryError(f"{source}: missing column(s) {', '.join(missing)} in the header")
    has_w = [c in header for c in WRENCH_COLUMNS]
    if any(has_w) and not all(has_w):
        raise TrajectoryError(f"{source}: the wrench needs all of fx, fy, mz, or none")
    cols = list(CSV_COLUMNS) + (list(WRENCH_COLUMNS) if all(has_w) else [])
    idx = [header.index(c) for c in cols]
    rows = []
    row_numbers = []  # the row number of each kept row, as in the other messages
    for r, row in enumerate(reader, start=1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise TrajectoryError(
                f"{source}: row {r} has {len(row)} fields, the header has {len(header)}"
            )
        vals = []
        for c, j in zip(cols, idx):
            try:
                v = float(row[j])
            except ValueError:
                raise TrajectoryError(
                    f"{source}: row {r}, column {c}: not a number: {row[j]!r}"
                ) from None
            if not np.isfinite(v):
                raise TrajectoryError(f"{source}: row {r}, column {c}: non-finite value {row[j]!r}")
            vals.append(v)
        rows.append(vals)
        row_numbers.append(r)
    if not rows:
        raise TrajectoryError(f"{source}: no data rows")
    a = np.array(rows)
    t = a[:, 0]
    dt = np.diff(t)
    if np.any(~(dt > 0)):
        j = int(np.argmax(~(dt > 0))) + 1
        what = "repeated" if dt[j - 1] == 0 else "decreasing"
        raise TrajectoryError(
            f"{source}: row {row_numbers[j]}: time {t[j]:.9g} s is {what} (times must be "
            "strictly increasing)"
        )
    return Trajectory(
        t=t,
        x=a[:, 1:4],
        xi=a[:, 4:7],
        xi_dot=a[:, 7:10],
        wrench=a[:, 10:13] if a.shape[1] > 10 else None,
        name=Path(source).stem,
    )


def load_trajectory(spec: str | Path) -> Trajectory:
    """A preset name or a CSV path."""
    spec = str(spec)
    if spec in PRESETS:
        return preset(spec)
    path = Path(spec)
    if not path.exists():
        raise TrajectoryError(
            f"{spec}: no such trajectory file or preset (presets: {', '.join(PRESETS)})"
        )
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryError(f"{spec}: cannot read: {exc}") from None
    return parse_trajectory_csv(text, source=spec)


def trajectory_to_csv(traj: Trajectory) -> str:
    """Write a trajectory in the CSV contract format."""
    cols = list(CSV_COLUMNS)
    data = [traj.t[:, None], traj.x, traj.xi, traj.xi_dot]
    if traj.wrench is not None:
        cols += list(WRENCH_COLUMNS)
        data.append(traj.wrench)
    buf = io.StringIO()
    np.savetxt(buf, np.hstack(data), delimiter=",", fmt="%.17g", header=",".join(cols), comments="")
    return buf.getvalue()
