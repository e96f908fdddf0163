"""Input shaping of a retimed motion (``rrr-drake retime --shape``).

Independent checks: the internal mesh mode against its closed form sqrt(k / (N^2 I_r)) (in it
the links stand still, so only the rotors and the mesh springs move); the zero-vibration
property against a numerical integration of the mode (scipy's solve_ivp), not against the
shaper's own formula; the shaped motion's feasibility against per-sample LPs (scipy HiGHS)
over the torques. Exact identities: the shaped motion is rest to rest along the same path, its
duration is the optimum's plus the shaper's, and its positions integrate its velocities.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_cli
from scipy.integrate import solve_ivp
from test_retime import _lp_usage

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import point_to_point, trajectory_to_csv
from rrr_drake.report.retime import CHECK_BANDWIDTH_HZ
from rrr_drake.retime import RetimeSettings, retime
from rrr_drake.retime.shaping import Mode, mesh_modes, zv_impulses, zv_shaper

ASYM = Path(__file__).parent / "mechanisms" / "asym4-geared-limits.toml"

#: eigh of a 7 x 7 pencil: the closed form is met to round-off, scaled by the largest w^2.
MODE_REL = 1.0e-9
#: The ZV shaper leaves the mode at rest after the step: the integrated residual amplitude,
#: relative to the unshaped one (about 1), is at the integrator's tolerance (rtol 1e-10).
ZV_RESIDUAL = 1.0e-6
#: A mode 5 % off the shaper's frequency keeps a residual near |cos(pi r / 2)| = 0.08: more
#: than ZV_RESIDUAL, much less than the unshaped step's 1 (the shaper is not robust to more).
DETUNED_RESIDUAL = 0.15
#: At 10 % off, ZV leaves |cos(0.55 pi)| = 0.16 of the step and ZVD its square, 0.02: ZVD
#: must be at least this much quieter.
ZVD_GAIN = 0.2
#: Positions against the trapezoidal integral of velocities on the shaped samples, m: the
#: move is a straight line in the pose and s'' is constant between samples, so the trapezoid
#: is exact up to round-off on a 20 mm path.
INTEGRAL_ABS = 1.0e-12
#: The contract: tracking within 0.5 mm; the presets' output torque limit, N m; the plant's
#: step, about the default 1e-4 s, adjusted to divide the retimed duration.
TRACKING_MM = 0.5
LIMIT = 20.0
STEP = 1.0e-4
#: The LP and the projected rows agree on feasibility to this usage (HiGHS tolerances).
LP_USAGE_TOL = 1.0e-6


def test_internal_mesh_mode_of_equal_drives_is_the_rotor_against_its_spring():
    """With four equal drives the rotors moving along the null direction of J^T load no link:
    omega = sqrt(k / (N^2 I_r)) exactly, the lowest of the n mesh modes (the others move the
    platform against the links' inertia too)."""
    mech = load_mechanism("4rrr-geared")
    d = mech.chains[0].drive
    w_ref = math.sqrt(d.mesh_stiffness / d.reflected_inertia)
    for pose in ((0.0, 0.0, 0.0), (0.03, -0.02, 0.1)):
        modes = mesh_modes(mech, pose)
        assert len(modes) == 4
        w = 2.0 * math.pi * modes[0].frequency_hz
        assert abs(w - w_ref) <= MODE_REL * 2.0 * math.pi * modes[-1].frequency_hz
        assert all(m.frequency_hz > modes[0].frequency_hz for m in modes[1:])
        assert all(0.0 < m.damping < 0.1 for m in modes)


def _residual(mode: Mode, t_imp, A, f_true: float) -> float:
    """Amplitude of the free vibration of a mode (frequency f_true, the mode's damping) after
    a unit step applied in the impulses' shares, by numerical integration."""
    w, z = 2.0 * math.pi * f_true, mode.damping
    end = float(t_imp[-1])

    def rhs(t, y):
        force = float(np.sum(A[t_imp <= t]))
        return [y[1], w * w * (force - y[0]) - 2.0 * z * w * y[1]]

    sol = solve_ivp(
        rhs, (0.0, end + 1e-9), [0.0, 0.0], rtol=1e-10, atol=1e-12, max_step=end / 2000 or None,
        t_eval=[end + 1e-9],
    )  # fmt: skip
    e, v = sol.y[0, -1] - 1.0, sol.y[1, -1]
    return float(math.hypot(e, v / (w * math.sqrt(1 - z * z))))


def test_zero_vibration_shaper_leaves_its_mode_at_rest():
    mode = Mode(frequency_hz=70.0, damping=0.03)
    t, A = zv_impulses(mode)
    assert abs(A.sum() - 1.0) < 1e-15
    half = 1.0 / (2 * 70.0)
    unshaped = _residual(mode, np.array([0.0, half]), np.array([1.0, 0.0]), 70.0)
    assert unshaped > 0.8  # a step rings the mode with about its own size
    assert _residual(mode, t, A, 70.0) < ZV_RESIDUAL * unshaped
    assert _residual(mode, t, A, 70.0 * 1.05) < DETUNED_RESIDUAL * unshaped


def test_convolved_shaper_nulls_every_grouped_mode():
    modes = (Mode(70.0, 0.02), Mode(95.0, 0.03), Mode(97.0, 0.03), Mode(130.0, 0.04))
    sh = zv_shaper(modes)
    assert len(sh.modes) == 3  # 95 and 97 Hz share one shaper
    assert len(sh.t) == 8 and abs(sh.A.sum() - 1.0) < 1e-14
    for m in sh.modes:  # each grouped mode is left at rest by the whole convolution
        assert _residual(m, sh.t, sh.A, m.frequency_hz) < ZV_RESIDUAL


@pytest.mark.parametrize(("spec", "tau_min"), [("4rrr-geared", 5.0), (str(ASYM), 1.0)])
def test_shaped_motion_is_rest_to_rest_longer_by_the_shaper_and_within_its_kept_margin(
    spec, tau_min
):
    mech = load_mechanism(spec)
    move = point_to_point(start=(0.0, 0.0, 0.0), end=(0.02, 0.01, 0.05), duration=1.0)
    settings = RetimeSettings(
        allocation="power", hold_pattern=True, tau_min=tau_min, margin=0.05, grid=60, shape="zv"
    )
    r = retime(mech, move, settings)
    sh = r.shaped
    tr = sh.trajectory
    assert abs(sh.time - (r.time + sh.shaper.duration)) <= 1e-12 * sh.time
    assert np.allclose(tr.x[0], move.x[0], atol=1e-12)
    assert np.allclose(tr.x[-1], move.x[-1], atol=1e-12)
    assert np.all(tr.xi[[0, -1]] == 0.0)
    trapezoid = np.cumsum(0.5 * np.diff(tr.t)[:, None] * (tr.xi[1:] + tr.xi[:-1]), axis=0)
    assert np.abs(trapezoid - (tr.x[1:] - tr.x[0])).max() < INTEGRAL_ABS
    assert 0.0 <= sh.margin_kept <= settings.margin
    usage = _lp_usage(mech, tr, pattern=r.pattern, tau_min=tau_min)
    assert usage.max() <= 1.0 - sh.margin_kept + LP_USAGE_TOL


def test_shape_without_drives_is_refused_with_one_line(tmp_path):
    r = run_cli("retime", "-m", "4rrr", "-t", "paper", "-o", "f.csv", "--shape", "zv", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "no geared drive" in r.stderr
    assert not (tmp_path / "f.csv").exists()


def test_shaped_held_pattern_keeps_the_gears_held_in_drake(tmp_path):
    """Drake (independent): the shaped held-pattern motion crosses no backlash and tracks within
    0.5 mm with the motors in their limits; the same motion unshaped crosses it. The loop runs
    at the report's check bandwidth (see CHECK_BANDWIDTH_HZ), which the simulation's stability
    check accepts."""
    move = point_to_point(start=(0.0, 0.0, 0.0), end=(0.03, 0.0, 0.0), duration=1.0)
    (tmp_path / "move.csv").write_text(trajectory_to_csv(move))
    crossings = {}
    for shape in (False, True):
        args = ["retime", "-m", "4rrr-geared", "-t", "move.csv", "-o", f"r{shape}.csv",
                "--allocation", "power", "--hold-pattern", "--tau-min", "5", "--margin", "0.05",
                "--grid", "100"] + (["--shape", "zv"] if shape else [])  # fmt: skip
        r = run_cli(*args, cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        T = np.loadtxt(tmp_path / f"r{shape}.csv", delimiter=",", skiprows=1)[-1, 0]
        h = float(T / round(T / STEP))
        s = run_cli(
            "simulate", "-m", "4rrr-geared", "-t", f"r{shape}.csv", "-o", "sim.csv",
            "--allocation", "power", "--hold-pattern", "--tau-min", "5", "--preload-min", "0",
            "-H", repr(h), "--bandwidth", repr(CHECK_BANDWIDTH_HZ),
            cwd=tmp_path,
        )  # fmt: skip
        assert s.returncode == 0, s.stdout + s.stderr
        crossings[shape] = int(re.search(r"total (\d+) crossings", s.stdout).group(1))
        if shape:
            err_mm = float(re.search(r"position error\s+max ([0-9.e-]+) mm", s.stdout).group(1))
            assert err_mm < TRACKING_MM
            rows = np.genfromtxt(tmp_path / "sim.csv", delimiter=",", names=True)
            tau = np.stack([rows[f"tau_{i}"] for i in range(1, 5)], axis=1)
            assert np.abs(tau).max() <= LIMIT
    assert crossings[True] == 0
    assert crossings[False] > 0  # the check can fail: the optimum itself rings the meshes


def test_zvd_shaper_is_flat_in_the_frequency_error():
    """ZVD (each ZV twice) leaves a 10 % detuned mode far quieter than ZV (integrated)."""
    mode = Mode(frequency_hz=70.0, damping=0.03)
    zv, zvd = zv_shaper((mode,), "zv"), zv_shaper((mode,), "zvd")
    assert len(zvd.t) == 3 and abs(zvd.duration - 2 * zv.duration) < 1e-12
    assert _residual(mode, zvd.t, zvd.A, 70.0) < ZV_RESIDUAL
    off_zv = _residual(mode, zv.t, zv.A, 77.0)
    off_zvd = _residual(mode, zvd.t, zvd.A, 77.0)
    assert off_zvd < ZVD_GAIN * off_zv


def test_a_shaped_motion_over_the_limits_names_the_limit_and_a_sample_that_exceeds_it():
    """At margin 0 the shaped paper move exceeds the limits; the line names the limit and the
    time, and there the LP over the torques (HiGHS, sharing nothing with the projection)
    needs more than the limits: usage > 1 at that sample."""
    import re

    from rrr_drake.description.trajectory import preset
    from rrr_drake.retime.shaping import shaped_excess

    mech = load_mechanism("4rrr-geared")
    r = retime(mech, preset("paper"), RetimeSettings(grid=60, shape="zv"))
    sh = r.shaped
    assert sh.margin_kept < 0
    text = shaped_excess(mech, r.path, sh.profile, RetimeSettings().limits(mech.n))
    m = re.fullmatch(r"output torque limit \(motor [\d, ]+\) at t = (\S+) s \(s = \S+ mm\)", text)
    assert m, text
    k = int(np.argmin(np.abs(sh.trajectory.t - float(m.group(1)))))
    usage = _lp_usage(mech, sh.trajectory)
    assert usage[k] > 1.0 + LP_USAGE_TOL, (usage[k], usage.max())
