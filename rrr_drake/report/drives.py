"""Report section: the backlash study (does the internal preload keep the gears loaded?)."""

from __future__ import annotations

import math

from rrr_drake.document import Para, Section, Table


def section_drives(*, quick: bool = False, bisection: bool = False) -> Section:
    """The study of :mod:`rrr_drake.studies.drive_studies` with its reading.

    Args:
        quick: only the circle's min-norm and held-pattern runs (those of the verification rows).
        bisection: add the bisection of the smallest preload with zero crossings (about 50
            geared runs, minutes); without it the section says how to get it.
    """
    from rrr_drake.studies.drive_studies import (
        MOVES,
        SCENARIOS,
        STUDY_HEADER,
        STUDY_TIME_STEP,
        STUDY_TIME_STEPS,
        backlash_run,
        backlash_study,
        preload_bisection,
        study_rows,
    )

    held = "power, held pattern, tau_min 0.1"
    steps = STUDY_TIME_STEPS[:1] if quick else STUDY_TIME_STEPS
    if quick:  # the verification's two runs, at h only (h / 2 doubles their cost)
        per_step = [
            tuple(
                backlash_run("4rrr-geared", "circle-0.5s", a, time_step=h)
                for a in ("min-norm", held)
            )
            for h in steps
        ]
    else:
        per_step = [backlash_study(h) for h in steps]
    rows = study_rows(per_step)
    header = list(STUDY_HEADER)
    return Section(
        id="drives",
        title="Gears with backlash: the preload in the simulation",
        blocks=[
            Para(
                "Each drive is a rotor on its own joint coupled to link i1 by a gear mesh with "
                "play (a spring-damper on either flank that never pulls) and rotor friction; "
                "computed-torque control at the default bandwidth (half the largest stable "
                f"one), damping the motors' rates, at h = {STUDY_TIME_STEP:g} s and at h / 2: "
                "each figure is given as a / b for the two steps (one value where they agree "
                "to the digits shown; a figure that moves is not converged"
                + ("; this quick report shows h only" if quick else "")
                + "). A crossing is a "
                "change of the loaded flank (+1 to -1 or back); the "
                "impact torque is the largest mesh torque within one mesh period of a contact "
                "made from inside the gap."
            ),
            Table(header=header, rows=rows, caption="Backlash crossings per allocation."),
            _bisection_table(MOVES, SCENARIOS, preload_bisection)
            if bisection
            else Para(
                "How much preload is enough (a bisection of mu_min, nominal, with the "
                "controller's model 10 % heavy, and with a disturbance pulse) takes about 50 "
                "geared simulations: `rrr-drake report --drive-bisection` adds it here; "
                "docs/drives.md quotes its result."
            ),
            Para(
                "Open loop (feedforward), min-norm crosses exactly where a motor's torque "
                "reverses; the held pattern never. Under computed-torque an opening mesh "
                "rings: once it opens, the rotor is free in the gap (link i1 stays held by its "
                "closed chain) and the position loop drives it across onto the other flank. "
                "The closer the bandwidth is to the loop's stability limit, the harder the "
                "impacts. The held sign pattern with mu >= 0.2 N m and the 0.1 N m dead band "
                "keeps every torque away from zero, so no mesh opens and the tracking error "
                "stays below a micrometre. The 3-RRR has no internal force to preload: its "
                "torques reverse where the motion asks, and it crosses."
            ),
        ],
    )


def _bisection_table(moves, scenarios, bisect) -> Table:
    from rrr_drake.studies.drive_studies import STUDY_TIME_STEPS

    rows = []
    for move in moves:
        for sc in scenarios:
            for h in STUDY_TIME_STEPS:
                b = bisect(move, sc, h)
                val = f"> {b.lo:g}" if math.isnan(b.hi) else f"{b.lo:.3g} .. {b.hi:.3g}"
                runs = ", ".join(f"{mu:.3g}: {c}" for mu, c in b.runs)
                rows.append([move, sc, f"{h:g}", val, runs])
    return Table(
        header=[
            "move",
            "scenario",
            "h (s)",
            "smallest mu_min, zero crossings (N m)",
            "runs (mu: crossings)",
        ],
        rows=rows,
        caption="How much preload is enough: bisection of power's mu_min on 4rrr-geared.",
    )
