"""Input shaping of a retimed motion for compliant gears (Singer & Seering 1990).

The time-optimal profile is bang-bang: at a switching point the torques jump from one limit
towards the other within one stage. On a geared drive that step rings the mesh modes, and
with a held sign pattern, whose least torque is only the dead band tau_min, the ringing takes
a mesh through zero and across its backlash. A zero-vibration (ZV) shaper convolves the path
parameter with impulses A_j at times t_j,

.. math:: S(t) = \\sum_j A_j\\, s(t - t_j),\\quad S' = \\sum_j A_j s'(t - t_j),\\quad
    S'' = \\sum_j A_j s''(t - t_j),

chosen so that a linear mode of frequency omega and damping ratio zeta is left at rest after
every step of the input: A = (1, K) / (1 + K), t = (0, pi / omega_d),
K = exp(-zeta pi / sqrt(1 - zeta^2)). One ZV shaper per mesh mode, convolved, nulls them all;
the motion then takes the sum of their half periods longer. The shaped motion is still
rest to rest along the same path, but it is no longer the optimum of the limits, so
:func:`shaped_margin` re-checks it against the same stage constraints.

The modes are those of the linearisation at a pose (:func:`mesh_modes`): each geared chain's
rotor (output-side inertia N^2 I_r) against its mesh spring k and the mechanism's task-space
inertia M_x (links and platform, from the screw inverse dynamics),

.. math:: M = \\mathrm{diag}(N^2 I_r, M_x),\\quad
    K = \\begin{pmatrix} k & -k J \\\\ -J^T k & J^T k J \\end{pmatrix}

in the coordinates (rotor angles at the output, pose), with J the actuated Jacobian
(thetadot = J xi). The 3 rigid-body modes (q = J x) have omega = 0; the n others are the
mesh modes (for the 4rrr-geared preset at the home pose 70.5 Hz, the internal mode, in which
the rotors move along the null direction of J^T and the preload rings, and 96.4, 96.4 and
105.3 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.errors import AllocationError

#: Mesh modes whose frequencies lie within this fraction of each other share one ZV shaper
#: (at their mean frequency): a ZV shaper leaves a residual |cos(pi r / 2)| of a step at a
#: frequency ratio r (undamped), 0.08 at r = 1.05, so modes 5 % apart are nulled to 8 % by one.
SHARED_MODE_REL = 0.05


@dataclass(frozen=True)
class Mode:
    """A mesh mode of the linearisation: frequency, Hz, and damping ratio."""

    frequency_hz: float
    damping: float


@dataclass(frozen=True)
class Shaper:
    """Impulses A_j (sum 1) at times t_j (t_0 = 0), s, the modes they null, and the kind
    (:data:`SHAPERS`)."""

    t: np.ndarray
    A: np.ndarray
    modes: tuple[Mode, ...]
    kind: str = "zv"

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def mesh_modes(mech: Mechanism, pose) -> tuple[Mode, ...]:
    """The n mesh modes (rigid-body modes dropped) of the linearisation at ``pose``.

    Raises:
        AllocationError: a mechanism without any geared chain.
    """
    import scipy.linalg as sl

    from rrr_drake.dynamics.screw import inverse_dynamics

    geared = [i for i, c in enumerate(mech.chains) if c.drive is not None]
    if not geared:
        raise AllocationError(f"{mech.name}: no geared drive, so no mesh mode to shape for")
    x = np.tile(np.asarray(pose, dtype=float), (4, 1))
    xi_dot = np.vstack((np.zeros(3), np.eye(3)))
    dyn = inverse_dynamics(mech, x, np.zeros((4, 3)), xi_dot, continuous=False, with_cond=False)
    M_x = (dyn.b[1:] - dyn.b[0]).T  # b = M_x xi_dot + ... column by column
    M_x = 0.5 * (M_x + M_x.T)
    J = np.asarray(dyn.jac.J[0])[geared]
    drives = [mech.chains[i].drive for i in geared]
    R = np.diag([d.reflected_inertia for d in drives])
    M = sl.block_diag(R, M_x)

    def coupled(d: np.ndarray) -> np.ndarray:
        D = np.diag(d)
        return np.block([[D, -D @ J], [-J.T @ D, J.T @ D @ J]])

    K = coupled(np.array([d.mesh_stiffness for d in drives]))
    C = coupled(np.array([d.mesh_damping for d in drives]))
    w2, V = sl.eigh(K, M)
    keep = np.argsort(w2)[-len(geared) :]  # the rigid-body modes have w2 = 0
    modes = []
    for j in keep:
        w = math.sqrt(max(float(w2[j]), 0.0))
        v = V[:, j]
        zeta = float(v @ C @ v) / (2.0 * w * float(v @ M @ v))
        modes.append(Mode(frequency_hz=w / (2.0 * math.pi), damping=zeta))
    return tuple(modes)


def zv_impulses(mode: Mode) -> tuple[np.ndarray, np.ndarray]:
    """The ZV shaper of one mode: times (0, pi / omega_d), s, and amplitudes (1, K) / (1 + K)."""
    w = 2.0 * math.pi * mode.frequency_hz
    z = mode.damping
    wd = w * math.sqrt(1.0 - z * z)
    Kz = math.exp(-z * math.pi / math.sqrt(1.0 - z * z))
    return np.array([0.0, math.pi / wd]), np.array([1.0, Kz]) / (1.0 + Kz)


def grouped(modes: tuple[Mode, ...]) -> tuple[Mode, ...]:
    """Modes within SHARED_MODE_REL of the previous one (by frequency) merged into one."""
    out: list[list[Mode]] = []
    for m in sorted(modes, key=lambda m: m.frequency_hz):
        if out and m.frequency_hz <= (1.0 + SHARED_MODE_REL) * out[-1][0].frequency_hz:
            out[-1].append(m)
        else:
            out.append([m])
    return tuple(
        Mode(
            frequency_hz=float(np.mean([m.frequency_hz for m in g])),
            damping=float(np.mean([m.damping for m in g])),
        )
        for g in out
    )


#: The shapers ``--shape`` takes: ZV, one zero-vibration shaper per mode; ZVD, each of them
#: twice (ZV convolved with itself is the zero-vibration-and-derivative shaper of Singer &
#: Seering, (1, 2K, K^2) / (1 + K)^2 at 0, pi / omega_d, 2 pi / omega_d, whose residual is
#: flat in the frequency error instead of linear; it costs twice the time).
SHAPERS = ("zv", "zvd")


def zv_shaper(modes: tuple[Mode, ...], kind: str = "zv") -> Shaper:
    """The convolution of one ZV (``zvd``: two ZV) shaper(s) per (grouped) mode."""
    if kind not in SHAPERS:
        raise AllocationError(f"shaper {kind!r}: expected one of {', '.join(SHAPERS)}")
    t, A = np.zeros(1), np.ones(1)
    used = grouped(modes)
    for m in used:
        tj, Aj = zv_impulses(m)
        for _ in range(SHAPERS.index(kind) + 1):
            t = (t[:, None] + tj[None, :]).ravel()
            A = (A[:, None] * Aj[None, :]).ravel()
        # impulses at the same time (to round-off) are one
        t, inv = np.unique(np.round(t, TIME_DECIMALS), return_inverse=True)
        A = np.bincount(inv.ravel(), weights=A)
    return Shaper(t=t, A=A, modes=used, kind=kind)


#: Impulse times are merged when equal to this many decimals of a second (1e-12 s, far below
#: any time step; ZVD repeats each half period exactly).
TIME_DECIMALS = 12


@dataclass(frozen=True)
class ShapedProfile:
    """The shaped path parameter at its breakpoints (s'' constant between them).

    Attributes:
        t: times, (N,), s; s: S(t), m; sd: S'(t), m/s; u: S'' on the interval after each
            sample (0 at the last), m/s^2.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    u: np.ndarray


