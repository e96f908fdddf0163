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
from rrr_drake.screw import inverse_dynamics, min_norm_torques  # noqa: E402
from rrr_drake.trajectory import load_trajectory  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

#: Eq. 19 is evaluated twice the same way (allocation closed form, min_norm_torques): rounding.
EXACT = 1e-12

#: Peak / trough times found on the synthetic mu curve, sampled every 0.01 s: the extremum of
#: the samples is within half a step of the true one, 0.02 s allows the finder two samples.
PEAK_T_TOL = 0.02  # s


@cache
def data() -> F.FigureData:
    return F.figure_data(backend="closed-form")


def test_figure_data_is_the_papers_cases():
    d = data()
    m4, m3 = load_mechanism("4rrr"), load_mechanism("3rrr")
    paper = load_trajectory("paper")
    d4 = inverse_dynamics(m4, paper.x, paper.xi, paper.xi_dot, t=paper.t)
    d3 = inverse_dynamics(m3, paper.x, paper.xi, paper.xi_dot, t=paper.t)
    np.testing.assert_allclose(d.tau_4rrr, min_norm_torques(d4.J, d4.b), atol=EXACT * 20)
    np.testing.assert_allclose(d.tau_3rrr, min_norm_torques(d3.J, d3.b), atol=EXACT * 20)
    assert d.eq19_error <= EXACT * 20
    assert d.power.method == "power" and d.power.preload == (0.2, "positive")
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


def test_plot_functions_label_axes_with_units():
    fig, (a, b) = plt.subplots(2, 1)
    t = np.linspace(0, 1, 11)
    F.plot_torques(a, t, np.c_[t, -t, t**2], "x")
    F.plot_preload(b, t, 0.2 + 0 * t, "y", mu_min=0.2)
    assert a.get_xlabel() == "time t [s]" and "[N m]" in a.get_ylabel()
    assert b.get_xlabel() == "time t [s]" and "[N m]" in b.get_ylabel()
    assert len(a.get_lines()) == 3 + 1  # three motors and the zero line
    lo, hi = b.get_ylim()
    assert lo < 0.0 < 0.2 < hi  # a flat curve is shown with 0 and the floor in view
    plt.close(fig)


def test_findings_peak_reduction_matches_direct_computation():
    d = data()
    f = {x["id"]: x for x in F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr,
                                              power=d.power)}  # fmt: skip
    p4, p3 = np.abs(d.tau_4rrr).max(), np.abs(d.tau_3rrr).max()
    assert f["peak_reduction"]["value"] == pytest.approx(100 * (p3 - p4) / p3, rel=EXACT)
    assert f["peak_reduction"]["reproduced"] == ("yes" if p4 < p3 else "no")


def test_findings_signs_and_the_mirrored_preload():
    d = data()
    f = {x["id"]: x for x in F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr,
                                              power=d.power)}  # fmt: skip
    signs = [
        "positive" if np.all(c > 0) else "negative" if np.all(c < 0) else "changes sign"
        for c in d.power.tau.T
    ]
    assert f["motor_signs"]["value"] == signs
    # Our finding says the paper's signs come out with the preload the other way round: check.
    m4 = load_mechanism("4rrr")
    pre = load_trajectory("preload")
    dp = inverse_dynamics(m4, pre.x, pre.xi, pre.xi_dot, t=pre.t)
    neg = allocate(m4, dp.J, dp.b, dp.theta_dot, method="power", preload_sign="negative",
                   backend="closed-form")  # fmt: skip
    # The paper's signs (motors 1, 3 negative; 2, 4 positive) appear only with the preload
    # mirrored, so the finding is "partly" reproduced.
    assert f["motor_signs"]["reproduced"] == "partly"
    assert np.all(neg.tau[:, [0, 2]] < 0) and np.all(neg.tau[:, [1, 3]] > 0)
    swing = np.ptp(d.power.tau, axis=0)
    assert f["swing"]["value"] == pytest.approx(swing.tolist())
    assert f["swing"]["reproduced"] == ("yes" if min(swing[[1, 3]]) > max(swing[[0, 2]]) else "no")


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
    flat = F.paper_findings(tau_4rrr=d.tau_4rrr, tau_3rrr=d.tau_3rrr, power=d.power)[-1]
    # On the preload move the floor mu >= 0.2 binds at every sample: mu is flat, not reproduced.
    assert np.ptp(d.power.mu) <= F.FLAT_MU
    assert flat["reproduced"] == "no" and "floor" in flat["ours"]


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
