"""Platform trajectories as sampled arrays: t, x, xdot (= xi_p), xddot, optional wrench.

Presets (all analytic, so they can also be evaluated at any time with :meth:`Trajectory.at`):

* ``paper``: Gao & Zhang (2014) Sec. 3.1: constant acceleration 98 m/s^2 (10 g) along +x from
  rest at the origin for 0.04 s. The paper says the platform reaches (80 mm, 0); a constant
  10 g from rest covers 0.5 * 98 * 0.04^2 = 78.4 mm, which the paper rounds to 80 mm.
* ``preload``: a rest-to-rest quintic move from (0, 0) to (80 mm, 0) in 6 s (the slow case of
  the paper's Sec. 3.2, Fig. 4-5, whose duration the text does not give).
* ``circle``: a circle of radius 30 mm about the origin in 2 s with the platform rotating
  phi = 0.3 sin(2 pi t / 2 s) rad.
* ``sway``: one cycle of y(t) = -0.06 sin(2 pi t / 6 s) m with x = phi = 0, 6 s, 601 samples:
  the motion of the paper's Fig. 4-5 reproduction (see :mod:`rrr_drake.studies.figures`). The
  platform passes through home at t = 0, 3 and 6 s.

CSV files: header ``t,x,y,phi,vx,vy,omega,ax,ay,alpha`` and optional ``fx,fy,mz`` (any
order, comma-separated, UTF-8 with or without a byte-order mark). A file whose columns
contradict each other (positions against the integral of the velocities, velocities against
the integral of the accelerations) is refused, see :func:`check_consistency`.
"""

from __future__ import annotations

import csv
import difflib
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rrr_drake.errors import TrajectoryError

CSV_COLUMNS = ("t", "x", "y", "phi", "vx", "vy", "omega", "ax", "ay", "alpha")
WRENCH_COLUMNS = ("fx", "fy", "mz")
PRESETS = ("paper", "preload", "circle", "sway")
ALLOWED_COLUMNS = CSV_COLUMNS + WRENCH_COLUMNS

#: The (value, derivative) column pairs the consistency check integrates.
CONSISTENCY_PAIRS = (
    ("x", "vx"),
    ("y", "vy"),
    ("phi", "omega"),
    ("vx", "ax"),
    ("vy", "ay"),
    ("omega", "alpha"),
)
#: A contradiction between columns (two columns swapped, mm against m, degrees against
#: radians, a flipped sign) is of the order of the motion itself, while columns sampled from
#: one smooth motion disagree only by the trapezoidal rule's error (bounded separately below)
#: and the print precision of the values. 1 % of the motion's extent in that coordinate lies
#: orders of magnitude above the second and below the first, and admits values printed with
#: as few as 4 significant digits.
CONSISTENCY_REL = 1e-2
#: Absolute floor, in the column's unit (m, rad, m/s, rad/s): a coordinate that does not
#: move (y = 0 up to round-off) must not fail on round-off; 1e-12 is below any physical motion.
CONSISTENCY_ABS = 1e-12
#: The trapezoidal rule on [t_k, t_k+1] errs by dt^3 / 12 |f'''| for a smooth f, that is
#: dt^2 T max|f'''| / 12 summed over a run of length T. f''' is estimated from the second
#: divided difference of the derivative column around each interval. That estimate is the
#: mean of f''' over two intervals; a factor 6 makes the bound cover its peak within them and
#: also the worst case of a step in the derivative between two samples (error dt |jump| / 2,
#: where the second difference gives dt |jump| / 12).
TRAPEZOID_SAFETY = 6.0

#: The paper's acceleration, m/s^2 (98,000 mm/s^2, Sec. 3.1) and duration, s.
PAPER_ACCELERATION = 98.0
PAPER_DURATION = 0.04

