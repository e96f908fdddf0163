"""Trajectories: the paper's move, rest-to-rest, circle, CSV files and their errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rrr_drake.description.trajectory import (
    CSV_COLUMNS,
    PAPER_ACCELERATION,
    PAPER_DURATION,
    PRESETS,
    Trajectory,
    check_consistency,
    circle,
    constant_acceleration,
    load_trajectory,
    parse_trajectory_csv,
    point_to_point,
    preset,
    resample,
    trajectory_to_csv,
    trapezoid_error_bound,
)
from rrr_drake.errors import RRRError, TrajectoryError

#: Closed-form values (positions of 0.01-0.1 m, products of a few exact binary fractions):
#: equal to a few ulps.
EXACT_TOL = 1e-15

#: Central differences of the analytic evaluators: five-point stencil, step 1e-4 s on motions
#: whose time scale is >= 0.04 s (paper) and 2 s / 2 pi (circle): truncation (h w)^4 / 30 ~
#: 1e-15 relative, rounding eps |x| / h ~ 1e-13 m/s; 1e-8 relative to the largest derivative.
FD_STEP = 1e-4
FD_RTOL = 1e-8

#: Closed forms involving sqrt(3), pi or sin (peak acceleration, circle radius): the library and
#: the test round differently, a few ulps relative.
CLOSED_FORM_RTOL = 1e-14

#: Cubic Hermite interpolation of the sampled circle (h = 5 ms) between its samples: h^4 / 384
#: max|x^(4)| with r w^4 = 0.03 pi^4 ~ 2.9 m/s^4 gives ~5e-12 m, and 0.3 pi^4 ~ 29 rad/s^4 on
#: phi ~5e-11 rad (4.4e-11 measured); velocities one order of h less accurate (1.4e-10 rad/s
#: measured). Bounds 20x and 70x above.
HERMITE_POS_ATOL = 1e-9  # m (and rad)
HERMITE_VEL_ATOL = 1e-8  # m/s (and rad/s)


def _d1(f, t, h=FD_STEP):
    return (8 * (f(t + h) - f(t - h)) - (f(t + 2 * h) - f(t - 2 * h))) / (12 * h)


def _check_derivatives(traj: Trajectory, t: np.ndarray) -> None:
    x = lambda tt: traj.at(tt)[0]  # noqa: E731
    xi = lambda tt: traj.at(tt)[1]  # noqa: E731
    for got, fd in ((traj.at(t)[1], _d1(x, t)), (traj.at(t)[2], _d1(xi, t))):
        scale = max(np.abs(got).max(), 1e-300)
        assert np.max(np.abs(got - fd)) <= FD_RTOL * scale


# --------------------------------------------------------------------------- presets


def test_paper_move_covers_78_4_mm_at_10_g():
    traj = preset("paper")
    assert PAPER_ACCELERATION == 98.0 and PAPER_DURATION == 0.04
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(0.04, abs=EXACT_TOL)
    # From rest at the origin with constant 98 m/s^2 along +x: s = a t^2 / 2, v = a t.
    np.testing.assert_array_equal(traj.x[0], 0.0)
    np.testing.assert_array_equal(traj.xi[0], 0.0)
    np.testing.assert_array_equal(traj.xi_dot, np.tile([98.0, 0.0, 0.0], (traj.n_samples, 1)))
    assert traj.x[-1, 0] == pytest.approx(0.5 * 98.0 * 0.04**2, abs=EXACT_TOL)
    assert traj.x[-1, 0] == pytest.approx(0.0784, abs=EXACT_TOL)  # not the 80 mm of the text
    assert traj.xi[-1, 0] == pytest.approx(3.92, abs=EXACT_TOL)
    np.testing.assert_allclose(traj.x[:, 0], 49.0 * traj.t**2, rtol=0, atol=EXACT_TOL)
    np.testing.assert_array_equal(traj.x[:, 1:], 0.0)
    np.testing.assert_array_equal(traj.xi[:, 1:], 0.0)
    assert traj.wrench is None


def test_point_to_point_is_rest_to_rest():
    traj = preset("preload")
    assert traj.t[-1] == 6.0
    np.testing.assert_array_equal(traj.x[0], 0.0)
    np.testing.assert_allclose(traj.x[-1], [0.08, 0.0, 0.0], atol=EXACT_TOL)
    for a in (traj.xi, traj.xi_dot):
        np.testing.assert_allclose(a[[0, -1]], 0.0, atol=EXACT_TOL)
    # Quintic 10 s^3 - 15 s^4 + 6 s^5: half-way at half time, peak speed 15/8 d/T,
    # peak acceleration 10 / sqrt(3) d / T^2 at s = (3 -+ sqrt 3) / 6.
    mid = traj.at(np.array([3.0]))
    np.testing.assert_allclose(mid[0][0], [0.04, 0, 0], atol=EXACT_TOL)
    np.testing.assert_allclose(mid[1][0], [15 / 8 * 0.08 / 6, 0, 0], atol=EXACT_TOL)
    s_peak = (3 - np.sqrt(3)) / 6
    acc = traj.at(np.array([6 * s_peak]))[2][0, 0]
    assert acc == pytest.approx(10 / np.sqrt(3) * 0.08 / 36, rel=CLOSED_FORM_RTOL)
    assert np.all(np.diff(traj.x[:, 0]) > 0)  # monotone
    assert np.max(np.abs(traj.xi_dot[:, 0])) <= acc * (1 + CLOSED_FORM_RTOL)


def test_point_to_point_general():
    start, end = (0.01, -0.02, 0.1), (-0.03, 0.015, -0.2)
    traj = point_to_point(start=start, end=end, duration=1.5, n_samples=31, name="p2p")
    np.testing.assert_allclose(traj.x[0], start, atol=EXACT_TOL)
    np.testing.assert_allclose(traj.x[-1], end, atol=EXACT_TOL)
    np.testing.assert_allclose(traj.xi[[0, -1]], 0.0, atol=EXACT_TOL)
    # Straight line in pose space: x - start is parallel to end - start.
    d = np.subtract(end, start)
    s = (traj.x - start) @ d / (d @ d)
    np.testing.assert_allclose(traj.x, start + s[:, None] * d, atol=EXACT_TOL)
    _check_derivatives(traj, np.linspace(0.01, 1.49, 40))


def test_circle_geometry_and_rotation():
    traj = circle(radius=0.03, period=2.0, phi_amplitude=0.3, center=(0.01, -0.02))
    r = np.hypot(traj.x[:, 0] - 0.01, traj.x[:, 1] + 0.02)
    np.testing.assert_allclose(r, 0.03, rtol=CLOSED_FORM_RTOL)
    np.testing.assert_allclose(traj.x[:, 2], 0.3 * np.sin(np.pi * traj.t), atol=EXACT_TOL)
    np.testing.assert_allclose(traj.x[0], traj.x[-1], atol=EXACT_TOL)  # one closed turn
    np.testing.assert_allclose(traj.xi[0], traj.xi[-1], atol=EXACT_TOL)
    assert traj.t[-1] == 2.0


def test_sway_is_one_cycle_along_y_through_home():
    traj = preset("sway")
    assert traj.n_samples == 601 and traj.t[0] == 0.0 and traj.t[-1] == 6.0
    # y = -0.06 sin(2 pi t / 6): home at t = 0, 3, 6 s; y = -0.06 m at 1.5 s, +0.06 m at 4.5 s.
    np.testing.assert_allclose(traj.x[:, 1], -0.06 * np.sin(np.pi * traj.t / 3), atol=EXACT_TOL)
    np.testing.assert_array_equal(traj.x[:, [0, 2]], 0.0)
    np.testing.assert_array_equal(traj.xi[:, [0, 2]], 0.0)
    x, _, _ = traj.at(np.array([0.0, 1.5, 3.0, 4.5, 6.0]))
    np.testing.assert_allclose(x[:, 1], [0.0, -0.06, 0.0, 0.06, 0.0], atol=EXACT_TOL)
    with pytest.raises(TrajectoryError, match="period > 0"):
        preset("sway", period=0.0)


@pytest.mark.parametrize("name", PRESETS)
def test_derivatives_match_finite_differences(name):
    traj = preset(name)
    T = traj.t[-1]
    t = np.linspace(0.05 * T, 0.95 * T, 50)
    _check_derivatives(traj, t)
    # The sampled arrays are the evaluator at the sample times.
    x, xi, xi_dot = traj.at(traj.t)
    np.testing.assert_array_equal(x, traj.x)
    np.testing.assert_array_equal(xi, traj.xi)
    np.testing.assert_array_equal(xi_dot, traj.xi_dot)


def test_sampled_trajectory_derivatives_match_finite_differences_of_x():
    """Central differences of the sampled x of the circle against its xi, xi_dot."""
    traj = circle(n_samples=4001)
    h = traj.t[1] - traj.t[0]
    x = traj.x
    v_fd = (x[2:] - x[:-2]) / (2 * h)
    a_fd = (x[2:] - 2 * x[1:-1] + x[:-2]) / h**2
    # Second-order central differences: error h^2 |x^(3)| / 6 with h = 5e-4 s and |x^(3)| <=
    # 0.3 pi^3 (phi's amplitude at w = pi rad/s, the largest); twice that bound (rounding).
    tol = h**2 * np.pi**3 * 0.3 / 6 * 2
    np.testing.assert_allclose(v_fd, traj.xi[1:-1], rtol=0, atol=tol)
    np.testing.assert_allclose(a_fd, traj.xi_dot[1:-1], rtol=0, atol=tol * np.pi)


def test_preset_options_and_errors():
    assert preset("paper", n_samples=11).n_samples == 11
    with pytest.raises(TrajectoryError, match="unknown trajectory preset 'zigzag'"):
        preset("zigzag")
    for fn in (constant_acceleration, point_to_point):
        with pytest.raises(TrajectoryError, match="duration > 0"):
            fn(duration=0.0)
        with pytest.raises(TrajectoryError, match="n_samples >= 2"):
            fn(n_samples=1)
    with pytest.raises(TrajectoryError, match="period > 0"):
        circle(period=-1.0)


def test_subsample_and_wrench():
    traj = preset("paper")
    sub = traj.subsample(7)
    assert sub.t[0] == 0.0 and sub.t[-1] == traj.t[-1]
    np.testing.assert_array_equal(sub.t[1], traj.t[7])
    w = traj.with_wrench([1.0, 2.0, 3.0])
    assert w.wrench.shape == (traj.n_samples, 3) and np.all(w.wrench[:, 2] == 3.0)
    assert traj.wrench is None  # unchanged (frozen)


def test_trajectory_validation():
    t = np.array([0.0, 1.0, 2.0])
    z = np.zeros((3, 3))
    with pytest.raises(TrajectoryError, match="x has shape"):
        Trajectory(t=t, x=np.zeros((2, 3)), xi=z, xi_dot=z)
    with pytest.raises(TrajectoryError, match="strictly increasing; sample 2"):
        Trajectory(t=np.array([0.0, 1.0, 1.0]), x=z, xi=z, xi_dot=z)
    with pytest.raises(TrajectoryError, match="cannot be evaluated"):
        Trajectory(t=t, x=z, xi=z, xi_dot=z).at(t)


# --------------------------------------------------------------------------- CSV


@pytest.mark.parametrize("with_wrench", [False, True])
def test_csv_round_trip(with_wrench):
    traj = circle(n_samples=57)
    if with_wrench:
        rng = np.random.default_rng(0)
        traj = traj.with_wrench(rng.normal(size=(57, 3)))
    back = parse_trajectory_csv(trajectory_to_csv(traj), source="c.csv")
    for key in ("t", "x", "xi", "xi_dot"):
        np.testing.assert_array_equal(getattr(back, key), getattr(traj, key))
    if with_wrench:
        np.testing.assert_array_equal(back.wrench, traj.wrench)
    else:
        assert back.wrench is None
    assert back.name == "c"


def test_csv_column_order_and_spaces(tmp_path):
    traj = preset("paper", n_samples=5)
    text = trajectory_to_csv(traj)
    rows = [line.split(",") for line in text.strip().splitlines()]
    order = [9, 0, 3, 1, 2, 4, 6, 5, 8, 7]
    shuffled = "\n".join(", ".join(r[j] for j in order) for r in rows)
    back = parse_trajectory_csv(shuffled)
    np.testing.assert_array_equal(back.x, traj.x)
    np.testing.assert_array_equal(back.xi_dot, traj.xi_dot)
    path = tmp_path / "p.csv"
    path.write_text(text + "\n\n")  # trailing blank lines are ignored
    np.testing.assert_array_equal(load_trajectory(path).t, traj.t)


HEADER = ",".join(CSV_COLUMNS)
ROW = "0.{k},0,0,0,0,0,0,0,0,0"


def _csv(*rows, header=HEADER):
    return "\n".join([header, *rows]) + "\n"


def _good_rows(n=4):
    return [ROW.format(k=k) for k in range(n)]


def _bad(text, *words):
    with pytest.raises(RRRError) as info:
        parse_trajectory_csv(text, source="bad.csv")
    assert isinstance(info.value, TrajectoryError)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.csv")
    for w in words:
        assert w in msg, (w, msg)


def test_csv_missing_columns():
    header = HEADER.replace(",omega", "").replace(",ay", "")
    _bad(_csv("0,0,0,0,0,0,0,0", header=header), "missing column", "omega", "ay")
    _bad(_csv(header=HEADER + ",fx,fy"), "fx, fy, mz")


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("nan", ["non-finite"]),
        ("inf", ["non-finite"]),
        ("-Infinity", ["non-finite"]),
        ("abc", ["not a number", "'abc'"]),
        ("", ["not a number"]),
        ("1,5", ["fields"]),
    ],
)
def test_csv_bad_values_name_row_and_column(value, words):
    rows = _good_rows()
    rows[2] = "0.2,0,0,0,0," + value + ",0,0,0,0"  # vy of data row 3
    if value == "1,5":
        _bad(_csv(*rows), "row 3", "11 fields", "has 10")
    else:
        _bad(_csv(*rows), "row 3", "column vy", *words)


def test_csv_bad_wrench_value():
    rows = [r + ",0,0,0" for r in _good_rows()]
    rows[1] = rows[1][: -len("0,0,0")] + "0,nan,0"
    _bad(_csv(*rows, header=HEADER + ",fx,fy,mz"), "row 2", "column fy", "non-finite")


def test_csv_times_must_increase():
    rows = _good_rows()
    rows[2] = ROW.format(k=1)  # repeats row 2's time
    _bad(_csv(*rows), "row 3", "repeated")
    rows = _good_rows()
    rows[3] = ROW.format(k=0)  # goes back
    _bad(_csv(*rows), "row 4", "decreasing")


def test_csv_row_numbers_are_consistent_across_blank_lines():
    """A blank line counts the same way for a bad value and for a bad time."""
    rows = _good_rows()
    bad_value = rows[:2] + [""] + ["0.2,0,0,0,0,x,0,0,0,0"]
    bad_time = rows[:2] + [""] + [ROW.format(k=1)]
    _bad(_csv(*bad_value), "row 4", "column vy")
    _bad(_csv(*bad_time), "row 4", "repeated")


def test_csv_empty_and_header_only(tmp_path):
    _bad("", "empty file")
    _bad(_csv(), "no data rows")
    with pytest.raises(TrajectoryError, match="no such trajectory file or preset"):
        load_trajectory(tmp_path / "none.csv")
    with pytest.raises(TrajectoryError, match="cannot read"):
        load_trajectory(tmp_path)


# ------------------------------------------------------------------ messy CSV files


def test_csv_utf8_bom_is_accepted(tmp_path):
    """Spreadsheets save "CSV UTF-8" with a byte-order mark before the header."""
    traj = preset("paper", n_samples=5)
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + trajectory_to_csv(traj).encode())
    np.testing.assert_array_equal(load_trajectory(path).x, traj.x)
    np.testing.assert_array_equal(
        parse_trajectory_csv("\ufeff" + trajectory_to_csv(traj)).t, traj.t
    )


def test_csv_semicolon_separator_is_named():
    text = trajectory_to_csv(preset("paper", n_samples=3)).replace(",", ";")
    _bad(text, "the file uses ';' as separator; expected ','")


def test_csv_upper_case_header_gets_a_hint():
    text = trajectory_to_csv(preset("paper", n_samples=3))
    header, rest = text.split("\n", 1)
    _bad(header.upper() + "\n" + rest, "unknown columns 'T' (did you mean 't'?), 'X' (did you "
         "mean 'x'?)", "'PHI' (did you mean 'phi'?)", "lower case")  # fmt: skip


def test_csv_every_unknown_column_is_named_with_its_near_miss():
    lines = trajectory_to_csv(preset("paper", n_samples=3)).strip().split("\n")
    text = "\n".join([lines[0] + ",omgea,note,Fy"] + [ln + ",1,2,3" for ln in lines[1:]])
    _bad(text, "unknown columns 'omgea' (did you mean 'omega'?), 'note', 'Fy' (did you mean "
         "'fy'?); column names are lower case; allowed columns: t, x")  # fmt: skip


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ("Fx", ["'Fx'", "lower case", "did you mean 'fx'"]),
        ("omgea", ["'omgea'", "did you mean 'omega'"]),
        ("note", ["'note'", "allowed columns: t, x, y, phi"]),
    ],
)
def test_csv_unknown_column_is_an_error(extra, words):
    """An unknown column is never dropped silently (a load named Fx would vanish)."""
    lines = trajectory_to_csv(preset("paper", n_samples=3)).strip().split("\n")
    text = "\n".join([lines[0] + "," + extra] + [ln + ",1" for ln in lines[1:]])
    _bad(text, *words)


def test_csv_repeated_column():
    _bad(_csv(header=HEADER + ",x"), "'x' appears twice")


# -------------------------------------------------------------- column consistency


def _columns_swapped(traj: Trajectory, a: int, b: int) -> str:
    """The CSV of ``traj`` with its data columns a and b (0 = t) exchanged."""
    lines = trajectory_to_csv(traj).strip().split("\n")
    out = [lines[0]]
    for ln in lines[1:]:
        f = ln.split(",")
        f[a], f[b] = f[b], f[a]
        out.append(",".join(f))
    return "\n".join(out) + "\n"


#: Steps every preset is written at by ``rrr-drake trajectory NAME --dt``: its default
#: sampling (None) and coarser ones that divide all three durations.
PRESET_STEPS = (None, 2e-3, 4e-2)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("dt", PRESET_STEPS)
def test_every_preset_written_as_csv_passes_the_check(name, dt):
    traj = preset(name)
    if dt is not None and dt < traj.t[-1]:
        traj = resample(traj, dt=dt)
    back = parse_trajectory_csv(trajectory_to_csv(traj), source="p.csv")  # checks
    assert back.n_samples == traj.n_samples


@pytest.mark.parametrize("name", PRESETS)
def test_swapped_position_and_velocity_fail_naming_the_pair(name):
    traj = preset(name)
    col = {"paper": 1, "preload": 1, "circle": 2, "sway": 2}[name]  # a coordinate that moves
    text = _columns_swapped(traj, col, col + 3)
    with pytest.raises(TrajectoryError) as info:
        parse_trajectory_csv(text, source="swap.csv")
    msg = str(info.value)
    value, deriv = CSV_COLUMNS[col], CSV_COLUMNS[col + 3]
    assert f"columns {value} and {deriv} disagree at sample" in msg, msg
    assert "row" in msg and "difference" in msg and "--no-consistency-check" in msg
    # The check is what refused it: without it the file loads.
    parse_trajectory_csv(text, check_columns=False)


def test_swapped_velocity_and_acceleration_fail():
    _bad(_columns_swapped(preset("circle"), 5, 8), "columns", "disagree")  # vy <-> ay


def test_unit_slip_fails():
    """Positions in mm against velocities in m/s: a factor 1000."""
    traj = preset("preload")
    slipped = Trajectory(traj.t, traj.x * [1000, 1000, 1], traj.xi, traj.xi_dot, name="mm")
    with pytest.raises(TrajectoryError, match="columns x and vx disagree"):
        check_consistency(slipped)


def test_wrapped_phi_passes():
    """phi wrapped into (-pi, pi] is the same motion."""
    traj = preset("circle", phi_amplitude=5.0)
    wrapped = np.angle(np.exp(1j * traj.x[:, 2]))
    assert np.ptp(wrapped) > np.pi  # the wrap does happen
    x = np.c_[traj.x[:, :2], wrapped]
    check_consistency(Trajectory(traj.t, x, traj.xi, traj.xi_dot, name="wrapped"))


@pytest.mark.parametrize("n_samples", [11, 41, 401])
def test_trapezoid_bound_covers_the_true_error(n_samples):
    """The bound, estimated from the velocity samples alone, covers the trapezoidal rule's
    true local errors against the analytic positions (an independent computation), summed
    in absolute value, and is not vacuous: within 10 times that sum (6 is its safety factor,
    the rest the larger of two neighbouring second differences)."""
    traj = preset("circle", n_samples=n_samples)
    dt = np.diff(traj.t)
    for j in range(3):
        g = traj.xi[:, j]
        local = np.diff(traj.x[:, j]) - 0.5 * (g[1:] + g[:-1]) * dt
        true = np.r_[0.0, np.cumsum(np.abs(local))]
        bound = trapezoid_error_bound(traj.t, g)
        assert np.all(true <= bound), (j, (true - bound).max())
        assert bound[-1] <= 10 * true[-1], (j, bound[-1], true[-1])


# ------------------------------------------------------------------------ resampling


def test_resample_sampled_csv_matches_the_analytic_motion():
    """Hermite interpolation of a sampled circle against the circle's own evaluator (errors: see
    HERMITE_POS_ATOL)."""
    exact = preset("circle")
    sampled = parse_trajectory_csv(trajectory_to_csv(exact))
    assert sampled.evaluator is None
    r = resample(sampled, dt=0.008)  # not a multiple of the 5 ms samples: interpolated
    assert not np.isin(r.t[1:-1], exact.t).all()
    x, xi, _ = exact.at(r.t)
    np.testing.assert_allclose(r.x, x, rtol=0, atol=HERMITE_POS_ATOL)
    np.testing.assert_allclose(r.xi, xi, rtol=0, atol=HERMITE_VEL_ATOL)
    assert r.t[-1] == exact.t[-1] and r.n_samples == 251  # 2 s / 8 ms + 1
    check_consistency(r)


def test_resample_step_must_divide_the_duration():
    with pytest.raises(TrajectoryError, match="does not divide the duration 0.04 s") as info:
        resample(preset("paper"), dt=3e-4)
    assert "0.000298507463 s and 0.00030075188 s" in str(info.value)  # 0.04/134, 0.04/133
    with pytest.raises(TrajectoryError, match="positive"):
        resample(preset("paper"), dt=-1e-3)


_settings = settings(max_examples=60, deadline=None, derandomize=True)


@_settings
@given(
    radius=st.floats(1e-3, 0.1),
    period=st.floats(0.01, 10.0),
    phi_amplitude=st.floats(0.0, 3.0),
    n=st.integers(8, 400),
)
def test_any_sampled_circle_passes_the_check(radius, period, phi_amplitude, n):
    """No false alarm on a smooth motion sampled with 8 or more samples per period (coarser,
    the samples no longer determine the motion's third derivative)."""
    check_consistency(
        circle(radius=radius, period=period, phi_amplitude=phi_amplitude, n_samples=n)
    )


@_settings
@given(
    start=st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-1.0, 1.0)),
    end=st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-1.0, 1.0)),
    duration=st.floats(0.01, 10.0),
    n=st.integers(8, 400),
)
def test_any_sampled_rest_to_rest_move_passes_the_check(start, end, duration, n):
    check_consistency(point_to_point(start=start, end=end, duration=duration, n_samples=n))


def test_csv_windows_line_endings_are_accepted():
    traj = preset("circle", n_samples=9)
    back = parse_trajectory_csv(trajectory_to_csv(traj).replace("\n", "\r\n"))
    np.testing.assert_array_equal(back.x, traj.x)


def test_csv_trailing_comma_is_named():
    lines = trajectory_to_csv(preset("paper", n_samples=3)).strip().split("\n")
    _bad("\n".join(ln + "," for ln in lines) + "\n", "empty column name", "',' too many")
