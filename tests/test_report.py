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
from rrr_drake.description.mechanism import load_mechanism  # noqa: E402
from rrr_drake.description.trajectory import preset as trajectory_preset  # noqa: E402
from rrr_drake.document import Figure, Para, Table, render_html  # noqa: E402
from rrr_drake.report import check_counts, describe_counts, section_agreement  # noqa: E402
from rrr_drake.report.agreement import plot_b  # noqa: E402
from rrr_drake.report.allocation import (  # noqa: E402
    MP_CERTIFICATE,
    mp_certificate_cells,
    scale_groups,
)
from rrr_drake.report.common import fmt_desc, plain  # noqa: E402
from rrr_drake.report.conventions import section_conventions  # noqa: E402
from rrr_drake.report.simulation import (  # noqa: E402
    DecayRun,
    decay_blocks,
    decay_figure,
    decay_runs,
    plot_preload_deviation,
)
from rrr_drake.report.workspace import section_conditioning  # noqa: E402
from rrr_drake.studies.sim_studies import critically_damped_decay  # noqa: E402

SECTIONS = (
    "conventions",
    "agreement",
    "rrr3-vs-rrr4",
    "allocation",
    "conditioning",
    "simulation",
    "retime",
    "environment",
)


#: The terminal the report runs in (rows, columns): wide enough for the bar's sub-description.
TERMINAL_SIZE = (24, 120)
#: s: a bound on the run, so a hung one fails instead of stalling the suite.
TERMINAL_TIMEOUT = 900


def _run_in_terminal(argv: list[str]) -> tuple[int, str]:
    """Run ``argv`` with stdout and stderr on a pseudo-terminal; (exit status, what it wrote)."""
    import fcntl
    import os
    import pty
    import select
    import struct
    import termios
    import time

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", *TERMINAL_SIZE, 0, 0))
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave)
    os.close(slave)
    chunks = []
    deadline = time.monotonic() + TERMINAL_TIMEOUT
    while True:
        ready, _, _ = select.select([master], [], [], max(deadline - time.monotonic(), 0.0))
        if not ready:  # a hung run fails instead of stalling the suite
            proc.kill()
            break
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child's side is closed
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode("utf-8", "replace")


def _screen_lines(raw: str) -> list[str]:
    """The lines left on the terminal: each line's text after its last carriage return."""
    return [line.rsplit("\r", 1)[-1] for line in raw.replace("\r\n", "\n").split("\n")]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """``rrr-drake report --quick`` run as a user runs it, in a terminal: a subprocess on a
    pseudo-terminal; (out dir, the lines left on the screen, the raw terminal output)."""
    out = tmp_path_factory.mktemp("report") / "rep"
    rc, raw = _run_in_terminal(
        [sys.executable, "-m", "rrr_drake", "report", "--out", str(out), "--quick"]
    )
    assert rc == 0, raw
    return out, "\n".join(_screen_lines(raw)), raw


def _row(check: str, kind: str, passed: bool = True) -> dict:
    return CheckResult("x", check, 0.0, 0.0, 1e-12, passed, kind=kind).to_dict()


def test_every_section_present(report):
    out, *_ = report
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
        "How fast: time-optimal motion with the gears held",
        "Environment",
    ):
        assert f"## {title}" in md
    assert "All checks passed" in html


def test_every_written_file_is_named(report):
    out, screen, _ = report
    named = {Path(m) for m in re.findall(r"^wrote (.+)$", screen, flags=re.M)}
    on_disk = {p for p in out.iterdir()}
    assert named == on_disk
    assert {p.name for p in on_disk} >= {"index.html", "report.md"}
    assert any(re.fullmatch(r"run_.+\.html", p.name) for p in on_disk)  # the replays too


def test_a_terminal_shows_one_bar_and_no_log_lines(report):
    # The bar redraws one line (carriage returns) and clears it; what stays on the screen is
    # the files written and the verdict. Nothing else reaches the terminal: no Drake or
    # Meshcat log line, no second bar, no warning.
    _, screen, raw = report
    left = [line for line in screen.splitlines() if line.strip()]
    assert left[-1].startswith("all checks passed")
    assert all(line.startswith("wrote ") for line in left[:-1]), left
    draws = [d for line in raw.replace("\r\n", "\n").split("\n") for d in line.split("\r")]
    bars = [d for d in draws if "|" in d and "%" in d]
    assert bars and all(d.startswith("report") for d in bars)
    assert not re.search(r"\x1b\[\d*A", raw)  # no cursor moves up to a second bar


