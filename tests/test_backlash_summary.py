"""The running backlash counters on hand-made flank sequences with known answers."""

from __future__ import annotations

import math

import numpy as np

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.simulation import BacklashSummary
from rrr_drake.studies.drive_studies import scaled_masses


def _run(flanks, torques, *, window=2, h=0.1, geared=(True, False)):
    s = BacklashSummary(geared=np.array(geared), impact_steps=np.array([window, 0]), h=h)
    for f, t in zip(flanks, torques, strict=True):
        s.add(np.array([f, 1.0]), np.array([t, 9.0]))
    return s


def test_crossings_count_flank_changes_across_the_gap_only():
    # +1, gap, -1 (a crossing), gap, -1 (a separation, no crossing), +1 (a crossing).
    flanks = [1, 0, 0, -1, 0, -1, 1]
    s = _run(flanks, [0.5, 0, 0, -3.0, 0, -0.2, 0.4])
    assert s.crossings_per_motor[0] == 2
    assert math.isclose(s.time_in_gap[0], 3 * 0.1)
    # A direct drive has no figures.
    assert math.isnan(s.crossings_per_motor[1]) and math.isnan(s.impact_torque[1])
    assert s.total_crossings == 2


def test_impact_is_the_peak_within_the_window_after_a_contact_from_the_gap():
    # Contact from the gap at step 2 (window of 2 steps: steps 2 and 3), then a steady load.
    flanks = [1, 0, 1, 1, 1, 1]
    torques = [7.0, 0.0, 0.5, 2.5, 1.0, 8.0]
    s = _run(flanks, torques)
    assert s.impact_torque[0] == 2.5  # the 7 N m start and the later 8 N m are loads
    assert s.crossings_per_motor[0] == 0


def test_scaled_masses_scales_every_mass_and_inertia_only():
    m = load_mechanism("4rrr-geared")
    s = scaled_masses(m, 1.1)
    for a, b in zip(m.chains, s.chains, strict=True):
        for la, lb in ((a.link1, b.link1), (a.link2, b.link2)):
            assert lb.mass == la.mass * 1.1 and lb.inertia == la.inertia * 1.1
            assert lb.length == la.length and lb.com == la.com
        assert b.drive.rotor_inertia == a.drive.rotor_inertia * 1.1
        assert b.drive.gear_ratio == a.drive.gear_ratio and b.base == a.base
    assert s.platform.mass == m.platform.mass * 1.1
    assert s.platform.inertia == m.platform.inertia * 1.1
