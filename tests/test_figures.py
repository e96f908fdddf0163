"""The paper's figures: files, labels, and the findings against independent recomputation."""

from __future__ import annotations

from functools import cache

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rrr_drake import figures as F  # noqa: E402, N812
from rrr_drake.allocation import allocate  # noqa: E402
from rrr_drake.cli import main  # noqa: E402
from rrr_drake.mechanism import load_mechanism  # noqa: E402
from rrr_drake.screw import inverse_dynamics  # noqa: E402
from rrr_drake.trajectory import load_trajectory  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

#: Eq. 19 by two algorithms (the allocation's closed form by cofactors, numpy's SVD
#: pseudo-inverse here) on the presets' well-conditioned poses (cond(J) < 10): their round-off
#: is ~1e-15 of the torque scale; 1e-12 of it leaves three decades of margin.
EQ19_RTOL = 1e-12

#: Peak / trough times found on the synthetic mu curve, sampled every 0.01 s: the extremum of
#: the samples is within half a step of the true one, 0.02 s allows the finder two samples.
PEAK_T_TOL = 0.02  # s

#: The peak reduction in percent from peaks that agree to EQ19_RTOL: 100 (p3 - p4) / p3 with
#: p3 - p4 ~ 0.1 p3 loses one decade, so 1e-10 relative; 1e-9 allowed.
PERCENT_RTOL = 1e-9

#: The preload floor of the figures' power allocation (Fig. 4-5), N m.
MU_FLOOR = 0.2


@cache
def data() -> F.FigureData:
    return F.figure_data(backend="closed-form")


def _pinv_tau(mech_name: str, traj_name: str):
    """Min-norm torques (J^T)^+ b by numpy's SVD pseudo-inverse, and the dynamics."""
    m = load_mechanism(mech_name)
    tr = load_trajectory(traj_name)
    dyn = inverse_dynamics(m, tr.x, tr.xi, tr.xi_dot, t=tr.t)
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(np.swapaxes(dyn.J, 1, 2)), dyn.b)
    return tau, dyn


def _floor_tau():
    """The preload move's torques if the floor mu = 0.2 N m binds at every sample, computed
    here: tau0 = (J^T)^+ b plus 0.2 B, B the unit null vector of J^T (SVD) with det([J B]) > 0."""
    tau0, dyn = _pinv_tau("4rrr", "preload")
    B = np.linalg.svd(np.swapaxes(dyn.J, 1, 2))[2][:, -1, :]
    B *= np.sign(np.linalg.det(np.concatenate([dyn.J, B[:, :, None]], axis=2)))[:, None]
    return tau0 + MU_FLOOR * B


def _findings(d, **kw):
    return {
        x["id"]: x
        for x in F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, power=d.power, **kw)
    }


def test_figure_data_is_the_papers_cases():
    d = data()
    tau4, _ = _pinv_tau("4rrr", "paper")
    tau3, _ = _pinv_tau("3rrr", "paper")  # n = 3: the pseudo-inverse is J^-T
    scale = np.abs(tau4).max()
    np.testing.assert_allclose(d.tau_4rrr, tau4, rtol=0, atol=EQ19_RTOL * scale)
    np.testing.assert_allclose(d.tau_3rrr, tau3, rtol=0, atol=EQ19_RTOL * np.abs(tau3).max())
    assert d.power.method == "power" and d.power.preload == (MU_FLOOR, "positive")
    assert d.unbounded.method == "power-unbounded" and d.unbounded.preload is None
    assert np.all(d.power.ok)


def test_write_figures(tmp_path):
    paths, findings = F.write_figures(tmp_path, data())
    names = sorted(p.name for p in paths)
    assert names == sorted(list(F.FIGURES) + [F.SUMMARY])
    for name in F.FIGURES:
        blob = (tmp_path / name).read_bytes()
        assert blob.startswith(PNG_MAGIC) and len(blob) > 10_000
    text = (tmp_path / F.SUMMARY).read_text()
    for f in findings:
        assert f"[{f['id']}] reproduced: {f['reproduced']}" in text
    assert {f["id"] for f in findings} == {"peak_reduction", "motor_signs", "swing", "mu_shape"}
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


def test_findings_signs_and_swing_are_the_presets_and_their_numbers():
    d = data()
    f = _findings(d)
    tau = _floor_tau()
    # The allocation is the floor solution (mu sits on 0.2 N m at every sample).
    np.testing.assert_allclose(d.power.tau, tau, rtol=0, atol=EQ19_RTOL * np.abs(tau).max())
    # Motors 1 and 3 positive, 2 and 4 negative, none changes sign: the paper's grouping,
    # mirrored, so "partly".
    assert np.all(tau[:, [0, 2]] > 0) and np.all(tau[:, [1, 3]] < 0)
    assert f["motor_signs"]["value"] == ["positive", "negative", "positive", "negative"]
    assert f["motor_signs"]["reproduced"] == "partly"
    # The paper's signs come out with the preload the other way round.
    m4 = load_mechanism("4rrr")
    pre = load_trajectory("preload")
    dp = inverse_dynamics(m4, pre.x, pre.xi, pre.xi_dot, t=pre.t)
    neg = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power", preload_sign="negative",
                   backend="closed-form")  # fmt: skip
    assert np.all(neg.tau[:, [0, 2]] < 0) and np.all(neg.tau[:, [1, 3]] > 0)
    # Motors 1 and 3 swing most (the paper has 2 and 4): not reproduced.
    swing = np.ptp(tau, axis=0)
    assert set(np.argsort(-swing)[:2]) == {0, 2}
    # a range of two torques, each within EQ19_RTOL of the torque scale
    swing_tol = 2 * EQ19_RTOL * np.abs(tau).max()
    assert f["swing"]["value"] == pytest.approx(swing.tolist(), abs=swing_tol)
    assert f["swing"]["reproduced"] == "no"


def test_findings_mu_shape_on_synthetic_curves():
    # A curve with two peaks and a trough at 3 s reproduces the claim; a flat one does not.
    d = data()
    t = np.linspace(0, 6, 601)
    mu = 0.5 + 0.3 * np.exp(-((t - 1.5) ** 2) / 0.3) + 0.3 * np.exp(-((t - 4.5) ** 2) / 0.3)
    fake = _with_mu(d.power, t, mu)
    f = F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, power=fake)[-1]
    assert f["id"] == "mu_shape" and f["reproduced"] == "yes"
    assert f["value"]["peaks_t"] == pytest.approx([1.5, 4.5], abs=PEAK_T_TOL)
    assert f["value"]["troughs_t"] == pytest.approx([3.0], abs=PEAK_T_TOL)
    # On the preload move the floor binds at every sample (the torques are the floor solution
    # computed independently, see above): mu is flat at 0.2 N m, and the finding says so.
    flat = _findings(d)["mu_shape"]
    n = load_trajectory("preload").n_samples
    np.testing.assert_allclose(d.power.mu, MU_FLOOR, rtol=EQ19_RTOL)
    assert flat["reproduced"] == "no" and f"binds at {n} of {n} samples" in flat["ours"]


def _with_mu(res, t, mu):
    from dataclasses import replace

    n = t.size
    tau = np.ones((n, 4))
    return replace(
        res,
        t=t,
        tau=tau,
        mu=mu,
        pattern=np.full(n, "++++"),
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