def test_every_image_decodes(report):
    out, *_ = report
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
    out, *_ = report
    html = (out / "index.html").read_text()
    assert "<script" not in html
    assert not re.findall(r"(?:src|href)=['\"]https?://", html)
    for link in re.findall(r"href='(run_[^']+\.html)'", html):
        page = (out / link).read_text()
        assert not re.findall(r"<script[^>]+src=['\"]https?://", page)


def test_no_numpy_reprs_or_float_noise_in_the_text(report):
    out, *_ = report
    md = (out / "report.md").read_text()
    assert not re.findall(r"np\.(?:int|float)\d+\(", md)
    tables = [line for line in md.split("## Formulation agreement")[0].splitlines() if "|" in line]
    assert not re.findall(r"\de-1\d", "\n".join(tables))  # e.g. 1.531e-17 for a zero coordinate


def _md_tables(md: str) -> list[list[list[str]]]:
    """The Markdown tables of ``md``: each a list of rows (header first) of cells."""
    tables, cur = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):
                cur.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
        elif cur:
            tables.append(cur)
            cur = []
    return tables


def test_every_table_row_has_a_heading_for_each_cell(report):
    out, *_ = report
    for table in _md_tables((out / "report.md").read_text()):
        header, *rows = table
        for row in rows:
            assert len(row) == len(header), (header, row)


def test_retime_prose_says_what_the_drake_runs_did(report):
    """The prose on the geared Drake runs agrees with the table of the same runs, and names
    no run that was not made (--quick simulates no --shape zvd)."""
    out, *_ = report
    md = (out / "report.md").read_text()
    sec = md.split("## How fast")[1].split("\n## ")[0]
    drake = next(t for t in _md_tables(sec) if t[0][0] == "retimed motion")
    header, *rows = drake
    col = {h: k for k, h in enumerate(header)}
    prose = next(p for p in sec.split("\n\n") if p.startswith("Drake (computed torque"))
    geared = [r for r in rows if r[col["backlash crossings"]] != "-"]
    assert geared
    for r in geared:
        said = prose.split(f"{r[0]} (h = ")[1].split(". ")[0]
        crossings = int(r[col["backlash crossings"]])
        assert ("crosses no backlash" in said) == (crossings == 0), (said, r)
        closed = float(r[col["most time one mesh is in the gap (ms)"]]) == 0
        assert ("keeps every mesh closed" in said) == closed, (said, r)
    if not any("zvd" in r[0] for r in rows):
        assert "zvd" not in prose.split("Dead band")[1]


def test_failing_check_is_red_at_the_top():
    bad = CheckResult("x", "b", 1.0, 1.0, 1e-12, False, "made to fail")
    good = CheckResult("x", "J", 0.0, 0.0, 1e-12, True)
    ver = {"cases": [{"name": "x", "n_samples": 1, "checks": [good.to_dict(), bad.to_dict()]}]}
    sec, failures = section_agreement(ver)
    assert failures == ["x/b"]
    html = render_html("t", Para("1 check(s) FAILED: x/b", css="banner-fail"), [sec])
    assert html.index("banner-fail") < html.index("<section")
    assert "<tr class='fail'>" in html


def test_the_three_kinds_are_counted_apart():
    rows = [
        _row("J", "independent"),
        _row("b", "independent"),
        _row("force-balance", "residual"),
        _row("cond", "expectation"),
    ]
    ver = {"cases": [{"name": "x", "n_samples": 3, "checks": rows}]}
    assert check_counts(ver) == {"independent": 2, "residual": 1, "expectation": 1}
    assert describe_counts(check_counts(ver)) == (
        "2 independent checks, 1 solver residual, 1 expectation"
    )
    sec, _ = section_agreement(ver)
    tables = [b for b in sec.blocks if isinstance(b, Table)]
    per_case = next(t for t in tables if "independent" in t.header)
    row = dict(zip(per_case.header, per_case.rows[0]))
    assert (row["independent"], row["residuals"], row["expectations"]) == ("2", "1", "1")
    every = next(t for t in tables if "kind" in t.header)
    k = every.header.index("kind")
    assert [r[k] for r in every.rows] == ["independent", "independent", "residual", "expectation"]
    # A row of an older verify JSON, without a kind, is not counted as an independent check.
    old = {k: v for k, v in _row("tau", "independent").items() if k != "kind"}
    ver["cases"][0]["checks"].append(old)
    assert check_counts(ver) == {
        "independent": 2,
        "residual": 1,
        "expectation": 1,
        "unclassified": 1,
    }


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


def test_strategy_panels_share_a_scale_only_where_the_torques_are_alike():
    # the preload move: ~1.5 mN m without a preload, ~0.15 N m with it (allocation_preload.png)
    assert scale_groups([1.5e-3, 1.5e-3, 1.4e-3, 0.145, 0.145]) == ((0, 1, 2), (3, 4))
    # the paper move: every strategy about 12-14 N m, one scale for all
    assert scale_groups([12.2, 12.3, 11.7, 12.2, 14.0]) == ((0, 1, 2, 3, 4),)


