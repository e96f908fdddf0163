"""The run log: one row per step, streamed to the CSV as the run goes, and the run's result.

Memory is bounded in the length of the run unless the series are asked for: the log keeps
running figures (:class:`RunSummary`) and, for a replay, every ``replay_stride``-th state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rrr_drake.errors import SimulationError
from rrr_drake.simulation.backlash import BacklashSummary
from rrr_drake.simulation.measure import StepMeasurement
from rrr_drake.simulation.plan import Plan

#: CSV number format (12 significant digits).
CSV_FORMAT = "%.12g"


def csv_columns(n: int, *, drives: bool = False) -> list[str]:
    """The ``simulate`` CSV header (a contract): t, the planned and simulated pose, the
    applied torques, the largest loop gap and the preload present (for n > 4 its coordinates
    ``mu_1..mu_{n-3}`` in the null basis); with drives also ``play_1..n``, ``flank_1..n`` and
    ``tau_mesh_1..n``."""
    cols = (
        ["t", "x_ref", "y_ref", "phi_ref", "x", "y", "phi"]
        + [f"tau_{i}" for i in range(1, n + 1)]
        + ["loop_gap"]
        + (["mu"] if n <= 4 else [f"mu_{j}" for j in range(1, n - 2)])
    )
    if drives:
        for name in ("play", "flank", "tau_mesh"):
            cols += [f"{name}_{i}" for i in range(1, n + 1)]
    return cols


@dataclass(frozen=True)
class MeshRow:
    """One step of the drive trains, per chain (n,) each.

    Attributes:
        u_motor: the actuation, motor-shaft torques (tau_i for a direct chain), N m.
        theta_motor: the angles the actuators turn (rotor or joint i1), rad.
        play: delta = theta_r / N - theta_l, rad (0 for a direct chain).
        flank: +1, -1, 0 inside the gap (sign(tau_i) for a direct chain, which has no gap).
        tau_mesh: the torque delivered to link i1 (the applied tau_i for a direct chain), N m.
    """

    u_motor: np.ndarray
    theta_motor: np.ndarray
    play: np.ndarray
    flank: np.ndarray
    tau_mesh: np.ndarray


@dataclass
class RunSummary:
    """Running figures of a run (all that the printed summary and the checks need).

    Position error: |p - p_ref| of O', m; orientation error |phi - phi_ref| (wrapped), rad.
    ``max_reaction_mismatch``: max over steps and motors of |u - tau_reaction|, N m (NaN when
    the reactions were not evaluated); ``mu_reaction_min`` / ``_max``: the range of the preload
    B(x)^T tau_reaction rebuilt from them, N m (NaN likewise, and for n = 3). Energies in J:
    ``motor_work`` = sum u_k . (theta_k+1 - theta_k) (the torques are held over each step),
    ``external_work`` = sum w_k . (x_k+1 - x_k) of the wrench on the platform at O'.
    """

    rows: int = 0
    t_first: float = math.nan
    t_last: float = math.nan
    max_position_error: float = 0.0
    t_max_position_error: float = math.nan
    sum_sq_position_error: float = 0.0
    max_orientation_error: float = 0.0
    max_loop_gap: float = 0.0
    max_cond: float = 0.0
    mu_min: float = math.inf
    mu_max: float = -math.inf
    mu_plan_min: float = math.inf
    mu_plan_max: float = -math.inf
    max_reaction_mismatch: float = math.nan
    max_mu_reaction_mismatch: float = math.nan
    mu_reaction_min: float = math.nan
    mu_reaction_max: float = math.nan
    max_passive_torque: float = math.nan
    motor_work: float = 0.0
    external_work: float = 0.0
    kinetic_first: float = math.nan
    kinetic_last: float = math.nan
    potential_first: float = math.nan
    potential_last: float = math.nan
    backlash: BacklashSummary | None = None

    @property
    def rms_position_error(self) -> float:
        return math.sqrt(self.sum_sq_position_error / self.rows) if self.rows else math.nan


@dataclass(frozen=True)
class Replay:
    """States for a replay: every ``stride``-th row (all rows when the series are kept)."""

    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray


@dataclass(frozen=True)
class SimulationResult:
    """What a run logged. Row k is at trajectory time t[k] = t0 + k h.

    The per-step series are present when the run kept them (``keep_series``, the library
    default), else empty arrays with zero rows; the summary figures are always there.

    Attributes:
        t: times, (K,).
        x_ref, x: planned and simulated platform pose, (K, 3).
        q: Drake's generalized positions, (K, nq).
        tau: applied motor torques over the step that starts at t[k], (K, n).
        loop_gap: largest loop-closure gap from Drake's frame poses, (K,), m.
        mu: preload present, B(x)^T u at the simulated pose, (K,) (0 for n = 3); for n > 4
            N(x)^+ u, (K, n - 3) (so are mu_plan and mu_reaction).
        mu_plan: the plan's preload at t[k], (K,).
        tau_reaction: motor torques rebuilt from Drake's joint reactions, (K, n) (NaN when
            the reactions were not evaluated); mu_reaction = B(x)^T tau_reaction, (K,).
        passive_torque: largest |moment about z| at a passive joint, (K,), N m.
        energy: motor work up to t[k], (K,), J; kinetic, potential: the plant's, (K,), J;
        external_work: work of the wrench on the platform up to t[k], (K,), J.
        cond: cond(J) at the simulated pose, (K,).
        play, flank, tau_mesh: with drives, per step and chain (K, n) (see :class:`MeshRow`);
            (K, 0) without drives.
        summary: the running figures (:class:`RunSummary`).
        replay: states for :func:`rrr_drake.simulation.export_html`.
        controller, time_step, allocation: settings.
        wall_time: wall-clock time of the stepping only (Simulator.AdvanceTo), s.
        stopped: None, or the one-line reason the run stopped early (the log ends before it).
        planned_start, planned_duration: the plan's first time t0 and its length, s.
        stopped_at: the trajectory time of the state or step that stopped the run, s (NaN
            for a completed run); stop_reason: why, as in ``stopped`` (None if completed).
    """

    t: np.ndarray
    x_ref: np.ndarray
    x: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    loop_gap: np.ndarray
    mu: np.ndarray
    mu_plan: np.ndarray
    tau_reaction: np.ndarray
    mu_reaction: np.ndarray
    passive_torque: np.ndarray
    energy: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    external_work: np.ndarray
    cond: np.ndarray
    play: np.ndarray
    flank: np.ndarray
    tau_mesh: np.ndarray
    summary: RunSummary
    replay: Replay
    controller: str
    time_step: float
    allocation: str
    wall_time: float
    stopped: str | None = None
    mechanism: str = ""
    trajectory: str = ""
    planned_duration: float = field(default=float("nan"))
    planned_start: float = field(default=float("nan"))
    stopped_at: float = field(default=float("nan"))
    stop_reason: str | None = None

    @property
    def rows(self) -> int:
        return self.summary.rows

    @property
    def completed(self) -> bool:
        return self.stopped is None

    @property
    def steps_taken(self) -> int:
        """Plant steps taken before the run stopped (up to ``stopped_at``), or in the run."""
        if self.completed:
            return max(self.rows - 1, 0)
        return int(round((self.stopped_at - self.planned_start) / self.time_step))

    @property
    def n_motors(self) -> int:
        return int(self.tau.shape[1])

    @property
    def has_series(self) -> bool:
        return self.t.shape[0] == self.rows

    def _series(self) -> None:
        if not self.has_series:
            raise SimulationError("this run kept no per-step series (keep_series=False)")

    @property
    def position_error(self) -> np.ndarray:
        """|p - p_ref| of O', (K,), m."""
        self._series()
        return np.hypot(*(self.x[:, :2] - self.x_ref[:, :2]).T)

    @property
    def orientation_error(self) -> np.ndarray:
        """|phi - phi_ref| (wrapped), (K,), rad."""
        self._series()
        return np.abs(np.angle(np.exp(1j * (self.x[:, 2] - self.x_ref[:, 2]))))

    @property
    def max_position_error(self) -> float:
        return self.summary.max_position_error

    @property
    def rms_position_error(self) -> float:
        return self.summary.rms_position_error

    @property
    def max_orientation_error(self) -> float:
        return self.summary.max_orientation_error

    @property
    def max_loop_gap(self) -> float:
        return self.summary.max_loop_gap

    @property
    def simulated_time(self) -> float:
        s = self.summary
        return float(s.t_last - s.t_first) if s.rows > 1 else 0.0

    @property
    def realtime_factor(self) -> float:
        """Simulated time / wall time of the stepping (> 1: faster than real time)."""
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")

    @property
    def max_mu_reaction_mismatch(self) -> float:
        """max |mu - mu_reaction|, N m (NaN when the reactions were not evaluated)."""
        return self.summary.max_mu_reaction_mismatch

    @property
    def max_reaction_mismatch(self) -> float:
        """max |u - tau_reaction| over steps and motors, N m (NaN when not evaluated)."""
        return self.summary.max_reaction_mismatch

    @property
    def energy_supplied(self) -> float:
        """Motor work plus the work of the external wrench, J."""
        return self.summary.motor_work + self.summary.external_work

    @property
    def energy_stored(self) -> float:
        """Change of kinetic plus potential energy, J."""
        s = self.summary
        return (s.kinetic_last - s.kinetic_first) + (s.potential_last - s.potential_first)


