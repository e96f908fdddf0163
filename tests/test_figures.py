"""The paper's figures: files, labels, and the findings against independent recomputation."""

from __future__ import annotations

from functools import cache

import matplotlib
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from strategies import mechanisms, sine_paths  # noqa: E402

from rrr_drake.allocation import allocate  # noqa: E402
from rrr_drake.cli import main  # noqa: E402
from rrr_drake.description.mechanism import load_mechanism  # noqa: E402
from rrr_drake.description.trajectory import load_trajectory, preset  # noqa: E402
from rrr_drake.dynamics.screw import inverse_dynamics  # noqa: E402
from rrr_drake.studies import figures as F  # noqa: E402, N812

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

#: Eq. 19 by two algorithms (the allocation's closed form by cofactors, numpy's SVD
#: pseudo-inverse here) on the presets' well-conditioned poses (cond(J) < 10): their round-off
#: is ~1e-15 of the torque scale; 1e-12 of it leaves three decades of margin.
EQ19_RTOL = 1e-12

#: Peak / trough times found on the synthetic mu curve, sampled every 0.01 s: the extremum of
#: the samples is within half a step of the true one, 0.02 s allows the finder two samples.
PEAK_T_TOL = 0.02  # s

#: Sample times of the sway move (0.01 s apart, from linspace): exact to rounding.
EXACT_T = 1e-9  # s

#: The peak reduction in percent from peaks that agree to EQ19_RTOL: 100 (p3 - p4) / p3 with
#: p3 - p4 ~ 0.1 p3 loses one decade, so 1e-10 relative; 1e-9 allowed.
PERCENT_RTOL = 1e-9

#: The preload floor of the figures' power allocation (Fig. 4-5), N m, and the dead band of the
#: reproduction (Eq. 33's tau_min), N m: the settings the findings are stated for.
MU_FLOOR = 0.2
DEAD_BAND = 0.3

#: The reproduction's mu' against the dead-band formula evaluated here (SVD null vector, SVD
#: pseudo-inverse, a division by |B'_i| ~ 0.5): both sides are rounding away from the exact
#: value, ~1e-15 of the torque scale (~1 N m) for the closed form (1.8e-15 N m measured);
#: 1e-12 N m leaves margin. The figures' closed-form backend evaluates the same per-pattern
#: bound (tau_min - s_i tau0_i) / (s_i B_i), so this is an identity between two evaluations of
#: one formula; the MathematicalProgram, which does not use it, is compared at MP_MU_ATOL.
IDENTITY_ATOL = 1e-12  # N m

#: Min-norm against power under the same bounds, both through the MathematicalProgram: each
#: stops within ~1e-10 of the torque scale (<= 1 N m here) of the bound it lands on, so their
#: difference is below 2e-10 N m; 1e-9 N m allowed (measured 7e-12).
MP_GAP_ATOL = 1e-9  # N m

#: The reproduction's figures at half the step against the figures' sampling: the findings
#: quote mu' and the swings to four significant digits (mu' in [0.6007, 1.187] N m), so a
#: converged figure moves by less than half a unit in the fourth digit, 5e-4 relative.
QUOTED_RTOL = 5e-4
#: The sampling's bound |f''| h^2 / 8 on a sampled extremum must lie well inside QUOTED_RTOL for
#: that comparison to mean convergence: 1e-4 of the figure.
SAMPLING_RTOL = 1e-4

#: The MathematicalProgram's mu' against the dead-band formula evaluated here: the solver does
#: not use the formula; it stops within ~1e-10 of the torque scale (<= 1 N m) of the dead-band
#: bound it lands on, and mu' = that torque shortfall / |B'_i| with |B'_i| >= 0.26 on this move,
#: so within ~4e-10 N m; 1e-9 N m allowed (1.3e-11 N m measured).
MP_MU_ATOL = 1e-9  # N m