#: The ``sway`` preset: amplitude (x, y, phi) in m, m, rad, and period, s. A 6 s cycle puts the
#: trough of the preload between the two peaks at t = 3 s, where the paper's Fig. 4 has it.
SWAY_AMPLITUDE = (0.0, -0.06, 0.0)
SWAY_PERIOD = 6.0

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

    def window(self, start: int, stop: int) -> Trajectory:
        """Samples ``start`` to ``stop - 1`` (views, no copy): a block of a long trajectory."""
        sl = slice(start, stop)
        return Trajectory(
            t=self.t[sl],
            x=self.x[sl],
            xi=self.xi[sl],
            xi_dot=self.xi_dot[sl],
            wrench=None if self.wrench is None else self.wrench[sl],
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


def sinusoid(
    *,
    amplitude=SWAY_AMPLITUDE,
    period: float = SWAY_PERIOD,
    center=(0.0, 0.0, 0.0),
    n_samples: int = 601,
    name: str = "sway",
) -> Trajectory:
    """One cycle of x(t) = center + amplitude sin(2 pi t / period), per coordinate (x, y, phi)."""
    if not period > 0 or n_samples < 2:
        raise TrajectoryError(f"{name}: need period > 0 and n_samples >= 2")
    w = 2 * np.pi / period
    a, c = np.asarray(amplitude, dtype=float), np.asarray(center, dtype=float)

    def fn(t):
        t = np.asarray(t, dtype=float)[:, None]
        s, co = np.sin(w * t), np.cos(w * t)
        return c + a * s, a * w * co, -a * w**2 * s

    return _from_evaluator(name, fn, np.linspace(0.0, period, n_samples))


def preset(name: str, **kwargs) -> Trajectory:
    """A built-in trajectory by name (``paper``, ``preload``, ``circle``, ``sway``)."""
    if name == "paper":
        return constant_acceleration(**kwargs)
    if name == "preload":
        return point_to_point(**kwargs)
    if name == "circle":
        return circle(**kwargs)
    if name == "sway":
        return sinusoid(**kwargs)
    raise TrajectoryError(f"unknown trajectory preset {name!r} (presets: {', '.join(PRESETS)})")


def _header_problem(header: list[str]) -> str | None:
    """Why ``header`` is not a trajectory header, or None."""
    seen = set()
    for h in header:
        if h in seen and h:
            return f"column {h!r} appears twice in the header"
        seen.add(h)
    allowed = ", ".join(ALLOWED_COLUMNS)
    if "" in header:
        return "an empty column name in the header (a ',' too many?)"
    unknown = [h for h in header if h not in ALLOWED_COLUMNS]
    if unknown:  # every one named, each with its near miss
        named = []
        for h in unknown:
            if h.lower() in ALLOWED_COLUMNS:
                near = [h.lower()]
            else:
                near = difflib.get_close_matches(h.lower(), ALLOWED_COLUMNS, n=1, cutoff=0.6)
            named.append(f"{h!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
        case = any(h.lower() in ALLOWED_COLUMNS for h in unknown)
        return (
            f"unknown column{'s' if len(unknown) > 1 else ''} {', '.join(named)}"
            + ("; column names are lower case" if case else "")
            + f"; allowed columns: {allowed}"
        )
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        return f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} in the header"
    has_w = [c in header for c in WRENCH_COLUMNS]
    if any(has_w) and not all(has_w):
        return "the wrench needs all of fx, fy, mz, or none"
    return None


#: Rows parsed at a time: numpy's C parser reads a block of lines into one array, so a long
#: file costs its arrays, not a Python object per value (a 1e6-row file: about 80 MB).
PARSE_BLOCK_ROWS = 65_536


def parse_trajectory_csv(
    text: str, *, source: str = "<csv>", check_columns: bool = True
) -> Trajectory:
    """Parse a trajectory CSV (see the module docstring for the columns).

    Args:
        text: the file's text (a leading UTF-8 byte-order mark is ignored).
        source: the name used in messages.
        check_columns: run :func:`check_consistency` on the result.

    Raises:
        TrajectoryError: another separator than ',', unknown, repeated or missing columns,
            non-numeric or non-finite values, times that are not strictly increasing, or
            columns that contradict each other, naming the row (1 = first data row), column
            or sample.
    """
    return _parse_lines(io.StringIO(text), source=source, check_columns=check_columns)


def _parse_block_slowly(lines, first_row, header, cols, idx, source):
    """One block row by row with the csv module: quoted fields, and the message naming the row
    and column of a bad value (the fast path's fallback)."""
    rows = []
    for r, row in enumerate(csv.reader(lines), start=first_row):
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
    return np.array(rows, dtype=float).reshape(-1, len(cols))


def _parse_block(lines, rows, header, cols, idx, source):
    """A block of non-blank data lines, their row numbers ``rows``: an (len(lines), len(cols))
    array."""
    try:
        a = np.loadtxt(lines, delimiter=",", comments=None, dtype=float, ndmin=2)
    except ValueError:
        a = None
    if a is None or a.shape[1] != len(header) or not np.isfinite(a[:, idx]).all():
        # a bad row somewhere (or quoted fields): row by row, naming the first bad one
        return np.concatenate(
            [
                _parse_block_slowly([line], r, header, cols, idx, source)
                for line, r in zip(lines, rows)
            ]
        )
    return a[:, idx]


def _parse_lines(lines, *, source: str, check_columns: bool) -> Trajectory:
    """Parse a trajectory CSV from an iterable of lines, in blocks of PARSE_BLOCK_ROWS."""
    lines = iter(lines)
    first = next(lines, "").removeprefix("\ufeff")
    if not first:
        raise TrajectoryError(f"{source}: empty file")
    for sep, name in ((";", "';'"), ("\t", "a tab")):
        if sep in first and "," not in first:
            raise TrajectoryError(f"{source}: the file uses {name} as separator; expected ','")
    header = [h.strip() for h in next(csv.reader([first]), [])]
    problem = _header_problem(header)
    if problem:
        raise TrajectoryError(f"{source}: {problem}")
    cols = list(CSV_COLUMNS) + (list(WRENCH_COLUMNS) if WRENCH_COLUMNS[0] in header else [])
    idx = [header.index(c) for c in cols]
    blocks: list[np.ndarray] = []
    row_blocks: list[np.ndarray] = []  # the row number of each kept row, as in the messages
    block: list[str] = []
    rows: list[int] = []

    def flush() -> None:
        if block:
            blocks.append(_parse_block(block, rows, header, cols, idx, source))
            row_blocks.append(np.array(rows))
            block.clear()
            rows.clear()

    for r, line in enumerate(lines, start=1):
        if not line.strip() or not line.strip(", \t\r\n"):
            continue
        block.append(line)
        rows.append(r)
        if len(block) == PARSE_BLOCK_ROWS:
            flush()
    flush()
    if not blocks:
        raise TrajectoryError(f"{source}: no data rows")
    a = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
    blocks.clear()
    row_numbers = np.concatenate(row_blocks)
    t = a[:, 0]
    dt = np.diff(t)
    if np.any(~(dt > 0)):
        j = int(np.argmax(~(dt > 0))) + 1
        what = "repeated" if dt[j - 1] == 0 else "decreasing"
        raise TrajectoryError(
            f"{source}: row {row_numbers[j]}: time {t[j]:.9g} s is {what} (times must be "
            "strictly increasing)"
        )
    # the columns are views of the one parsed array (no second copy of a long file)
    traj = Trajectory(
        t=t,
        x=a[:, 1:4],
        xi=a[:, 4:7],
        xi_dot=a[:, 7:10],
        wrench=a[:, 10:13] if a.shape[1] > 10 else None,
        name=Path(source).stem,
    )
    if check_columns:
        check_consistency(traj, source=source, rows=row_numbers)
    return traj


def trapezoid_error_bound(t: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Bound on the trapezoidal rule's error integrating ``g`` (N,) from t[0] to each t[k].

    Sums ``TRAPEZOID_SAFETY * dt^3 / 12 * |f'''|`` over the intervals, with f''' estimated by
    the second divided difference of ``g``; zero for fewer than 3 samples.
    """
    N = t.shape[0]
    if N < 3:
        return np.zeros(N)
    dt = np.diff(t)
    slope = np.diff(g) / dt
    d2 = np.abs(np.diff(slope)) / (0.5 * (dt[1:] + dt[:-1]))  # ~ |f'''| at nodes 1..N-2
    d2 = np.r_[d2[0], d2, d2[-1]]  # nodes 0..N-1
    f3 = np.maximum(d2[:-1], d2[1:])  # per interval, the larger of its two nodes
    return np.r_[0.0, np.cumsum(TRAPEZOID_SAFETY * dt**3 / 12.0 * f3)]


def check_consistency(
    traj: Trajectory, *, source: str | None = None, rows: Sequence[int] | None = None
) -> None:
    """Check that the positions, velocities and accelerations describe one motion.

    For each pair of :data:`CONSISTENCY_PAIRS`, the value column's change since the first
    sample is compared with the trapezoidal integral of the derivative column, at every
    sample. The tolerance is ``CONSISTENCY_REL`` of the motion's extent in that column plus
    :func:`trapezoid_error_bound` plus ``CONSISTENCY_ABS``. phi is unwrapped first (a file
    may wrap it into (-pi, pi]).

    Args:
        traj: the trajectory.
        source: the name used in messages (default: the trajectory's name).
        rows: the file's row number of each sample, to name it in messages.

    Raises:
        TrajectoryError: naming the column pair, the first sample (and row) out of tolerance
            and the size of the disagreement.
    """
    if traj.n_samples < 2:
        return
    where = source or traj.name
    t = traj.t
    dt = np.diff(t)
    data = {
        "x": traj.x[:, 0],
        "y": traj.x[:, 1],
        "phi": np.unwrap(traj.x[:, 2]),
        "vx": traj.xi[:, 0],
        "vy": traj.xi[:, 1],
        "omega": traj.xi[:, 2],
        "ax": traj.xi_dot[:, 0],
        "ay": traj.xi_dot[:, 1],
        "alpha": traj.xi_dot[:, 2],
    }
    for value, deriv in CONSISTENCY_PAIRS:
        f, g = data[value], data[deriv]
        change = f - f[0]
        integral = np.r_[0.0, np.cumsum(0.5 * (g[1:] + g[:-1]) * dt)]
        extent = max(np.abs(change).max(), np.abs(integral).max())
        tol = CONSISTENCY_REL * extent + trapezoid_error_bound(t, g) + CONSISTENCY_ABS
        gap = np.abs(change - integral)
        bad = gap > tol
        if np.any(bad):
            k = int(np.argmax(bad))
            row = f", row {rows[k]}" if rows is not None else ""
            raise TrajectoryError(
                f"{where}: columns {value} and {deriv} disagree at sample {k}{row} "
                f"(t = {t[k]:.6g} s): {value} changed by {change[k]:.6g} since the first "
                f"sample, the trapezoidal integral of {deriv} is {integral[k]:.6g} "
                f"(difference {gap[k]:.3g}, tolerance {tol[k]:.3g}); "
                "--no-consistency-check skips this check"
            )


def load_trajectory(spec: str | Path, *, check_columns: bool = True) -> Trajectory:
    """A preset name or a CSV path (``check_columns``: see :func:`parse_trajectory_csv`)."""
    spec = str(spec)
    if spec in PRESETS:
        return preset(spec)
    path = Path(spec)
    if not path.exists():
        raise TrajectoryError(
            f"{spec}: no such trajectory file or preset (presets: {', '.join(PRESETS)})"
        )
    try:
        with open(path, encoding="utf-8-sig") as f:
            return _parse_lines(f, source=spec, check_columns=check_columns)
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryError(f"{spec}: cannot read: {exc}") from None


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


#: A step divides a duration when the step count is an integer within this relative error
#: (far above the round-off of T / dt, far below a step that leaves a sample out).
DIVIDES_RTOL = 1e-9


def resample(traj: Trajectory, *, dt: float) -> Trajectory:
    """The trajectory at t0, t0 + dt, ..., t_end.

    Analytic trajectories are evaluated exactly; sampled ones are interpolated with cubic
    Hermite splines (positions with their velocities, velocities with their accelerations,
    so the columns stay consistent), accelerations and the wrench linearly.

    Raises:
        TrajectoryError: ``dt`` is not positive or does not divide the duration (the message
            names the nearest steps that do).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise TrajectoryError(f"{traj.name}: the step must be a positive number of s, got {dt!r}")
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    T = t1 - t0
    if T <= 0:
        raise TrajectoryError(f"{traj.name}: a single sample cannot be resampled")
    n = round(T / dt)
    if n < 1 or abs(n * dt - T) > DIVIDES_RTOL * T:
        lo, hi = max(int(np.floor(T / dt)), 1), int(np.ceil(T / dt))
        near = sorted({T / hi, T / lo})
        raise TrajectoryError(
            f"{traj.name}: step {dt:g} s does not divide the duration {T:.9g} s; nearest steps "
            f"that do: {' and '.join(f'{v:.9g} s' for v in near)}"
        )
    t = t0 + np.arange(n + 1) * (T / n)
    t[-1] = t1
    if traj.evaluator is not None:
        x, xi, xi_dot = traj.at(t)
    else:
        from scipy.interpolate import CubicHermiteSpline

        pose = traj.x.copy()
        pose[:, 2] = np.unwrap(pose[:, 2])
        x = CubicHermiteSpline(traj.t, pose, traj.xi, axis=0)(t)
        xi = CubicHermiteSpline(traj.t, traj.xi, traj.xi_dot, axis=0)(t)
        xi_dot = np.stack([np.interp(t, traj.t, traj.xi_dot[:, j]) for j in range(3)], -1)
    wrench = None
    if traj.wrench is not None:
        wrench = np.stack([np.interp(t, traj.t, traj.wrench[:, j]) for j in range(3)], -1)
    return Trajectory(t, x, xi, xi_dot, wrench, traj.name, traj.evaluator)