def shape_profile(s: np.ndarray, x: np.ndarray, t: np.ndarray, shaper: Shaper) -> ShapedProfile:
    """Convolve a profile of constant s'' per interval (grid ``s``, s'^2 ``x``, times ``t``)
    with ``shaper``; exact (the result is again piecewise constant in s'')."""
    sd = np.sqrt(np.maximum(x, 0.0))
    u = np.r_[np.diff(x) / (2.0 * np.diff(s)), 0.0]  # x_{k+1} = x_k + 2 Delta u_k
    T = float(t[-1])
    times = np.unique((t[:, None] + shaper.t[None, :]).ravel())

    def at(tau: np.ndarray):
        k = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 1)
        dt = tau - t[k]
        before, after = tau < 0.0, tau >= T
        S = np.where(before, s[0], np.where(after, s[-1], s[k] + sd[k] * dt + 0.5 * u[k] * dt**2))
        Sd = np.where(before | after, 0.0, sd[k] + u[k] * dt)
        U = np.where(before | after, 0.0, u[k])
        return S, Sd, U

    S, Sd, U = (np.zeros_like(times) for _ in range(3))
    for tj, Aj in zip(shaper.t, shaper.A, strict=True):
        a, b, c = at(times - tj)
        S, Sd, U = S + Aj * a, Sd + Aj * b, U + Aj * c
    Sd[[0, -1]] = 0.0
    U[-1] = 0.0
    return ShapedProfile(t=times, s=S, sd=np.maximum(Sd, 0.0), u=U)