def _nanmax(a: float, b: float) -> float:
    return b if math.isnan(a) else max(a, b)


class RunLog:
    """Rows of a run: streamed to ``stream`` (CSV text, header first) as they come.

    Args:
        plan: the plan (the reference pose and preload of each row).
        nq: number of generalized positions.
        stream: a text file to write the CSV to, or None.
        keep_series: keep every row in memory (for the studies and the tests).
        replay_stride: keep every this-many-th state for a replay (without the series).
        backlash: the running backlash figures of a run with drives (its rows then carry a
            :class:`MeshRow` and the CSV the drive columns), or None.
    """

    def __init__(
        self,
        plan: Plan,
        nq: int,
        *,
        stream=None,
        keep_series: bool = True,
        replay_stride: int | None = None,
        backlash: BacklashSummary | None = None,
    ) -> None:
        self.plan = plan
        self.n, self.nq = plan.n, nq
        self.stream = stream
        self.keep_series = keep_series
        self.replay_stride = replay_stride
        self.summary = RunSummary(backlash=backlash)
        self.drives = backlash is not None
        K = plan.steps + 1 if keep_series else 0
        n = self.n
        nd = n if self.drives else 0
        mu_shape = (K,) if n <= 4 else (K, n - 3)
        self._s = {
            "q": np.full((K, nq), np.nan),
            "x": np.full((K, 3), np.nan),
            "tau": np.full((K, n), np.nan),
            "loop_gap": np.full(K, np.nan),
            "mu": np.full(mu_shape, np.nan),
            "tau_reaction": np.full((K, n), np.nan),
            "mu_reaction": np.full(mu_shape, np.nan),
            "passive_torque": np.full(K, np.nan),
            "energy": np.full(K, np.nan),
            "kinetic": np.full(K, np.nan),
            "potential": np.full(K, np.nan),
            "external_work": np.full(K, np.nan),
            "cond": np.full(K, np.nan),
            "play": np.full((K, nd), np.nan),
            "flank": np.full((K, nd), np.nan),
            "tau_mesh": np.full((K, nd), np.nan),
        }
        self._replay: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._last = None  # the last row's state: the replay ends there
        self._prev = None  # (theta, x, u, wrench) of the previous row
        cols = csv_columns(n, drives=self.drives)
        self._line = ",".join([CSV_FORMAT] * len(cols)) + "\n"
        if stream is not None:
            stream.write(",".join(cols) + "\n")

    @property
    def rows(self) -> int:
        return self.summary.rows

    def add(
        self,
        k: int,
        m: StepMeasurement,
        u: np.ndarray,
        wrench: np.ndarray,
        theta,
        mesh: MeshRow | None = None,
    ) -> None:
        """Log step ``k`` (which must be the next row): measurement ``m``, torques ``u`` held
        over the step, the platform wrench ``wrench`` over the step, motor angles ``theta``.

        With drives, ``u`` is the commanded output-side torque and ``mesh`` the drive trains'
        row: the motor work is then u_motor . (theta_motor step), and the joint reactions are
        compared with the torques delivered to links i1 (tau_mesh)."""
        s = self.summary
        if k != s.rows:
            raise SimulationError(f"run log: step {k} logged as row {s.rows}")
        if self.drives != (mesh is not None):
            raise SimulationError("run log: a drive row goes with a log of drives, only")
        p = self.plan
        t, x_ref = float(p.t[k]), p.x[k]
        applied = tau_out = u
        if mesh is not None:
            u, theta, applied = mesh.u_motor, mesh.theta_motor, mesh.tau_mesh
            s.backlash.add(mesh.flank, mesh.tau_mesh)
        if self._prev is not None:
            th0, x0, u0, w0 = self._prev
            s.motor_work += float(u0 @ (theta - th0))
            dx = m.x - x0
            dx[2] = math.remainder(dx[2], 2 * math.pi)
            s.external_work += float(w0 @ dx)
        self._prev = (theta, m.x, np.array(u, dtype=float), np.array(wrench, dtype=float))
        e_p = math.hypot(m.x[0] - x_ref[0], m.x[1] - x_ref[1])
        e_phi = abs(math.remainder(m.x[2] - x_ref[2], 2 * math.pi))
        if s.rows == 0:
            s.t_first = t
            s.kinetic_first, s.potential_first = m.kinetic, m.potential
        s.t_last = t
        s.kinetic_last, s.potential_last = m.kinetic, m.potential
        if e_p > s.max_position_error or s.rows == 0:
            s.max_position_error, s.t_max_position_error = e_p, t
        s.sum_sq_position_error += e_p * e_p
        s.max_orientation_error = max(s.max_orientation_error, e_phi)
        s.max_loop_gap = max(s.max_loop_gap, m.gap)
        s.max_cond = max(s.max_cond, m.cond)
        # n > 4: the extremes over every component of mu
        s.mu_min = min(s.mu_min, float(np.min(m.mu)))
        s.mu_max = max(s.mu_max, float(np.max(m.mu)))
        s.mu_plan_min = min(s.mu_plan_min, float(np.min(p.mu[k])))
        s.mu_plan_max = max(s.mu_plan_max, float(np.max(p.mu[k])))
        mu_r = math.nan
        if m.tau_reaction is not None:
            s.max_reaction_mismatch = _nanmax(
                s.max_reaction_mismatch, float(np.abs(applied - m.tau_reaction).max())
            )
            mu_r = m.mu_reaction
            s.max_mu_reaction_mismatch = _nanmax(
                s.max_mu_reaction_mismatch, float(np.max(np.abs(m.mu - mu_r)))
            )
            s.mu_reaction_min = -_nanmax(-s.mu_reaction_min, -float(np.min(mu_r)))
            s.mu_reaction_max = _nanmax(s.mu_reaction_max, float(np.max(mu_r)))
            s.max_passive_torque = _nanmax(s.max_passive_torque, m.passive)
        if self.keep_series:
            row = self._s
            row["q"][k] = m.q
            row["x"][k] = m.x
            row["tau"][k] = tau_out
            row["loop_gap"][k] = m.gap
            row["mu"][k] = m.mu
            if m.tau_reaction is not None:
                row["tau_reaction"][k] = m.tau_reaction
            row["mu_reaction"][k] = mu_r
            row["passive_torque"][k] = m.passive
            row["energy"][k] = s.motor_work
            row["kinetic"][k] = m.kinetic
            row["potential"][k] = m.potential
            row["external_work"][k] = s.external_work
            row["cond"][k] = m.cond
            if mesh is not None:
                row["play"][k], row["flank"][k] = mesh.play, mesh.flank
                row["tau_mesh"][k] = mesh.tau_mesh
        elif self.replay_stride:
            if k % self.replay_stride == 0:
                self._replay.append((k, m.q.copy(), m.x.copy()))
            self._last = (k, m.q, m.x)
        if self.stream is not None:
            row = [t, *x_ref.tolist(), *m.x.tolist(), *np.asarray(tau_out).tolist(), m.gap]
            row += [m.mu] if self.n <= 4 else np.asarray(m.mu).tolist()
            if mesh is not None:
                row += [*mesh.play.tolist(), *mesh.flank.tolist(), *mesh.tau_mesh.tolist()]
            self.stream.write(self._line % tuple(row))  # floats format faster than numpy's
        s.rows += 1

    def result(self, *, wall_time: float, stopped: str | None, **labels) -> SimulationResult:
        """The result of the run so far (``labels``: controller, mechanism, trajectory)."""
        K, p = self.rows, self.plan
        if self.keep_series:
            a = {key: v[:K].copy() for key, v in self._s.items()}
            t, x_ref = p.t[:K].copy(), p.x[:K].copy()
            mu_plan = p.mu[:K].copy()
            replay = Replay(t=t, q=a["q"], x=a["x"], x_ref=x_ref)
        else:
            a = {key: v[:0] for key, v in self._s.items()}
            t, x_ref, mu_plan = p.t[:0], p.x[:0], p.mu[:0]
            if self._last is not None and self._last[0] != self._replay[-1][0]:
                self._replay.append(self._last)
            idx = np.array([r[0] for r in self._replay], dtype=int)
            q = np.array([r[1] for r in self._replay]).reshape(len(idx), self.nq)
            x = np.array([r[2] for r in self._replay]).reshape(len(idx), 3)
            replay = Replay(t=p.t[idx], q=q, x=x, x_ref=p.x[idx])
        return SimulationResult(
            t=t,
            x_ref=x_ref,
            mu_plan=mu_plan,
            summary=self.summary,
            replay=replay,
            time_step=p.h,
            allocation=p.allocation,
            wall_time=wall_time,
            stopped=stopped,
            planned_duration=p.duration,
            planned_start=float(p.t[0]),
            trajectory=p.name,
            **a,
            **labels,
        )
