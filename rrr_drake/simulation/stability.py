"""Is the closed loop with drives stable at these gains, control period and step? Decided
before a run, from a linearisation of the rotor-mesh-platform dynamics at the plan's poses.

The model (output-side coordinates; one pose of the plan frozen, velocity terms dropped):

* q = (theta_r, x): the n rotor angles divided by N (theta_r,i = motor angle / N_i) and the
  platform pose x (3). The links follow the platform (their inertia is in Lam, the task-space
  inertia of links and platform, :func:`rrr_drake.simulation.plan.task_space_inertia`);
  joint i1 turns at (J xi)_i.
* M = blkdiag(diag(N^2 I_r), Lam). Mesh i, loaded (linear on its flank): the torque
  k_i d_i + c_i d_i' with the deflection d = theta_r - J x; it acts on the rotor with -1 and on
  the platform as J^T (k d + c d'). Friction at the rotor linearised at rest, slope
  N^2 (coulomb / omega_s + viscous) per output rad/s (its steepest, a damper), with the
  controller's compensation (the same law at the sampled rotor rate) subtracted.
* The controller, linearised about the plan (a_cmd = -Kp x - Kd xi_m, xi_m = (J^T J)^-1 J^T
  theta_r'): computed-torque commands U a_cmd, U = J (J^T J)^-1 Lam + diag(N^2 I_r) J (the
  rotors' inertia included); feedforward-pd U = J (J^T J)^-1 Lam.
* The step: the plant's discrete step with the explicit mesh and friction forces is
  symplectic Euler, v+ = v + h M^-1 f(q, v, u), q+ = q + h v+; the command is computed from
  the state at the start of a control period of m = T / h steps and held over it. The
  period's map Phi = A^m + (sum_j<m A^j) B G is exact for this linear model.

The loop is stable at a pose when the spectral radius of Phi is at most 1 (+ :data:`RADIUS_TOL`:
an undamped mesh, c = 0, keeps a mode exactly on the unit circle under symplectic Euler; it
does not grow). A chain without a drive is rigid (no rotor coordinate, its torque acts on
the platform directly). Backlash is outside the model: a loaded mesh is linear; inside the
gap the rotor is free and the mesh carries nothing, which this model cannot see (the
divergence monitor does, at run time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.errors import SimulationError
from rrr_drake.simulation.settings import DEFAULT_BANDWIDTH_HZ

#: The default bandwidth is this fraction of the largest stable one (a gain margin of 2 in
#: bandwidth, 4 = 12 dB in Kp), and at most the plain default of 40 Hz.
STABILITY_MARGIN = 0.5
#: A spectral radius up to 1 + this is stable (eigenvalue rounding of a 2(n+3)-square matrix
#: of entries O(1) is ~1e-13; a growing mode of the 1 s runs needs 1e-4 per period to matter).
RADIUS_TOL = 1.0e-9
#: Poses of the plan the model is evaluated at (evenly spaced, both ends included).
STABILITY_POSES = 9
#: The bandwidth search: a geometric grid from LO to HI Hz, then bisection to this ratio.
SEARCH_LO_HZ, SEARCH_HI_HZ, SEARCH_POINTS, SEARCH_RTOL = 0.5, 2000.0, 60, 1.0e-3


@dataclass(frozen=True)
class LoopModel:
    """The linear model at one pose: M, the stiffness and damping of the meshes and friction,
    the input map and the controller's pieces (see the module docstring)."""

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    B: np.ndarray
    U: np.ndarray
    S_x: np.ndarray
    S_m: np.ndarray
    C_comp: np.ndarray
    geared: np.ndarray


