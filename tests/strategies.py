"""Hypothesis strategies: random valid n-RRR mechanisms and reachable, well-conditioned states."""

from __future__ import annotations

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from rrr_drake.description.mechanism import Chain, Link, Mechanism, Platform
from rrr_drake.dynamics.kinematics import (
    condition_number,
    inverse_kinematics,
    reachable,
    screw_jacobian,
)

#: Poses whose cond(J) exceeds this are rejected: the comparisons below are relative, and their
#: error grows with cond(J); 1e3 keeps them meaningful while covering awkward geometry.
WELL_CONDITIONED = 1.0e3
#: Every chain keeps at least this distance (m) from the edges of its annulus
#: |l1 - l2| < |O_i C_i| < l1 + l2. Near an edge the IK angles have derivatives ~ 1/sqrt(gap),
#: so the finite-difference references lose their accuracy (seen: 3.6 mm from the inner edge,
#: a 5-point stencil erred by 4e-4 relative while screw and Drake agreed to 4e-14), although
#: cond(J) stays moderate there.
REACH_MARGIN = 0.02
#: Physical numbers only: a subnormal float (say a centre of mass 5.6e-314 m from its joint) is
#: no geometry anyone builds, and SDFormat refuses to parse one.
REAL = {"allow_subnormal": False}


@st.composite
def links(draw) -> Link:
    length = draw(st.floats(0.14, 0.26, **REAL))
    mass = draw(st.floats(0.05, 0.6, **REAL))
    inertia = mass * length**2 / 12 * draw(st.floats(0.5, 1.5, **REAL))
    com = length * draw(st.floats(0.0, 1.0, **REAL))
    return Link(length=length, mass=mass, inertia=inertia, com=com)


@st.composite
def mechanisms(draw, n_min: int = 3, n_max: int = 6) -> Mechanism:
    n = draw(st.integers(n_min, n_max))
    # Base angles: evenly spaced with a random jitter, so chains never coincide.
    jitter = draw(st.lists(st.floats(-0.25, 0.25, **REAL), min_size=n, max_size=n))
    rot = draw(st.floats(0, 2 * np.pi, **REAL))
    chains = []
    for i in range(n):
        a = rot + 2 * np.pi * i / n + jitter[i] * 2 * np.pi / n
        R = draw(st.floats(0.2, 0.3, **REAL))
        r = draw(st.floats(0.03, 0.07, **REAL))
        b = a + draw(st.floats(-0.3, 0.3, **REAL))
        chains.append(
            Chain(
                base=(R * np.cos(a), R * np.sin(a)),
                attach=(r * np.cos(b), r * np.sin(b)),
                elbow=draw(st.sampled_from((1, -1))),
                link1=draw(links()),
                link2=draw(links()),
            )
        )
    platform = Platform(
        mass=draw(st.floats(0.1, 1.0, **REAL)),
        inertia=draw(st.floats(1e-4, 2e-3, **REAL)),
        com=(draw(st.floats(-0.02, 0.02, **REAL)), draw(st.floats(-0.02, 0.02, **REAL))),
    )
    gravity = (draw(st.floats(-5, 5, **REAL)), draw(st.floats(-10, 10, **REAL)))
    return Mechanism(chains=tuple(chains), platform=platform, gravity=gravity, name=f"random-{n}")


def _assume_usable(mech: Mechanism, x: np.ndarray) -> None:
    """Reject unless every pose of x is reachable, REACH_MARGIN inside the annuli and
    WELL_CONDITIONED."""
    assume(bool(np.all(reachable(mech, x))))
    P = inverse_kinematics(mech, x, continuous=False)
    L = np.linalg.norm(P.p_WC - mech.base, axis=-1)
    gap = np.minimum(mech.l1 + mech.l2 - L, L - np.abs(mech.l1 - mech.l2))
    assume(bool(np.all(gap > REACH_MARGIN)))
    jac = screw_jacobian(mech, P)
    assume(bool(np.all(condition_number(jac.J) < WELL_CONDITIONED)))


@st.composite
def states(draw, mech: Mechanism, n_samples: int = 4):
    """(x, xi, xi_dot, wrench), each (n_samples, 3): reachable and well-conditioned poses."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n_samples, 3)) * [0.03, 0.03, 0.2]
    _assume_usable(mech, x)
    xi = rng.normal(size=(n_samples, 3)) * [0.3, 0.3, 1.0]
    xi_dot = rng.normal(size=(n_samples, 3)) * [10.0, 10.0, 50.0]
    wrench = rng.normal(size=(n_samples, 3)) * [2.0, 2.0, 0.1]
    return x, xi, xi_dot, wrench


@st.composite
def sine_paths(draw, mech: Mechanism, n_samples: int = 25):
    """A smooth closed path: one cycle of x = c + a sin(2 pi t / T + phase) per coordinate,
    T in 0.5-6 s, reachable and well-conditioned at every sample. Returns (t, x, xi, xi_dot)."""
    c = np.array([draw(st.floats(-1, 1, **REAL)) for _ in range(3)]) * [0.02, 0.02, 0.1]
    a = np.array([draw(st.floats(-1, 1, **REAL)) for _ in range(3)]) * [0.03, 0.03, 0.2]
    ph = np.array([draw(st.floats(0, 2 * np.pi, **REAL)) for _ in range(3)])
    w = 2 * np.pi / draw(st.floats(0.5, 6.0, **REAL))
    t = np.linspace(0.0, 2 * np.pi / w, n_samples)[:, None]
    x = c + a * np.sin(w * t + ph)
    _assume_usable(mech, x)
    return t[:, 0], x, a * w * np.cos(w * t + ph), -a * w**2 * np.sin(w * t + ph)