#: The property test: a product B_i tau_i counts as signed when |B_i tau_i| exceeds this times
#: the sample's torque scale. Above the floor sum_i q_i B_i tau_i = 0 holds to rounding
#: (~1e-16 q_max scale^2); with q_i >= eps = 1e-6 q_max (the tie-break) a product of one sign
#: throughout would need every |B_i tau_i| below ~1e-10 of the scale, so 1e-8 excludes only
#: samples where a torque or a component of B is zero to rounding (sign undefined there).
PRODUCT_TOL = 1e-8
#: A sample is above the floor when |mu| exceeds mu_min by more than this times the torque
#: scale (the closed form lands on the floor to ~1e-15 of it).
ABOVE_FLOOR_TOL = 1e-9


@cache
def data() -> F.FigureData:
    return F.figure_data(backend="closed-form")


def _pinv_tau(mech, traj):
    """Min-norm torques (J^T)^+ b by numpy's SVD pseudo-inverse, and the dynamics."""
    m = load_mechanism(mech) if isinstance(mech, str) else mech
    tr = load_trajectory(traj) if isinstance(traj, str) else traj
    dyn = inverse_dynamics(m, tr.x, tr.xi, tr.xi_dot, t=tr.t)
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(dyn.J, 1, 2)), dyn.b)
    return tau, dyn


def _svd_null(J):
    """Unit null vector of J^T per sample from numpy's SVD (the last right singular vector),
    oriented so that det([J B]) > 0 (numpy's LU determinant): the project's convention."""
    B = np.linalg.svd(np.swapaxes(J, 1, 2))[2][:, -1, :]
    return B * np.sign(np.linalg.det(np.concatenate([J, B[:, :, None]], axis=2)))[:, None]


def _floor_tau(mu):
    """The preload move's torques if the floor binds at every sample with mu (our orientation),
    computed here: tau0 = (J^T)^+ b plus mu B."""
    tau0, dyn = _pinv_tau("4rrr", "preload")
    return tau0 + mu * _svd_null(dyn.J)


def _findings(d):
    return {
        x["id"]: x
        for x in F.paper_findings(
            tau_4rrr=d.tau_4rrr,
            tau_3rrr=d.tau_3rrr,
            reproduction=d.reproduction,
            counterpart=d.counterpart,
            unbounded=d.unbounded,
        )
    }


def test_figure_data_is_the_papers_cases():
    d = data()
    tau4, _ = _pinv_tau("4rrr", "paper")
    tau3, _ = _pinv_tau("3rrr", "paper")  # n = 3: the pseudo-inverse is J^-T
    scale = np.abs(tau4).max()
    np.testing.assert_allclose(d.tau_4rrr, tau4, rtol=0, atol=EQ19_RTOL * scale)
    np.testing.assert_allclose(d.tau_3rrr, tau3, rtol=0, atol=EQ19_RTOL * np.abs(tau3).max())
    rs, rp = d.reproduction, d.counterpart
    assert rs.method == "power" and rs.preload == (MU_FLOOR, "negative")
    np.testing.assert_array_equal(rs.tau_min, DEAD_BAND)
    assert rs.t[-1] == 6.0 and rs.t.size == 601  # the sway preset
    assert rp.method == "power" and rp.preload == (MU_FLOOR, "negative")
    np.testing.assert_array_equal(rp.tau_min, 0.0)
    assert d.unbounded.method == "power-unbounded" and d.unbounded.preload is None
    assert np.all(rs.ok) and np.all(rp.ok)


def test_write_figures(tmp_path):
    paths, findings = F.write_figures(tmp_path, data())
    names = sorted(p.name for p in paths)
    assert names == sorted(list(F.FIGURES) + [F.SUMMARY])
    for name in F.FIGURES:
        blob = (tmp_path / name).read_bytes()
        assert blob.startswith(PNG_MAGIC) and len(blob) > 10_000
    text = (tmp_path / F.SUMMARY).read_text()
    assert {f["id"] for f in findings} == {"peak_reduction", "motor_signs", "swing", "mu_shape"}
    for f in findings:  # every finding reproduces, each line names its figures
        assert f"[{f['id']}] reproduced: yes ({f['figures']})" in text
    # the three preload findings carry their tau_min = 0 counterpart, with its reason
    assert text.count("  tau_min = 0: ") == 3
    assert "tau_min = 0: no: mu' = 0.2 N m flat" in text
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes left nothing behind