def loop_model(mech, model, J: np.ndarray, Lam: np.ndarray, *, controller: str) -> LoopModel:
    """The linear model of ``mech`` (simulated) under ``model`` (the controller's) at one pose.

    Args:
        J: (n, 3) the screw Jacobian there (thetadot = J xi); Lam: (3, 3) the model's task-space
            inertia of links and platform there.
    """
    from rrr_drake.dynamics.drives import gear_ratios, reflected_inertias

    n = mech.n
    geared = np.array([c.drive is not None for c in mech.chains])
    g = np.flatnonzero(geared)
    r = g.size
    Jr = reflected_inertias(mech)[g]
    N = gear_ratios(mech)[g]
    k = np.array([mech.chains[i].drive.mesh_stiffness for i in g])
    c = np.array([mech.chains[i].drive.mesh_damping for i in g])

    def friction_slope(m):  # output-side damping of the smooth law at rest, N m s/rad
        ds = [m.chains[i].drive for i in g]
        return N**2 * np.array([d.coulomb / d.stiction_velocity + d.viscous for d in ds])

    nq = r + 3
    D = np.hstack((np.eye(r), -J[g]))  # mesh deflections d = D q
    M = np.zeros((nq, nq))
    M[:r, :r] = np.diag(Jr)
    M[r:, r:] = Lam
    # the plant's direct chains stiffen nothing; their reflected inertia (none) is absent
    K = D.T @ np.diag(k) @ D
    C = D.T @ np.diag(c) @ D
    C[:r, :r] += np.diag(friction_slope(mech))
    # input: geared chains' torque on the rotors; direct chains' torque on the platform (J^T)
    B = np.zeros((nq, n))
    B[np.arange(r), g] = 1.0
    direct = np.flatnonzero(~geared)
    B[r:, direct] = J[direct].T
    JtJ_inv = np.linalg.inv(J.T @ J)
    U = J @ JtJ_inv @ Lam
    if controller == "computed-torque":
        U = U + (reflected_inertias(model)[:, None] * J)
    S_x = np.zeros((3, nq))
    S_x[:, r:] = np.eye(3)
    # xi_m from the encoders: rotor rates on geared chains, the link's (J xi) on direct ones
    T = np.zeros((n, nq))
    T[g, np.arange(r)] = 1.0
    T[direct, r:] = J[direct]
    S_m = JtJ_inv @ J.T @ T
    C_comp = np.zeros((n, nq))
    C_comp[g, np.arange(r)] = friction_slope(model)
    return LoopModel(M, K, C, B, U, S_x, S_m, C_comp, geared)


def period_map(lm: LoopModel, kp: float, kd: float, h: float, m: int) -> np.ndarray:
    """Phi of one control period (m plant steps of h), state (q, v)."""
    nq = lm.M.shape[0]
    Minv = np.linalg.inv(lm.M)
    I = np.eye(nq)
    A = np.block(
        [
            [I - h * h * Minv @ lm.K, h * (I - h * Minv @ lm.C)],
            [-h * Minv @ lm.K, I - h * Minv @ lm.C],
        ]
    )
    Bd = np.vstack((h * h * Minv @ lm.B, h * Minv @ lm.B))
    # u = -U (Kp x + Kd xi_m) + friction compensation at the sampled rotor rates
    G = np.hstack((-kp * lm.U @ lm.S_x, -kd * lm.U @ lm.S_m + lm.C_comp))
    Am, S = np.eye(2 * nq), np.zeros((2 * nq, 2 * nq))
    for _ in range(m):
        S = S + Am
        Am = A @ Am
    return Am + S @ Bd @ G


@dataclass(frozen=True)
class Mode:
    """The fastest-growing mode: spectral radius per period, frequency (Hz), the drive whose
    mesh deflects most in it (1-based chain number, 0 if none)."""

    radius: float
    frequency_hz: float
    drive: int

    def describe(self) -> str:
        where = f", strongest in drive {self.drive}'s rotor" if self.drive else ""
        return f"the closed-loop mode at {self.frequency_hz:.4g} Hz{where}"


def _worst_mode(lm: LoopModel, Phi: np.ndarray, period: float) -> Mode:
    lam, vec = np.linalg.eig(Phi)
    j = int(np.argmax(np.abs(lam)))
    s = np.log(lam[j]) / period
    nq = lm.M.shape[0]
    r = int(lm.geared.sum())
    q = vec[:nq, j]
    defl = np.abs(q[:r])  # rotor share of the mode, per geared chain
    drive = int(np.flatnonzero(lm.geared)[int(np.argmax(defl))]) + 1 if r else 0
    return Mode(float(abs(lam[j])), abs(s.imag) / (2 * math.pi), drive)


@dataclass(frozen=True)
class LoopStability:
    """The verdict of :func:`loop_stability` for one (mechanism, plan, controller, h, T)."""

    largest_stable_hz: float
    default_hz: float
    limiting: Mode
    damping_ratio: float
    h: float
    hold_steps: int

    def is_stable(self, bandwidth_hz: float) -> bool:
        return bandwidth_hz <= self.largest_stable_hz

    def default_note(self) -> str:
        """One line: the default bandwidth and where it comes from."""
        return (
            f"bandwidth {self.default_hz:.4g} Hz: {STABILITY_MARGIN:g} x the largest stable "
            f"{self.largest_stable_hz:.4g} Hz (limited by {self.limiting.describe()}; "
            f"linearised loop at zeta {self.damping_ratio:g}, h = {self.h:g} s, command every "
            f"{self.hold_steps} step{'s' if self.hold_steps > 1 else ''})"
            if self.default_hz < DEFAULT_BANDWIDTH_HZ
            else f"bandwidth {self.default_hz:.3g} Hz (the largest stable is "
            f"{self.largest_stable_hz:.3g} Hz, limited by {self.limiting.describe()})"
        )

    def check(self, bandwidth_hz: float) -> None:
        """Refuse an unstable bandwidth.

        Raises:
            SimulationError: one line naming the limiting mode, its frequency and the
                largest stable bandwidth.
        """
        if not self.is_stable(bandwidth_hz):
            raise SimulationError(
                f"--bandwidth {bandwidth_hz:g} Hz: the closed loop with these drives is "
                f"unstable: {self.limiting.describe()}, grows (linearised at the plan's "
                f"poses, zeta {self.damping_ratio:g}, h = {self.h:g} s, command every "
                f"{self.hold_steps} step{'s' if self.hold_steps > 1 else ''}); the largest "
                f"stable bandwidth is {self.largest_stable_hz:.4g} Hz"
            )