def test_decay_against_the_closed_form():
    # Synthetic runs: one on the closed form, one 10 % of e0 above it in x and 20 % in y.
    w, e0 = 2 * np.pi * 16, (0.002, 0.001, 0.01)
    t = np.linspace(0, 0.2, 2001)
    cf = critically_damped_decay(t, w)
    exact = DecayRun("computed-torque", t, *(e * cf for e in e0))
    off = DecayRun(
        "feedforward-pd", t, exact.error_x + 0.1 * e0[0], exact.error_y + 0.2 * e0[1],
        exact.error_phi,
    )  # fmt: skip
    fig, table = decay_blocks([exact, off], w=w, e0=e0)
    assert isinstance(fig, Figure) and fig.png.startswith(b"\x89PNG")
    assert [h.split(" -")[0] for h in table.header[1:4]] == ["max |e_x", "max |e_y", "max |e_phi"]
    rows = {r[0]: r for r in table.rows}
    assert rows["computed-torque"][1:] == ["0 %", "0 %", "0 %", "yes"]
    assert rows["feedforward-pd"][1:] == ["10 %", "20 %", "0 %", "no"]
    # From a study's histories: the x, y and phi columns of each controller's error.
    err = np.stack([exact.error_x, exact.error_y, exact.error_phi], -1)
    runs = decay_runs({"t": t, "e0": e0, "computed-torque": {"error": err}})
    assert [r.controller for r in runs] == ["computed-torque"]
    for axis in ("x", "y", "phi"):
        assert np.array_equal(runs[0].error(axis), exact.error(axis))


def test_decay_figure_draws_x_y_phi_with_units_and_says_the_band_is_computed_torques():
    w, e0 = 2 * np.pi * 16, (0.002, 0.001, 0.01)
    t = np.linspace(0, 0.2, 201)
    cf = critically_damped_decay(t, w)
    runs = [DecayRun(c, t, *(e * cf for e in e0)) for c in ("computed-torque", "feedforward-pd")]
    fig = decay_figure(runs, w=w, e0=e0)
    title = fig.get_suptitle()
    assert "band is the check on computed-torque" in title
    assert "feedforward-pd drawn for comparison" in title
    top = [ax.get_title() for ax in fig.axes[:3]]
    assert top == ["x - x_ref, e0 = 0.002 m", "y - y_ref, e0 = 0.001 m",
                   "phi - phi_ref, e0 = 0.01 rad"]  # fmt: skip
    assert fig.axes[0].get_ylabel() == "error / e0 (1)"
    assert all(ax.get_xlabel() == "t (ms)" for ax in fig.axes[3:6])
    plt.close(fig)
    # An axis the run does not start off (e0 = 0) has nothing to decay: it is left out.
    fig = decay_figure(runs, w=w, e0=(0.002, 0.0, 0.01))
    assert [ax.get_title().split(" -")[0] for ax in fig.axes[:2]] == ["x", "phi"]
    assert len(fig.axes) == 4
    plt.close(fig)


#: The closed form against scipy's integration of the ODE: solve_ivp's rtol / atol set the bar.
DECAY_ODE_TOL = 1e-8
#: The ODE reference's own tolerances, two orders and more below DECAY_ODE_TOL (e is O(1)).
ODE_RTOL, ODE_ATOL = 1e-11, 1e-12


def test_the_drawn_closed_form_solves_the_critically_damped_ode():
    # The report draws sim_studies' closed form; integrate e'' + 2 w e' + w^2 e = 0 from
    # e(0) = 1, e'(0) = 0 independently and compare.
    from scipy.integrate import solve_ivp

    w = 2 * np.pi * 16
    t = np.linspace(0.0, 0.2, 201)
    sol = solve_ivp(lambda _, y: [y[1], -2 * w * y[1] - w**2 * y[0]], (0.0, 0.2), [1.0, 0.0],
                    t_eval=t, rtol=ODE_RTOL, atol=ODE_ATOL)  # fmt: skip
    np.testing.assert_allclose(critically_damped_decay(t, w), sol.y[0], atol=DECAY_ODE_TOL)


def test_capability_maps_join_the_conditioning_section():
    mechs = {k: load_mechanism(k) for k in ("3rrr", "4rrr")}
    sec = section_conditioning(mechs, resolution=21)
    names = [b.name for b in sec.blocks if isinstance(b, Figure)]
    assert names == ["conditioning_map.png", "capability_3rrr_vs_4rrr.png"]