def test_plot_functions_label_axes_with_units_and_keep_legends_off_the_data():
    fig, (a, b) = plt.subplots(2, 1)
    t = np.linspace(0, 1, 11)
    F.plot_torques(a, t, np.c_[t, -t, t**2], "x")
    F.plot_preload(b, t, 0.2 + 0 * t, "y", mu_min=0.2)
    assert a.get_xlabel() == "time t (s)" and a.get_ylabel().endswith("(N m)")
    assert b.get_xlabel() == "time t (s)" and b.get_ylabel().endswith("(N m)")
    assert len(a.get_lines()) == 3 + 1  # three motors and the zero line
    lo, hi = b.get_ylim()
    assert lo < 0.0 < 0.2 < hi  # a flat curve is shown with 0 and the floor in view
    fig.canvas.draw()
    for ax in (a, b):  # the legend sits right of the axes, over none of the curves
        assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    plt.close(fig)


def test_preload_curve_on_its_floor_is_drawn_above_a_floor_of_another_style():
    fig, ax = plt.subplots()
    t = np.linspace(0, 1, 11)
    F.plot_preload(ax, t, 0.2 + 0 * t, "y", mu_min=0.2)
    data, floor = ax.get_lines()
    assert np.all(np.asarray(floor.get_ydata()) == 0.2)  # the floor line, at mu_min
    assert data.get_zorder() > floor.get_zorder()  # the data stays visible where they meet
    assert data.get_color() != floor.get_color() and floor.get_linestyle() != "-"
    labels = ax.get_legend_handles_labels()[1]
    assert any("floor" in x and x.endswith("N m") for x in labels)
    plt.close(fig)


def test_findings_peak_reduction_is_the_presets_and_its_number():
    # The 4-RRR's peak is lower on the presets; the number from torques computed here.
    f = _findings(data())["peak_reduction"]
    p4 = np.abs(_pinv_tau("4rrr", "paper")[0]).max()
    p3 = np.abs(_pinv_tau("3rrr", "paper")[0]).max()
    assert p4 < p3
    assert f["reproduced"] == "yes"
    assert f["value"] == pytest.approx(100 * (p3 - p4) / p3, rel=PERCENT_RTOL)
    assert f"{p4:.4g} N m" in f["ours"] and f"{p3:.4g} N m" in f["ours"]


def _dead_band_solution(mech, traj):
    """The dead-band reading of Fig. 4-5, computed here without the allocation: tau0 by an SVD
    pseudo-inverse, B' = -B the SVD null vector of J^T in the paper's orientation, the pattern
    s = sign(B'), and the smallest mu' that keeps every motor out of its dead band,
    mu' = max(mu_min, max_i (tau_min - s_i tau0_i) / |B'_i|)."""
    tau0, dyn = _pinv_tau(mech, traj)
    B_p = -_svd_null(dyn.J)
    s = np.sign(B_p)
    mu_p = np.maximum(MU_FLOOR, ((DEAD_BAND - s * tau0) / np.abs(B_p)).max(axis=1))
    return tau0 + mu_p[:, None] * B_p, mu_p, s, dyn


def test_reproduction_is_the_dead_band_bound_on_the_orientation_of_B():
    rs = data().reproduction
    tau, mu_p, s, _ = _dead_band_solution("4rrr", "sway")
    # Only +-sign(B') can keep all four motors out of the band; the floor rules out -sign(B').
    names = np.array(["".join("+" if v > 0 else "-" for v in row) for row in s])
    np.testing.assert_array_equal(rs.pattern, names)
    np.testing.assert_allclose(-rs.mu, mu_p, rtol=0, atol=IDENTITY_ATOL)
    np.testing.assert_allclose(rs.tau, tau, rtol=0, atol=IDENTITY_ATOL)
    assert np.all(mu_p > MU_FLOOR)  # the dead band, not the floor, sets mu' at every sample