def resample(path, s_new: np.ndarray):
    """The path at arc parameters ``s_new`` (any order, inside [0, L]): x and x' from the cubic
    Hermite interpolant of the grid's x and x' (the grid's own spline to O(Delta^4)), x'' and
    the wrench interpolated linearly."""
    from scipy.interpolate import CubicHermiteSpline

    from rrr_drake.retime.path import Path

    s_new = np.clip(np.asarray(s_new, dtype=float), path.s[0], path.s[-1])
    h = CubicHermiteSpline(path.s, path.x, path.dx, axis=0)
    ddx = np.stack([np.interp(s_new, path.s, path.ddx[:, j]) for j in range(3)], -1)
    wrench = None
    if path.wrench is not None:
        wrench = np.stack([np.interp(s_new, path.s, path.wrench[:, j]) for j in range(3)], -1)
    return Path(s=s_new, x=h(s_new), dx=h(s_new, 1), ddx=ddx, wrench=wrench, name=path.name)


def shaped_trajectory(path, profile: ShapedProfile):
    """The platform trajectory of a shaped profile along ``path``: xi = x' S',
    xi_dot = x' S'' + x'' S'^2."""
    from rrr_drake.description.trajectory import Trajectory

    p = resample(path, profile.s)
    return Trajectory(
        t=profile.t.copy(),
        x=p.x,
        xi=p.dx * profile.sd[:, None],
        xi_dot=p.dx * profile.u[:, None] + p.ddx * (profile.sd**2)[:, None],
        wrench=p.wrench,
        name=f"{path.name}-retimed-shaped",
    )


#: A projected row (normalised to |(a, b)| = 1, in N m of torque per unit of its
#: coefficients) counts as met when its value is below this: round-off of the projection.
ROW_TOL = 1.0e-9
#: Bisection steps on the kept margin (its resolution: margin / 2^steps).
MARGIN_STEPS = 12


