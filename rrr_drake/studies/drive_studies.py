"""The backlash study: does the internal preload keep every gear on one flank?

On ``4rrr-geared`` (and ``3rrr-geared``, which has no internal force to preload), computed-
torque control at the default bandwidth (half the largest stable one,
:mod:`rrr_drake.simulation.stability`) at h = 1e-4 s and at h / 2 (every figure is shown at
both: a figure that moves when h is halved is not converged), on two moves:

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

#: The time step of the study, s: below the presets' accuracy step, 2.9e-4 s
#: (:func:`rrr_drake.simulation.gear_mesh.accurate_time_step`); every figure is also given at h / 2.
STUDY_TIME_STEP = 1.0e-4
#: The steps every table shows its figures at.
STUDY_TIME_STEPS = (STUDY_TIME_STEP, STUDY_TIME_STEP / 2)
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


#: Scenarios of the preload bisection: label -> (mass factor of the controller's model, pulse).
#: "model +10 %": the controller's model has every mass and inertia (links, platform, rotors)
#: 10 % above the simulated mechanism's; "pulse": an unplanned wrench (0, 30 N, 0.3 N m) on
#: the platform for 5 ms at t = 0.2 s (an impulse of 0.15 N s).
SCENARIOS = {
    "nominal": (1.0, None),
    "model +10 %": (1.1, None),
    "pulse": (1.0, (0.2, 0.005, (0.0, 30.0, 0.3))),
}
#: The bisection stops when the bracket on mu_min is this narrow, N m.
BISECTION_TOL = 0.01
#: The bracket's upper end starts here (N m) and doubles until it keeps zero crossings.
BISECTION_HI = 0.2
BISECTION_HI_MAX = 3.2


@dataclass(frozen=True)
class BacklashRun:
    """One run's figures (N m, s, m)."""

    mechanism: str
    move: str
    allocation: str
    controller: str
    crossings: int
    crossings_per_motor: tuple[int, ...]
    max_time_in_gap: float
    max_position_error: float
    max_impact: float
    stopped: str | None


def scaled_masses(mech, factor: float):
    """``mech`` with every mass and inertia (links, platform, rotors) times ``factor``."""
    from dataclasses import replace

    def link(ln):
        return replace(ln, mass=ln.mass * factor, inertia=ln.inertia * factor)

    chains = tuple(
        replace(
            c,
            link1=link(c.link1),
            link2=link(c.link2),
            drive=None
            if c.drive is None
            else replace(c.drive, rotor_inertia=c.drive.rotor_inertia * factor),
        )
        for c in mech.chains
    )
    p = mech.platform
    platform = replace(p, mass=p.mass * factor, inertia=p.inertia * factor)
    return replace(mech, chains=chains, platform=platform)


@functools.cache
def backlash_run(
    mechanism: str,
    move: str,
    allocation: str,
    scenario: str = "nominal",
    preload_min: float | None = None,
    controller: str = "computed-torque",
    time_step: float = STUDY_TIME_STEP,
) -> BacklashRun:
    """Simulate one (mechanism, move, allocation, scenario) of the study (cached per process).

    ``preload_min`` overrides the allocation's mu_min (the bisection's runs)."""
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.description.trajectory import preset
    from rrr_drake.simulation import AllocationSettings, Disturbance, simulate

    name, kw, duration = MOVES[move]
    traj = preset(name, **kw)
    factor, pulse = SCENARIOS[scenario]
    mech = load_mechanism(mechanism)
    settings = dict(ALLOCATIONS[allocation])
    if preload_min is not None:
        settings["preload_min"] = preload_min
    with open(os.devnull, "w") as sink:
        res = simulate(
            mech,
            traj,
            controller=controller,
            time_step=time_step,
            allocation=AllocationSettings(**settings),
            t_end=float(traj.t[0]) + duration,
            cross_check=False,
            stream=sink,
            keep_series=False,
            model=None if factor == 1.0 else scaled_masses(mech, factor),
            disturbance=None if pulse is None else Disturbance(pulse[0], pulse[1], pulse[2]),
        )
    bl = res.summary.backlash
    return BacklashRun(
        mechanism=mechanism,
        move=move,
        allocation=allocation,
        controller=controller,
        crossings=bl.total_crossings,
        crossings_per_motor=tuple(int(c) for c in bl.crossings),
        max_time_in_gap=float(max(bl.time_in_gap)),
        max_position_error=float(res.max_position_error),
        max_impact=float(max(bl.impact_torque)),
        stopped=res.stopped,
    )


@functools.cache
def backlash_study(time_step: float = STUDY_TIME_STEP) -> tuple[BacklashRun, ...]:
    """Every run of the study (4rrr-geared: 2 moves x 3 allocations; 3rrr-geared: 2 moves,
    min-norm, its only allocation), computed-torque, and open loop (feedforward) for min-norm
    and the held pattern: the crossings the torque reversals alone cause. Cached per process."""
    held = "power, held pattern, tau_min 0.1"
    h = time_step
    runs = [
        backlash_run("4rrr-geared", move, alloc, time_step=h)
        for move in MOVES
        for alloc in ALLOCATIONS
    ]
    runs += [backlash_run("3rrr-geared", move, "min-norm", time_step=h) for move in MOVES]
    for mech, allocs in (("4rrr-geared", ("min-norm", held)), ("3rrr-geared", ("min-norm",))):
        runs += [
            backlash_run(mech, move, a, controller="feedforward", time_step=h)
            for move in MOVES
            for a in allocs
        ]
    return tuple(runs)


