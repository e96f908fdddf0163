"""The compare-formulations report: every section present, every image decodes, failures red,
every written file named, check rows counted by kind, and the plots' blemishes gone."""

from __future__ import annotations

import base64
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from PIL import Image

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rrr_drake.checks import CheckResult  # noqa: E402
from rrr_drake.cli import main  # noqa: E402
from rrr_drake.document import Figure, Para, Table, render_html  # noqa: E402
from rrr_drake.mechanism import load_mechanism  # noqa: E402
from rrr_drake.report import check_counts, describe_counts, section_agreement  # noqa: E402
from rrr_drake.report.agreement import plot_b  # noqa: E402
from rrr_drake.report.allocation import MP_CERTIFICATE, mp_certificate_cells  # noqa: E402
from rrr_drake.report.common import fmt_desc, plain  # noqa: E402
from rrr_drake.report.conventions import section_conventions  # noqa: E402
from rrr_drake.report.simulation import (  # noqa: E402
    DecayRun,
    critically_damped,
    decay_blocks,
    decay_runs,
    plot_preload_deviation,
)
from rrr_drake.report.workspace import section_conditioning  # noqa: E402
from rrr_drake.trajectory import preset as trajectory_preset  # noqa: E402

SECTIONS = (
    "conventions",
    "agreement",
    "rrr3-vs-rrr4",
    "allocation",
    "conditioning",
    "simulation",
    "environment",
)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """``rrr-drake report --quick`` run as a user runs it: a subprocess; (out dir, stdout)."""
    out = tmp_path_factory.mktemp("report") / "rep"
    proc = subprocess.run(
        [sys.executable, "-m", "rrr_drake", "report", "--out", str(out), "--quick"],
        capture_output=True,
        text=True,
        timeout=900,  # s: a bound, so a hung run fails instead of stalling the suite
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def _row(check: str, kind: str, passed: bool = True) -> dict:
    return CheckResult("x", check, 0.0, 0.0, 1e-12, passed, kind=kind).to_dict()


def test_every_section_present(report):
    out, _ = report
    html = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    for sid in SECTIONS:
        assert f"<section id='{sid}'>" in html
    for title in (
        "Formulation agreement",
        "3-RRR against 4-RRR",
        "Allocation strategies",
        "Workspace conditioning",
        "Simulated runs",
        "Environment",
    ):
        assert f"## {title}" in md
    assert "All checks passed" in html


def test_every_written_file_is_named(report):
    out, stdout = report
    named = {Path(m) for m in re.findall(r"^wrote (.+)$", stdout, flags=re.M)}
    on_disk = {p for p in out.iterdir()}
    assert named == on_disk
    assert {p.name for p in on_disk} >= {"index.html", "report.md"}
    assert any(re.fullmatch(r"run_.+\.html", p.name) for p in on_disk)  # the replays too


def test_every_image_decodes(report):
    out, _ = report
    html = (out / "index.html").read_text()
    uris = re.findall(r"src='data:image/png;base64,([^']+)'", html)
    pngs = sorted(out.glob("*.png"))
    assert len(uris) == len(pngs) >= 10
    for data in uris:
        img = Image.open(io.BytesIO(base64.b64decode(data)))
        img.verify()
    for p in pngs:
        with Image.open(p) as img:
            assert img.size[0] > 100 and img.size[1] > 100
        assert f"]({p.name})" in (out / "report.md").read_text()


def test_page_is_self_contained(report):
    out, _ = report
    html = (out / "index.html").read_text()
    assert "<script" not in html
    assert not re.findall(r"(?:src|href)=['\"]https?://", html)
    for link in re.findall(r"href='(run_[^']+\.html)'", html):
        page = (out / link).read_text()
        assert not re.findall(r"<script[^>]+src=['\"]https?://", page)


def test_no_numpy_reprs_or_float_noise_in_the_text(report):
    out, _ = report
    md = (out / "report.md").read_text()
    assert not re.findall(r"np\.(?:int|float)\d+\(", md)
    tables = [line for line in md.split("## Formulation agreement")[0].splitlines() if "|" in line]
    assert not re.findall(r"\de-1\d", "\n".join(tables))  # e.g. 1.531e-17 for a zero coordinate


def test_failing_check_is_red_at_the_top():
    bad = CheckResult("x", "b", 1.0, 1.0, 1e-12, False, "made to fail")
    good = CheckResult("x", "J", 0.0, 0.0, 1e-12, True)
    ver = {"cases": [{"name": "x", "n_samples": 1, "checks": [good.to_dict(), bad.to_dict()]}]}
    sec, failures = section_agreement(ver)
    assert failures == ["x/b"]
    html = render_html("t", Para("1 check(s) FAILED: x/b", css="banner-fail"), [sec])
    assert html.index("banner-fail") < html.index("<section")
    assert "<tr class='fail'>" in html


def test_independent_checks_and_residuals_are_counted_apart():
    rows = [_row("J", "independent"), _row("b", "independent"), _row("force-balance", "residual")]
    ver = {"cases": [{"name": "x", "n_samples": 3, "checks": rows}]}
    assert check_counts(ver) == {"independent": 2, "residual": 1}
    assert describe_counts(check_counts(ver)) == "2 independent checks, 1 solver residual"
    sec, _ = section_agreement(ver)
    tables = [b for b in sec.blocks if isinstance(b, Table)]
    per_case = next(t for t in tables if "independent" in t.header)
    row = dict(zip(per_case.header, per_case.rows[0]))
    assert (row["independent"], row["residuals"]) == ("2", "1")
    every = next(t for t in tables if "kind" in t.header)
    k = every.header.index("kind")
    assert [r[k] for r in every.rows] == ["independent", "independent", "residual"]
    # A row of an older verify JSON, without a kind, is not counted as an independent check.
    old = {k: v for k, v in _row("tau", "independent").items() if k != "kind"}
    ver["cases"][0]["checks"].append(old)
    assert check_counts(ver) == {"independent": 2, "residual": 1, "unclassified": 1}


def test_cli_reads_a_verify_json_and_exits_nonzero_on_failure(tmp_path, capsys):
    bad = CheckResult("x", "b", 1.0, 1.0, 1e-12, False, "made to fail")
    src = tmp_path / "verify.json"
    src.write_text(
        json.dumps(
            {"passed": False, "cases": [{"name": "x", "n_samples": 1, "checks": [bad.to_dict()]}]}
        )
    )
    out = tmp_path / "rep"
    rc = main(["report", "--out", str(out), "--from-json", str(src), "--quick", "--no-html-runs"])
    assert rc == 1
    text = capsys.readouterr().out
    assert "FAIL x/b" in text and f"wrote {out / 'index.html'}" in text
    assert "banner-fail" in (out / "index.html").read_text()


def _legend_outside(fig, ax) -> bool:
    fig.canvas.draw()
    return ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1


def test_b_of_a_single_pose_is_drawn_as_bars_with_units():
    fig, (a1, a2) = plt.subplots(1, 2)
    b = np.array([[1.1, 0.55, 2e-3]])
    where = plot_b(a1, a2, [0.0], b, b + 1e-16)
    assert "single pose" in where
    assert len(a1.patches) == 6 and len(a2.patches) == 3  # screw and Drake bars; differences
    assert all(p.get_height() > 0 for p in a2.patches)  # drawn on the log axis
    assert "(N)" in a1.get_ylabel() and "(N m)" in a1.get_ylabel()
    assert "N m" in a2.get_ylabel()
    assert _legend_outside(fig, a1)
    plt.close(fig)
    fig, (a1, a2) = plt.subplots(1, 2)
    t = np.linspace(0, 1, 5)
    plot_b(a1, a2, t, np.c_[t, t, t], np.c_[t, t, t])
    assert all(line.get_marker() == "o" for line in a2.get_lines())  # a few samples: markers
    assert _legend_outside(fig, a1) and _legend_outside(fig, a2)
    plt.close(fig)


def test_description_values_are_rounded():
    assert fmt_desc(1.5308084989341915e-17) == "0"
    assert fmt_desc(-3.061616997868383e-18) == "0"
    assert fmt_desc(0.17677669529663687) == "0.1768"
    assert plain([np.int64(0), np.int64(2), 3]) == "[0, 2, 3]"
    mechs = {k: load_mechanism(k) for k in ("3rrr", "4rrr")}
    trajs = {k: trajectory_preset(k) for k in ("paper", "circle")}
    sec = section_conventions(mechs, trajs)
    for table in (b for b in sec.blocks if isinstance(b, Table)):
        for r in table.rows:
            assert not any("e-1" in c for c in r), r


def test_preload_axis_has_no_offset_and_states_its_unit():
    fig, ax = plt.subplots()
    t = np.linspace(0, 6, 61)
    mu = 0.2 - 0.6e-9 * np.sin(np.pi * t / 6) ** 2
    pl = {"t": t, "mu_plan": np.full_like(t, 0.2), "mu": mu, "mu_reaction": mu}
    assert plot_preload_deviation(ax, pl) == 0.2
    fig.canvas.draw()
    assert ax.yaxis.get_major_formatter().get_offset() == ""
    assert "(nN m)" in ax.get_ylabel() and "0.2 N m" in ax.get_ylabel()
    lo, hi = ax.get_ylim()
    assert lo < -0.6 and hi > 0.0  # the 0.6 nN m dip in nN m, not an offset from 0.2
    assert _legend_outside(fig, ax)
    plt.close(fig)


def test_mp_certificate_cells_read_what_the_summary_has():
    assert mp_certificate_cells({}) == ["-"] * len(MP_CERTIFICATE)
    keys = [k for _, k in MP_CERTIFICATE]
    cert = {keys[0]: 3.2e-7, keys[2]: 4, "cost_unit": "W"}
    assert mp_certificate_cells({"certificate": cert}) == ["3.2e-07", "-", "4", "-"]
    cert[keys[1]] = 1.5e-9
    assert mp_certificate_cells({"certificate": cert})[1] == "1.5e-09 W"


#: e0 (1 + w t) exp(-w t) at w t = 1 against 2 / e: one exp and a few products, a few ulps.
CLOSED_FORM_RTOL = 1e-15


def test_decay_against_the_closed_form():
    # Synthetic runs: one on the closed form, one 10 % of e0 above it at every step.
    w, e0x, e0p = 2 * np.pi * 16, 0.002, 0.01
    t = np.linspace(0, 0.2, 2001)
    exact = DecayRun("computed-torque", t, critically_damped(t, e0x, w),
                     critically_damped(t, e0p, w))  # fmt: skip
    off = DecayRun("feedforward-pd", t, exact.error_x + 0.1 * e0x, exact.error_phi)
    fig, table = decay_blocks([exact, off], w=w, e0_x=e0x, e0_phi=e0p)
    assert isinstance(fig, Figure) and fig.png.startswith(b"\x89PNG")
    rows = {r[0]: r for r in table.rows}
    assert rows["computed-torque"][1:] == ["0 %", "0 %", "yes"]
    assert rows["feedforward-pd"][1:] == ["10 %", "0 %", "no"]
    # From a study's histories: x and phi columns of each controller's error.
    err = np.stack([exact.error_x, 0 * t, exact.error_phi], -1)
    runs = decay_runs({"t": t, "e0": (e0x, 0, e0p), "computed-torque": {"error": err}})
    assert [r.controller for r in runs] == ["computed-torque"]
    assert np.array_equal(runs[0].error_x, exact.error_x)
    assert np.array_equal(runs[0].error_phi, exact.error_phi)
    # The closed form itself: e0 at t = 0, zero slope there, e0 2 / e at t = 1 / w.
    assert critically_damped(0.0, e0x, w) == e0x
    assert critically_damped(1 / w, 1.0, w) == pytest.approx(2 / np.e, rel=CLOSED_FORM_RTOL)


def test_capability_maps_join_the_conditioning_section_when_available():
    pytest.importorskip("rrr_drake.capability_plots")
    mechs = {k: load_mechanism(k) for k in ("3rrr", "4rrr")}
    sec = section_conditioning(mechs, resolution=21)
    names = [b.name for b in sec.blocks if isinstance(b, Figure)]
    assert names == ["conditioning_map.png", "capability_3rrr_vs_4rrr.png"]