def test_reproduction_min_norm_under_the_same_bounds_is_the_power_allocation():
    # Where the dead band sets mu', the objective plays no part: two different programmes
    # (min tau^T tau, min tau^T Theta^2 tau) solved by Drake's MathematicalProgram land on the
    # same torques, and on the dead-band mu' derived here (the closed form's per-pattern bound,
    # which the identity test above shares with the figures' backend, plays no part in them).
    m = load_mechanism("4rrr")
    tr = load_trajectory("sway")
    dyn = inverse_dynamics(m, tr.x, tr.xi, tr.xi_dot, t=tr.t)
    kw = dict(preload_min=MU_FLOOR, preload_sign="negative", tau_min=DEAD_BAND, backend="mp")
    pw = allocate(m, dyn.J, dyn.b, dyn.theta_dot, method="power", t=tr.t, **kw)
    mn = allocate(m, dyn.J, dyn.b, dyn.theta_dot, method="min-norm", t=tr.t, **kw)
    np.testing.assert_allclose(pw.tau, mn.tau, rtol=0, atol=MP_GAP_ATOL)
    tau, mu_p, _, _ = _dead_band_solution("4rrr", "sway")
    np.testing.assert_allclose(-pw.mu, mu_p, rtol=0, atol=MP_MU_ATOL)
    np.testing.assert_allclose(pw.tau, tau, rtol=0, atol=MP_GAP_ATOL)


def _reported(res) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The reproduction's figures as the findings report them: peak and trough times of mu' (s),
    the ends of mu' (N m) and the swing per motor (N m)."""
    d = data()
    f = {
        x["id"]: x
        for x in F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, reproduction=res)
    }
    shape = f["mu_shape"]["value"]
    mu_p = -res.mu
    ends = np.array([mu_p.min(), mu_p.max()])
    times = np.array(shape["peaks_t"] + shape["troughs_t"])
    return times, ends, np.array(f["swing"]["value"]), mu_p


def test_reproduction_figures_converge_when_the_sampling_is_refined():
    """The findings' peak and trough times, the ends of mu' and the swings at the figures' 601
    samples against 1201 (half the step): they must not move at the precision they are quoted.

    A smooth extremum sampled every h is off by at most |f''| h^2 / 8; with f'' read off the
    fine samples around the two peaks of mu' that is 1.2e-5 of mu' there, inside QUOTED_RTOL.
    An extremum's time moves by at most h / 2 + h / 4 < h. (Measured: no figure moves; the
    extrema fall on 1.5, 3.0 and 4.5 s, samples of both grids.) A figure set by the sampling (a
    spike where a component of B passes near zero, as on the asymmetric design of
    docs/figures.md) moves far more.
    """
    coarse = data().reproduction
    m = load_mechanism("4rrr")
    fine_traj = preset("sway", n_samples=2 * coarse.t.size - 1)
    dyn = inverse_dynamics(m, fine_traj.x, fine_traj.xi, fine_traj.xi_dot, t=fine_traj.t)
    fine = allocate(m, dyn.J, dyn.b, dyn.theta_dot, method="power", preload_min=MU_FLOOR,
                    preload_sign="negative", tau_min=DEAD_BAND, backend="closed-form",
                    t=fine_traj.t)  # fmt: skip
    t_c, ends_c, swing_c, _ = _reported(coarse)
    t_f, ends_f, swing_f, mu_f = _reported(fine)
    h, h_f = coarse.t[1] - coarse.t[0], fine.t[1] - fine.t[0]
    # The sampling's own bound at the two peaks (smooth maxima; the trough of the max over
    # the motors may be a kink): |mu''| h^2 / 8, mu'' from the fine samples around each peak.
    k = np.searchsorted(fine.t, t_f[:2])
    curvature = np.abs(mu_f[k - 1] - 2 * mu_f[k] + mu_f[k + 1]) / h_f**2
    np.testing.assert_array_less(curvature * h**2 / 8, SAMPLING_RTOL * mu_f[k])
    assert t_c.size == t_f.size == 3  # two peaks and a trough on both grids
    np.testing.assert_array_less(np.abs(t_f - t_c), h)
    np.testing.assert_allclose(ends_f, ends_c, rtol=QUOTED_RTOL, atol=0)
    np.testing.assert_allclose(swing_f, swing_c, rtol=QUOTED_RTOL, atol=0)


