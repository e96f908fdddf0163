"""The backlash study: does the internal preload keep every gear on one flank?

On ``4rrr-geared`` (and ``3rrr-geared``, which has no internal force to preload), computed-
torque control at h = 1e-4 s on two moves (h = 5e-4 s is below half the meshes' stability
limit, 9.2e-4 s, but too coarse for the impacts: there even the held pattern's preload-1s run
rings into a limit cycle, 297 crossings, while at 1e-4 s it crosses none):

* ``preload-1s``: the ``preload`` preset's rest-to-rest quintic (80 mm along x), in 1 s
  instead of 6 s so that its torques are large enough to matter and the run is short; its
  min-norm torques reverse once, between acceleration and deceleration;
* ``circle-0.5s``: the first 0.5 s of the ``circle`` preset (a quarter turn), whose torques
  reverse as the acceleration turns.

Allocations: ``min-norm``; ``power`` with mu >= 0.2 N m per sample (the best sign pattern per
sample); ``power`` with one held sign pattern (``--hold-pattern``) and a 0.1 N m dead band
(``--tau-min``). Per run: total flank crossings, the longest time any motor spends inside its
gap, the peak tracking error of O' and the largest mesh impact torque
(:class:`rrr_drake.simulation.BacklashSummary`). Results are cached per process.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

#: The time step of the study, s (see the module docstring for why not 5e-4 s).
STUDY_TIME_STEP = 1.0e-4
#: The allocations of the study: label -> AllocationSettings keywords.
ALLOCATIONS = {
    "min-norm": {"method": "min-norm"},
    "power, mu >= 0.2": {"method": "power", "preload_min": 0.2},
    "power, held pattern, tau_min 0.1": {
        "method": "power",
        "preload_min": 0.2,
        "tau_min": 0.1,
        "hold_pattern": True,
    },
}
#: The moves: label -> (preset, preset keywords, simulated duration s).
MOVES = {
    "preload-1s": ("preload", {"duration": 1.0}, 1.0),
    "circle-0.5s": ("circle", {}, 0.5),
}


@dataclass(frozen=True)
class BacklashRun:
    """One run's figures (N m, s, m)."""

    mechanism: str
    move: str
    allocation: str
    crossings: int
    crossings_per_motor: tuple[int, ...]
    max_time_in_gap: float
    max_position_error: float
    max_impact: float
    stopped: str | None


@functools.cache
def backlash_run(mechanism: str, move: str, allocation: str) -> BacklashRun:
    """Simulate one (mechanism, move, allocation) of the study (cached per process)."""
    from rrr_drake.mechanism import load_mechanism
    from rrr_drake.simulation import AllocationSettings, simulate
    from rrr_drake.trajectory import preset

    name, kw, duration = MOVES[move]
    traj = preset(name, **kw)
    with open(os.devnull, "w") as sink:
        res = simulate(
            load_mechanism(mechanism),
            traj,
            controller="computed-torque",
            time_step=STUDY_TIME_STEP,
            allocation=AllocationSettings(**ALLOCATIONS[allocation]),
            t_end=float(traj.t[0]) + duration,
            cross_check=False,
            stream=sink,
            keep_series=False,
        )
    bl = res.summary.backlash
    return BacklashRun(
        mechanism=mechanism,
        move=move,
        allocation=allocation,
        crossings=bl.total_crossings,
        crossings_per_motor=tuple(int(c) for c in bl.crossings),
        max_time_in_gap=float(max(bl.time_in_gap)),
        max_position_error=float(res.max_position_error),
        max_impact=float(max(bl.impact_torque)),
        stopped=res.stopped,
    )


@functools.cache
def backlash_study() -> tuple[BacklashRun, ...]:
    """Every run of the study (4rrr-geared: 2 moves x 3 allocations; 3rrr-geared: 2 moves,
    min-norm, its only allocation). Cached per process."""
    runs = [backlash_run("4rrr-geared", move, alloc) for move in MOVES for alloc in ALLOCATIONS]
    runs += [backlash_run("3rrr-geared", move, "min-norm") for move in MOVES]
    return tuple(runs)


def study_table() -> list[str]:
    """The study as Markdown table rows (for the docs and the report)."""
    lines = [
        "| mechanism | move | allocation | crossings | longest time in gap (s) | "
        "peak error (mm) | largest impact (N m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in backlash_study():
        lines.append(
            f"| {r.mechanism} | {r.move} | {r.allocation} | {r.crossings} | "
            f"{r.max_time_in_gap:.4g} | {r.max_position_error * 1e3:.4g} | "
            f"{r.max_impact:.3g} |"
        )
    return lines


def verification_checks():
    """The ``drive-backlash-*`` rows of ``rrr-drake verify`` (see :mod:`rrr_drake.checks`).

    * ``drive-backlash/held-pattern``: the held-pattern preload on 4rrr-geared crosses no gap on
      the circle (a count: tolerance 0 crossings). Independent of the allocation: the
      crossings are counted from the mesh's flank in Drake's simulated state, not from the
      planned torques' signs.
    * ``drive-backlash/min-norm``: min-norm crosses at least once on the circle (its torques
      reverse), and the held pattern's peak tracking error is below min-norm's.
    """
    from rrr_drake.checks import CheckResult

    moves = ("circle-0.5s",)  # the suite's cost: 2 runs of 5000 steps; the docs hold the rest
    held = [backlash_run("4rrr-geared", m, "power, held pattern, tau_min 0.1") for m in moves]
    mn = [backlash_run("4rrr-geared", m, "min-norm") for m in moves]
    n_held = sum(r.crossings for r in held)
    rows = [
        CheckResult(
            case="drive-backlash",
            check="held-pattern",
            passed=n_held == 0 and all(r.stopped is None for r in held),
            max_abs=float(n_held),
            max_rel=float(n_held),
            tol=0.0,
            note=(
                "4rrr-geared, computed-torque, power mu >= 0.2 N m held pattern, tau_min 0.1: "
                + "; ".join(f"{r.move} {r.crossings} crossings" for r in held)
            ),
            kind="independent",
            unit="crossings",
            tol_on="abs",
        ),
    ]
    ratio = max(h.max_position_error / m.max_position_error for h, m in zip(held, mn))
    ok = all(r.crossings >= 1 for r in mn) and ratio < 1.0
    rows.append(
        CheckResult(
            case="drive-backlash",
            check="min-norm",
            passed=ok and all(r.stopped is None for r in mn),
            max_abs=float(min(r.crossings for r in mn)),
            max_rel=ratio if math.isfinite(ratio) else math.inf,
            tol=1.0,
            note=(
                "min-norm crossings "
                + ", ".join(f"{r.move} {r.crossings}" for r in mn)
                + f"; held/min-norm peak error ratio {ratio:.3g} (< 1)"
            ),
            kind="independent",
            unit="crossings",
            tol_on="rel",
        )
    )
    return rows