def loop_stability(
    mech, plan, *, controller: str, damping_ratio: float, hold_steps: int = 1, model=None
) -> LoopStability:
    """The largest stable task-space bandwidth of ``controller`` on ``mech`` along ``plan``.

    Args:
        mech: the simulated mechanism (with drives); model: the controller's (default mech).
        plan: the :class:`~rrr_drake.simulation.plan.Plan` (its J and poses are used).
        hold_steps: plant steps per control period.
    """
    from rrr_drake.simulation.plan import task_space_inertia

    model = model or mech
    K = plan.x.shape[0]
    idx = np.unique(np.linspace(0, K - 1, min(STABILITY_POSES, K)).round().astype(int))
    Lam = task_space_inertia(model, plan.x[idx], plan.xi[idx])
    models = [
        loop_model(mech, model, plan.J[k], Lam[j], controller=controller) for j, k in enumerate(idx)
    ]
    h, m = plan.h, int(hold_steps)

    def worst(f_hz: float) -> tuple[Mode, LoopModel, np.ndarray]:
        w = 2 * math.pi * f_hz
        out = None
        for lm in models:
            Phi = period_map(lm, w * w, 2 * damping_ratio * w, h, m)
            mode = _worst_mode(lm, Phi, m * h)
            if out is None or mode.radius > out.radius:
                out = mode
        return out

    grid = np.geomspace(SEARCH_LO_HZ, SEARCH_HI_HZ, SEARCH_POINTS)
    lo = None
    for f in grid:
        mode = worst(f)
        if mode.radius > 1.0 + RADIUS_TOL:
            hi, hi_mode = f, mode
            break
        lo = f
    else:
        return LoopStability(math.inf, DEFAULT_BANDWIDTH_HZ, worst(grid[-1]), damping_ratio, h, m)
    if lo is None:
        lo = 0.0
    while hi - lo > SEARCH_RTOL * hi:
        mid = 0.5 * (lo + hi)
        mode = worst(mid)
        if mode.radius > 1.0 + RADIUS_TOL:
            hi, hi_mode = mid, mode
        else:
            lo = mid
    default = min(DEFAULT_BANDWIDTH_HZ, STABILITY_MARGIN * lo)
    return LoopStability(lo, default, hi_mode, damping_ratio, h, m)


def gains_for(
    mech,
    plan,
    *,
    controller: str,
    bandwidth_hz: float | None,
    damping_ratio: float,
    hold_steps: int = 1,
    model=None,
):
    """The task-space gains of a run, and the stability verdict they come from.

    Without drives or feedback: ``bandwidth_hz`` or the plain default (no verdict). With
    drives under feedback: ``bandwidth_hz`` if the linearised loop is stable there (else
    refused), or the default :data:`STABILITY_MARGIN` x the largest stable bandwidth.

    Returns:
        (:class:`~rrr_drake.simulation.settings.Gains`, :class:`LoopStability` or None).

    Raises:
        SimulationError: the requested bandwidth is unstable (one line, see
            :meth:`LoopStability.check`).
    """
    from rrr_drake.dynamics.drives import has_drives
    from rrr_drake.simulation.settings import FEEDBACK_CONTROLLERS, Gains

    if controller not in FEEDBACK_CONTROLLERS or not has_drives(mech):
        bw = DEFAULT_BANDWIDTH_HZ if bandwidth_hz is None else bandwidth_hz
        return Gains(bandwidth_hz=bw, damping_ratio=damping_ratio), None
    validated_gains(bandwidth_hz, damping_ratio)
    stab = loop_stability(
        mech, plan, controller=controller, damping_ratio=damping_ratio,
        hold_steps=hold_steps, model=model,
    )  # fmt: skip
    if bandwidth_hz is None:
        return Gains(bandwidth_hz=stab.default_hz, damping_ratio=damping_ratio), stab
    stab.check(bandwidth_hz)
    return Gains(bandwidth_hz=bandwidth_hz, damping_ratio=damping_ratio), stab


def validated_gains(bandwidth_hz: float | None, damping_ratio: float):
    """The requested gains, validated (the default bandwidth where None)."""
    from rrr_drake.simulation.settings import Gains

    bw = DEFAULT_BANDWIDTH_HZ if bandwidth_hz is None else bandwidth_hz
    return Gains(bandwidth_hz=bw, damping_ratio=damping_ratio)
