"""Hand-built test mechanisms shared by the core tests."""

from __future__ import annotations

import math

import numpy as np

from rrr_drake.description.mechanism import Chain, Link, Mechanism, Platform


def _link(length, mass, com):
    return Link(length=length, mass=mass, inertia=mass * length**2 / 12, com=com)


def asymmetric(n: int = 4) -> Mechanism:
    """Irregular bases and attachments, unequal links, mixed working modes, offset coms."""
    rng = np.random.default_rng(1234 + n)
    angles = np.sort(np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.3, 0.3, n))
    chains = []
    for i, a in enumerate(angles):
        rb, rp = rng.uniform(0.22, 0.3), rng.uniform(0.03, 0.07)
        ap = a + rng.uniform(-0.4, 0.4)
        l1, l2 = rng.uniform(0.15, 0.22), rng.uniform(0.17, 0.26)
        chains.append(
            Chain(
                base=(rb * math.cos(a), rb * math.sin(a)),
                attach=(rp * math.cos(ap), rp * math.sin(ap)),
                elbow=1 if i % 2 == 0 else -1,
                link1=_link(l1, rng.uniform(0.2, 0.4), rng.uniform(0.2, 0.8) * l1),
                link2=_link(l2, rng.uniform(0.1, 0.3), rng.uniform(0.2, 0.8) * l2),
            )
        )
    return Mechanism(
        chains=tuple(chains),
        platform=Platform(mass=0.6, inertia=1.1e-3, com=(0.007, -0.004)),
        gravity=(1.5, -9.81),
        name=f"asym{n}",
    )