def test_findings_of_the_reproduction_are_its_numbers():
    d = data()
    f = _findings(d)
    tau, mu_p, _, _ = _dead_band_solution("4rrr", "sway")
    # (a) motors 1 and 3 negative, 2 and 4 positive at every sample.
    assert np.all(tau[:, [0, 2]] < 0) and np.all(tau[:, [1, 3]] > 0)
    assert f["motor_signs"]["value"] == ["negative", "positive", "negative", "positive"]
    assert f["motor_signs"]["reproduced"] == "yes"
    # (b) motors 2 and 4 swing more; the numbers are the ranges of the torques computed here.
    swing = np.ptp(tau, axis=0)
    assert min(swing[1], swing[3]) > max(swing[0], swing[2])
    assert f["swing"]["value"] == pytest.approx(swing.tolist(), abs=2 * IDENTITY_ATOL)
    assert f["swing"]["reproduced"] == "yes"
    # (c) two peaks where the platform is farthest from home (|y| = 6 cm at t = 1.5 and 4.5 s)
    # and a trough where it passes home between them (y = 0 at t = 3 s).
    y = load_trajectory("sway").x[:, 1]
    t = d.reproduction.t
    half = t <= 3.0
    far = [t[half][np.argmax(np.abs(y[half]))], t[~half][np.argmax(np.abs(y[~half]))]]
    assert far == pytest.approx([1.5, 4.5], abs=EXACT_T)
    assert t[np.argmax(mu_p[half])] == pytest.approx(far[0], abs=EXACT_T)
    assert t[~half][np.argmax(mu_p[~half])] == pytest.approx(far[1], abs=EXACT_T)
    mid = (t > far[0]) & (t < far[1])
    assert t[mid][np.argmin(mu_p[mid])] == pytest.approx(3.0, abs=EXACT_T)
    mu = f["mu_shape"]["value"]
    assert mu["peaks_t"] == pytest.approx(far, abs=EXACT_T)
    assert mu["troughs_t"] == pytest.approx([3.0], abs=EXACT_T)
    # at the first peak motors 2 and 1 carry the largest |tau|, at the second 4 and 3
    k1, k2 = (int(np.argmin(np.abs(t - x))) for x in far)
    assert set(np.argsort(-np.abs(tau[k1]))[:2]) == {0, 1}
    assert set(np.argsort(-np.abs(tau[k2]))[:2]) == {2, 3}
    assert f["mu_shape"]["reproduced"] == "yes"
    assert f"[{mu_p.min():.4g}, {mu_p.max():.4g}] N m" in f["mu_shape"]["ours"]


def test_findings_of_the_tau_min_0_counterpart_are_its_numbers():
    d = data()
    f = _findings(d)
    tau = _floor_tau(-MU_FLOOR)  # mu' = -mu = 0.2 N m, the paper's orientation
    # The allocation is the floor solution (mu' sits on 0.2 N m at every sample).
    np.testing.assert_allclose(d.counterpart.tau, tau, rtol=0, atol=EQ19_RTOL * np.abs(tau).max())
    cp = {k: f[k]["counterpart"] for k in ("motor_signs", "swing", "mu_shape")}
    # (a) holds there, but only on the floor: sign(tau) = -sign(B) at every sample.
    assert np.all(tau[:, [0, 2]] < 0) and np.all(tau[:, [1, 3]] > 0)
    B = _svd_null(_pinv_tau("4rrr", "preload")[1].J)
    assert np.all(np.sign(tau) == -np.sign(B))
    assert cp["motor_signs"]["reproduced"] == "yes" and "floor" in cp["motor_signs"]["why"]
    # (b) motors 1 and 3 swing most there: not reproduced, with the numbers computed here.
    swing = np.ptp(tau, axis=0)
    assert set(np.argsort(-swing)[:2]) == {0, 2}
    swing_tol = 2 * EQ19_RTOL * np.abs(tau).max()
    assert cp["swing"]["value"] == pytest.approx(swing.tolist(), abs=swing_tol)
    assert cp["swing"]["reproduced"] == "no"
    # (c) flat on the floor, and the reason says why no tau_min = 0 setting can do better.
    n = load_trajectory("preload").n_samples
    np.testing.assert_allclose(-d.counterpart.mu, MU_FLOOR, rtol=EQ19_RTOL)
    assert cp["mu_shape"]["reproduced"] == "no"
    assert f"binds at {n} of {n} samples" in cp["mu_shape"]["ours"]
    assert f"+-sign(B) at {n} of {n} samples" in cp["mu_shape"]["why"]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    mech=mechanisms(n_min=4, n_max=4),
    path=st.data(),
    floor_frac=st.one_of(st.just(0.0), st.floats(0.01, 0.5)),
    sign=st.sampled_from(("positive", "negative", "either")),
)
def test_no_sample_above_the_floor_has_the_sign_pattern_of_B_without_a_dead_band(
    mech, path, floor_frac, sign
):
    """With tau_min = 0 the power optimum above the preload floor is the unconstrained optimum on
    the line, where sum_i (thetadot_i^2 + eps) B_i tau_i = 0: the products B_i tau_i have mixed
    signs, so sign(tau) is never +-sign(B). Checked on random mechanisms and paths with B from
    numpy's SVD (either orientation), no torque limit in reach."""
    t, x, xi, xi_dot = path.draw(sine_paths(mech))
    dyn = inverse_dynamics(mech, x, xi, xi_dot, t=t)
    tau0 = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(dyn.J, 1, 2)), dyn.b)
    scale = np.abs(tau0).max()
    floor = floor_frac * scale
    r = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, method="power", preload_min=floor,
                 preload_sign=sign, tau_max=np.inf, backend="closed-form", t=t)  # fmt: skip
    assert np.all(r.ok)  # with tau_min = 0 and no upper limit every sample is feasible
    above = np.abs(r.mu) > floor + ABOVE_FLOOR_TOL * scale
    assume(bool(np.any(above)))
    p = _svd_null(dyn.J) * r.tau  # B_i tau_i
    signed = np.abs(p).min(axis=1) > PRODUCT_TOL * scale
    one_sign = (np.all(p > 0, axis=1) | np.all(p < 0, axis=1)) & signed
    assert not np.any(one_sign & above), np.flatnonzero(one_sign & above)


