"""Report section: the backlash study (does the internal preload keep the gears loaded?)."""

from __future__ import annotations

from rrr_drake.document import Para, Section, Table


def section_drives() -> Section:
    """The study of :mod:`rrr_drake.drive_studies` as one table with its reading."""
    from rrr_drake.drive_studies import STUDY_TIME_STEP, backlash_study

    runs = backlash_study()
    rows = [
        [
            r.mechanism,
            r.move,
            r.allocation,
            str(r.crossings),
            f"{r.max_time_in_gap:.4g}",
            f"{r.max_position_error * 1e3:.4g}",
            f"{r.max_impact:.3g}",
        ]
        for r in runs
    ]
    header = [
        "mechanism", "move", "allocation", "crossings", "longest time in gap (s)",
        "peak error (mm)", "largest impact (N m)",
    ]  # fmt: skip
    return Section(
        id="drives",
        title="Gears with backlash: the preload in the simulation",
        blocks=[
            Para(
                "Each drive is a rotor on its own joint coupled to link i1 by a gear mesh with "
                "play (a spring-damper on either flank that never pulls) and rotor friction; "
                f"computed-torque control at h = {STUDY_TIME_STEP:g} s, damping the motors' "
                "rates. A crossing is a change of the loaded flank (+1 to -1 or back); the "
                "impact torque is the largest mesh torque within one mesh period of a contact "
                "made from inside the gap."
            ),
            Table(header=header, rows=rows, caption="Backlash crossings per allocation."),
            Para(
                "Min-norm lets every torque pass through zero where the motion reverses, and "
                "the feedback then hunts across the gap (a limit cycle with repeated impacts). "
                "The held sign pattern with mu >= 0.2 N m and the 0.1 N m dead band keeps "
                "every motor's torque away from zero, so the teeth stay on one flank. The "
                "3-RRR has no internal force to preload: its torques are fixed by the motion."
            ),
        ],
    )