@dataclass(frozen=True)
class PreloadBisection:
    """The smallest mu_min (N m) of ``power, mu >= mu_min`` per sample with zero crossings.

    Attributes:
        lo, hi: the final bracket: crossings at ``lo`` (or lo = 0), none at ``hi``; hi is NaN
            when even :data:`BISECTION_HI_MAX` crosses.
        runs: (mu_min, crossings) of every run, in order.
    """

    move: str
    scenario: str
    lo: float
    hi: float
    runs: tuple[tuple[float, int], ...]
    time_step: float = STUDY_TIME_STEP


@functools.cache
def preload_bisection(
    move: str, scenario: str = "nominal", time_step: float = STUDY_TIME_STEP
) -> PreloadBisection:
    """Bisect mu_min on 4rrr-geared (computed-torque) for zero flank crossings (a stopped or
    diverged run counts as crossing)."""
    alloc = "power, mu >= 0.2"

    def crossings(mu: float) -> int:
        r = backlash_run("4rrr-geared", move, alloc, scenario, preload_min=mu, time_step=time_step)
        return r.crossings if r.stopped is None else 10**9

    runs = []
    hi = BISECTION_HI
    while True:
        c = crossings(hi)
        runs.append((hi, c))
        if c == 0:
            break
        if hi >= BISECTION_HI_MAX:
            return PreloadBisection(move, scenario, hi, math.nan, tuple(runs), time_step)
        hi *= 2.0
    lo = 0.0 if hi == BISECTION_HI else hi / 2.0
    while hi - lo > BISECTION_TOL:
        mid = 0.5 * (lo + hi)
        c = crossings(mid)
        runs.append((mid, c))
        lo, hi = (lo, mid) if c == 0 else (mid, hi)
    return PreloadBisection(move, scenario, lo, hi, tuple(runs), time_step)


def bisection_table(
    scenarios: tuple[str, ...] = tuple(SCENARIOS), time_steps: tuple[float, ...] = STUDY_TIME_STEPS
) -> list[str]:
    """The preload bisections as Markdown table rows, one per (move, scenario, h)."""
    lines = [
        "| move | scenario | h (s) | smallest mu_min with zero crossings (N m) "
        "| runs (mu_min: crossings) |",
        "|---|---|---|---|---|",
    ]
    for move in MOVES:
        for sc in scenarios:
            for h in time_steps:
                b = preload_bisection(move, sc, h)
                runs = ", ".join(f"{mu:.4g}: {c}" for mu, c in b.runs)
                val = f"> {b.lo:g}" if math.isnan(b.hi) else f"{b.lo:.4g} .. {b.hi:.4g}"
                lines.append(f"| {move} | {sc} | {h:g} | {val} | {runs} |")
    return lines


def _figure(run: BacklashRun, fmt, get) -> str:
    """A run's figure, or why it has none (a stopped or diverged run gives no result)."""
    if run.stopped:
        return "diverged" if run.stopped.startswith("diverged") else "stopped"
    return fmt(get(run))


#: The study's columns: header, format, getter.
_COLUMNS = (
    ("crossings", str, lambda r: r.crossings),
    ("longest time in gap (s)", lambda v: f"{v:.3g}", lambda r: r.max_time_in_gap),
    ("peak error (mm)", lambda v: f"{v:.3g}", lambda r: r.max_position_error * 1e3),
    ("largest impact (N m)", lambda v: f"{v:.3g}", lambda r: r.max_impact),
)
STUDY_HEADER = ("mechanism", "move", "allocation", "controller", *(c[0] for c in _COLUMNS))


def study_rows(runs_per_step: list[tuple[BacklashRun, ...]]) -> list[list[str]]:
    """Table rows of the same runs at several steps: each figure as ``a / b`` (h, h / 2), one
    value where they agree to the digits shown."""
    rows = []
    for rs in zip(*runs_per_step, strict=True):
        r = rs[0]
        figs = []
        for _, fmt, get in _COLUMNS:
            vals = [_figure(x, fmt, get) for x in rs]
            figs.append(vals[0] if len(set(vals)) == 1 else " / ".join(vals))
        rows.append([r.mechanism, r.move, r.allocation, r.controller, *figs])
    return rows


def study_table(time_steps: tuple[float, ...] = STUDY_TIME_STEPS) -> list[str]:
    """The study as Markdown table rows (for the docs and the report): each figure at h and
    h / 2 as ``a / b`` (one value where they agree to the digits shown)."""
    lines = ["| " + " | ".join(STUDY_HEADER) + " |", "|" + "---|" * len(STUDY_HEADER)]
    for row in study_rows([backlash_study(h) for h in time_steps]):
        lines.append("| " + " | ".join(row) + " |")
    return lines


def verification_checks():
    """The ``drive-backlash-*`` rows of ``rrr-drake verify`` (see :mod:`rrr_drake.checks`).

    Both are expectations (kind ``expectation``): a study's verdict against a stated target,
    not two computations of one quantity compared.

    * ``drive-backlash/held-pattern``: the held-pattern preload on 4rrr-geared crosses no gap on
      the circle (a count: target 0 crossings). The crossings are counted from the mesh's
      flank in Drake's simulated state, not from the planned torques' signs.
    * ``drive-backlash/min-norm``: min-norm crosses at least once on the circle (its torques
      reverse), and the held pattern's peak tracking error is below min-norm's (max_rel is
      that ratio, target < 1).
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
            max_rel=math.nan,  # a count, bounded on max_abs; no relative error to speak of
            tol=0.0,
            note=(
                "4rrr-geared, computed-torque, power mu >= 0.2 N m held pattern, tau_min 0.1: "
                + "; ".join(f"{r.move} {r.crossings} crossings" for r in held)
            ),
            kind="expectation",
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
            kind="expectation",
            unit="crossings",
            tol_on="rel",
        )
    )
    return rows
