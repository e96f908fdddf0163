"""The closed loop with drives: the linearised stability verdict, the refusal of an unstable
bandwidth, the divergence monitor, the amplifiers' saturation and the accuracy step.

Independent comparisons: the discrete period map's stability boundary against the Routh /
root locus of a hand-derived continuous characteristic polynomial; the verdict on the
untuned 4-RRR against Drake's simulation of it (40 Hz diverges there).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset
from rrr_drake.simulation import Disturbance, Gains, build_simulation, make_plan, run, simulate
from rrr_drake.simulation.drives import (
    MotorSaturation,
    drive_step_warning,
    largest_accurate_step,
)
from rrr_drake.simulation.stability import LoopModel, period_map

HERE = Path(__file__).resolve().parent
#: The asymmetric 4-RRR with every drive at N = 40 (no default was tuned on it).
N40 = str(HERE / "mechanisms" / "asym4-geared-n40.toml")
HELD = ["--allocation", "power", "--preload-min", "0.2", "--tau-min", "0.1", "--hold-pattern"]

#: The discrete boundary at h = 1e-6 s against the continuous one: the step shifts it by
#: O(h omega) ~ 1e-3 for omega ~ 1e3 rad/s, the bisections stop at 1e-4; 1 % covers both.
BOUNDARY_RTOL = 1e-2


def _two_inertia(Jr, Jl, k, c) -> LoopModel:
    """One rotor (Jr) and one link (Jl) coupled by a mesh (k, c), computed-torque on the
    link's position and the rotor's rate: u = (Jr + Jl) (-Kp theta_l - Kd theta_r')."""
    S = np.array([[1.0, -1.0], [-1.0, 1.0]])
    return LoopModel(
        M=np.diag([Jr, Jl]), K=k * S, C=c * S, B=np.array([[1.0], [0.0]]),
        U=np.array([[Jr + Jl]]), S_x=np.array([[0.0, 1.0]]), S_m=np.array([[1.0, 0.0]]),
        C_comp=np.zeros((1, 2)), geared=np.array([True]),
    )  # fmt: skip


def _boundary(stable, lo=0.1, hi=2000.0) -> float:
    while hi - lo > 1e-4 * hi:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def test_period_map_boundary_matches_the_continuous_characteristic_polynomial():
    """Two-inertia loop: by hand, (Jr s^2 + M Kd s + P)(Jl s^2 + P) = P (P - M Kp), P = k + c s,
    M = Jr + Jl, i.e. Jr Jl s^4 + M (Kd Jl + c) s^3 + M (k + c Kd) s^2 + M (Kd k + Kp c) s
    + M Kp k = 0. Its roots' largest real part crosses 0 at the same bandwidth as the
    discrete period map's spectral radius crosses 1 (h small)."""
    Jr, Jl, k, c, zeta = 0.0175, 4e-3, 3.4e3, 0.37, 1.0
    lm = _two_inertia(Jr, Jl, k, c)
    M = Jr + Jl

    def continuous(f):
        w = 2 * math.pi * f
        kp, kd = w * w, 2 * zeta * w
        poly = [Jr * Jl, M * (kd * Jl + c), M * (k + c * kd), M * (kd * k + kp * c), M * kp * k]
        return np.roots(poly).real.max() < 0

    def discrete(f):
        w = 2 * math.pi * f
        Phi = period_map(lm, w * w, 2 * zeta * w, 1e-6, 1)
        return np.abs(np.linalg.eigvals(Phi)).max() <= 1.0

    f_c, f_d = _boundary(continuous), _boundary(discrete)
    assert 5.0 < f_c < 500.0  # a real boundary inside the search range
    assert f_d == pytest.approx(f_c, rel=BOUNDARY_RTOL)


def test_unstable_bandwidth_is_refused_and_drake_agrees_it_diverges(tmp_path, capsys):
    """On the untuned 4-RRR, 40 Hz is refused before the run (exit 2, one line naming the
    limiting mode, its frequency and the largest stable bandwidth, no file); simulated anyway
    in Drake (the check bypassed), the same loop diverges and the monitor stops it."""
    out = tmp_path / "n40.csv"
    argv = ["simulate", "-m", N40, "-t", "circle", "--until", "0.5", "--bandwidth", "40"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists(), err
    assert "closed-loop mode at" in err[0] and "largest stable bandwidth is" in err[0]
    f_max = float(err[0].rsplit("is ", 1)[1].split()[0])
    assert f_max < 40.0

    mech = load_mechanism(N40)
    traj = preset("circle")
    plan = make_plan(mech, traj, time_step=1e-4, t_end=float(traj.t[0]) + 0.5, with_inertia=False)
    with open(os.devnull, "w") as sink:
        setup = build_simulation(
            mech, plan, controller="computed-torque", gains=Gains(40.0), cross_check=False,
            keep_series=False, stream=sink,
        )  # fmt: skip
        res = run(setup)
    assert setup.monitor.diverged and res.stopped.startswith("diverged at t = ")


def test_a_diverged_run_exits_1_and_marks_its_csv(tmp_path, capsys):
    """A kick that throws the platform far off its path (300 N for 10 ms) is a divergence of
    the tracking error: exit 1, ``diverged at t = ...``, the rows up to then kept and the CSV's
    last line marking it; no summary figures printed."""
    out = tmp_path / "kick.csv"
    argv = ["simulate", "-m", N40, "-t", "circle", "--until", "0.1", *HELD,
            "--pulse", "0.02,0.01,0,300,0", "--no-cross-check", "--out", str(out)]  # fmt: skip
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert "diverged at t = " in cap.err and "position error" not in cap.out
    lines = out.read_text().splitlines()
    assert lines[-1].startswith("# diverged at t = ")
    t_last = float(lines[-2].split(",")[0])
    assert 0.02 < t_last < 0.1


def test_default_bandwidth_is_stable_printed_and_tracks_the_held_preload(tmp_path, capsys):
    """Without --bandwidth the run uses half the largest stable bandwidth and says so; on the
    untuned 4-RRR the held preload then tracks the circle within 1 mm with 0 crossings."""
    out = tmp_path / "held.csv"
    argv = ["simulate", "-m", N40, "-t", "circle", "--until", "0.5", *HELD, "--no-cross-check"]
    assert main([*argv, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    first = text.splitlines()[0]
    assert first.startswith("bandwidth ") and "0.5 x the largest stable" in first
    bw, f_max = float(first.split()[1]), float(first.split("stable ")[1].split()[0])
    assert bw == pytest.approx(0.5 * f_max, rel=1e-3)  # both printed to 4 digits
    err_mm = float(text.split("position error     max ")[1].split()[0])
    assert err_mm < 1.0 and "total 0 crossings" in text


def test_amplifier_clips_the_command():
    sat = MotorSaturation(np.array([0.5, math.inf]))
    ctx = sat.CreateDefaultContext()
    sat.GetInputPort("command").FixValue(ctx, [0.7, -9.0])
    np.testing.assert_array_equal(sat.GetOutputPort("actuation").Eval(ctx), [0.5, -9.0])


#: The motors' limit above the plan's peak motor torque: the calm run's feedback corrects
#: micrometres (held preload) and stays far inside this 20 % headroom.
LIMIT_HEADROOM = 1.2


def test_motor_saturation_is_counted_where_feedback_asks_beyond_the_limit():
    """4rrr-geared with its motors limited 20 % above the plan's peak motor torque over the
    circle's first 0.1 s (held preload): the calm run saturates no step; a 5 ms platform
    kick makes the feedback ask for more, the amplifiers clip it and count the steps, and the
    run goes on."""
    from rrr_drake.dynamics.drives import motor_torques
    from rrr_drake.simulation import AllocationSettings

    base = load_mechanism("4rrr-geared")
    traj = preset("circle")
    alloc = AllocationSettings(method="power", preload_min=0.2, tau_min=0.1, hold_pattern=True)
    h, t_end = 2.5e-4, float(traj.t[0]) + 0.1
    plan = make_plan(base, traj, time_step=h, allocation=alloc, t_end=t_end, with_inertia=False)
    peak = np.abs(motor_torques(base, plan.tau, plan.theta_dot, plan.theta_ddot)).max()
    limit = LIMIT_HEADROOM * peak
    mech = replace(base, chains=tuple(replace(c, motor_torque_limit=limit) for c in base.chains))
    kw = dict(controller="computed-torque", time_step=h, t_end=t_end, allocation=alloc,
              cross_check=False, keep_series=False)  # fmt: skip
    kick = Disturbance(0.03, 0.005, (0.0, 100.0, 0.0))
    with open(os.devnull, "w") as sink:
        calm = simulate(mech, traj, stream=sink, **kw)
        kicked = simulate(mech, traj, stream=sink, disturbance=kick, **kw)
    assert calm.stopped is None and calm.summary.backlash.saturated_steps.sum() == 0
    assert kicked.stopped is None and kicked.summary.backlash.saturated_steps.sum() > 0


def test_accuracy_step_warns_above_and_not_below():
    mech = load_mechanism("4rrr-geared")
    h_acc = largest_accurate_step(mech)
    assert drive_step_warning(mech, 0.99 * h_acc) is None
    msg = drive_step_warning(mech, 1.01 * h_acc)
    assert msg is not None and "accuracy step" in msg and "\n" not in msg


def test_held_pattern_crosses_nothing_at_the_largest_unwarned_step_and_at_half():
    """4rrr-geared, the 1 s preload move, held pattern: 0 crossings at the largest step that
    divides 1 s and draws no accuracy warning, and at half of it (the figure is converged)."""
    from rrr_drake.studies.drive_studies import backlash_run

    mech = load_mechanism("4rrr-geared")
    h = 1.0 / math.ceil(1.0 / largest_accurate_step(mech))
    assert drive_step_warning(mech, h) is None
    for step in (h, h / 2):
        r = backlash_run("4rrr-geared", "preload-1s", "power, held pattern, tau_min 0.1",
                         time_step=step)  # fmt: skip
        assert r.stopped is None and r.crossings == 0, (step, r)