def test_findings_mu_shape_on_synthetic_curves():
    # Two peaks with motors 2 and 1, then 4 and 3 on top, a trough at 3 s where all fall:
    # reproduced. The same curve with the pairs swapped: the shape only ("partly").
    d = data()
    t = np.linspace(0, 6, 601)
    g1, g2 = np.exp(-((t - 1.5) ** 2) / 0.3), np.exp(-((t - 4.5) ** 2) / 0.3)
    mu = 0.5 + 0.3 * g1 + 0.3 * g2
    tau = np.c_[-(0.3 + 0.3 * g1), 0.3 + 0.5 * g1, -(0.3 + 0.3 * g2), 0.3 + 0.5 * g2]
    for tau_k, want in ((tau, "yes"), (tau[:, [2, 3, 0, 1]], "partly")):
        fake = _with_mu(d.reproduction, t, mu, tau_k)
        f = F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, reproduction=fake)[-1]
        assert f["id"] == "mu_shape" and f["reproduced"] == want
        assert f["value"]["peaks_t"] == pytest.approx([1.5, 4.5], abs=PEAK_T_TOL)
        assert f["value"]["troughs_t"] == pytest.approx([3.0], abs=PEAK_T_TOL)
    # a single hump is not the paper's shape
    fake = _with_mu(d.reproduction, t, 0.5 + 0.3 * g1, tau)
    f = F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, reproduction=fake)[-1]
    assert f["reproduced"] == "no"


def _with_mu(res, t, mu, tau):
    from dataclasses import replace

    n = t.size
    return replace(
        res,
        t=t,
        tau=tau,
        mu=mu,
        preload=(MU_FLOOR, "positive"),
        pattern=np.full(n, "-+-+"),
        cost=np.ones(n),
        status=np.full(n, "ok"),
        feasible=np.ones((n, 16), bool),
        binding=np.full(n, ""),
        B=np.ones((n, 4)) / 2,
    )


def test_cli_figures(tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["figures", "--out", str(out), "--backend", "closed-form"]) == 0
    for name in list(F.FIGURES) + [F.SUMMARY]:
        assert (out / name).is_file()
    assert "reproduced:" in capsys.readouterr().out


def test_cli_figures_bad_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["figures", "--out", str(f), "--backend", "closed-form"]) == 2
    assert "not a directory" in capsys.readouterr().err