def shaped_margin(mech, path, profile: ShapedProfile, limits) -> float:
    """The largest fraction F' <= limits.margin of every limit the shaped profile keeps free
    (bisection on the stage constraints of :mod:`rrr_drake.retime.constraints` at the shaped
    samples, projected as for TOPP-RA); -1.0 if it violates the limits themselves.
    """
    import dataclasses

    from rrr_drake.retime.constraints import project, stage_constraints, stage_dynamics

    p = resample(path, profile.s)
    dyn = stage_dynamics(mech, p)
    X = profile.sd**2

    def ok(F: float) -> bool:
        sc = stage_constraints(mech, dyn, dataclasses.replace(limits, margin=F), sd=profile.sd)
        # the Coulomb term is zero at the two ends (the first and last samples), at rest
        proj = project(sc)
        r = proj.a * profile.u[:, None] + proj.b * X[:, None] + proj.c
        return bool(np.all(r <= ROW_TOL) and np.all(X <= proj.x_max * (1.0 + ROW_TOL)))

    if not ok(0.0):
        return -1.0
    lo, hi = 0.0, limits.margin
    if ok(hi):
        return hi
    for _ in range(MARGIN_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def shaped_excess(mech, path, profile: ShapedProfile, limits) -> str:
    """Where the shaped profile most exceeds the limits themselves (margin 0) and which:
    ``motor torque limit (motor 3) at t = ... s (s = ... mm)``, from the same rows as
    :func:`shaped_margin` (a projected row names the limits it combines)."""
    import dataclasses

    from rrr_drake.retime.constraints import project, stage_constraints, stage_dynamics

    p = resample(path, profile.s)
    sc = stage_constraints(
        mech, stage_dynamics(mech, p), dataclasses.replace(limits, margin=0.0), sd=profile.sd
    )
    proj = project(sc)
    X = profile.sd**2
    r = proj.a * profile.u[:, None] + proj.b * X[:, None] + proj.c
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(np.isfinite(proj.x_max), X / proj.x_max - 1.0, -np.inf)
    k, row = np.unravel_index(int(np.argmax(r)), r.shape)
    if speed.max() > max(r[k, row], 0.0):
        k = int(np.argmax(speed))
        what = f"motor speed limit (s' above it by {100 * (np.sqrt(speed[k] + 1.0) - 1.0):.3g} %)"
    else:
        names: dict[str, set[str]] = {}
        for j in proj.pair[row]:
            if j >= 0:
                head, _, motor = sc.labels[j].partition(", motor ")
                names.setdefault(head, set()).add(motor)
        what = " with ".join(
            head + (f" (motor {', '.join(sorted(m))})" if any(m) else "")
            for head, m in sorted(names.items())
        )
    return f"{what} at t = {profile.t[k]:.6g} s (s = {1e3 * profile.s[k]:.4g} mm)"


@dataclass(frozen=True)
class Shaped:
    """A retimed motion shaped for the mesh modes.

    Attributes:
        shaper: the convolved ZV (or ZVD) shaper.
        profile: the shaped path parameter.
        trajectory: the shaped platform trajectory, one sample per breakpoint.
        time: its duration, s.
        margin_kept: the fraction of every limit it keeps free (<= the margin asked; -1: it
            exceeds the limits themselves).
    """

    shaper: Shaper
    profile: ShapedProfile
    trajectory: object
    time: float
    margin_kept: float


def shape_result(mech: Mechanism, result, limits, kind: str = "zv") -> Shaped:
    """Shape a :class:`~rrr_drake.retime.solve.RetimeResult` for the mesh modes at the pose of
    its largest jump of s'' (the switching point whose torque step rings the meshes), and
    re-check the shaped motion against ``limits``.

    Raises:
        AllocationError: a mechanism without geared drives.
    """
    k = int(np.argmax(np.abs(np.diff(result.u[:-1])))) if result.u.shape[0] > 2 else 0
    shaper = zv_shaper(mesh_modes(mech, result.path.x[k]), kind)
    profile = shape_profile(result.path.s, result.x, result.t, shaper)
    traj = shaped_trajectory(result.path, profile)
    return Shaped(
        shaper=shaper,
        profile=profile,
        trajectory=traj,
        time=float(profile.t[-1]),
        margin_kept=shaped_margin(mech, result.path, profile, limits),
    )
