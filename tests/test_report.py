"""The compare-formulations report: every section present, every image decodes, failures red."""

from __future__ import annotations

import base64
import io
import json
import re

import pytest
from PIL import Image

from rrr_drake.checks import CheckResult
from rrr_drake.cli import main
from rrr_drake.document import Para, render_html
from rrr_drake.report import build_report, section_agreement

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
    out = tmp_path_factory.mktemp("report")
    return build_report(out, quick=True, progress=False)


def test_every_section_present(report):
    html = (report.out_dir / "index.html").read_text()
    md = (report.out_dir / "report.md").read_text()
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
    assert report.passed and "All checks passed." in html


def test_every_image_decodes(report):
    html = (report.out_dir / "index.html").read_text()
    uris = re.findall(r"src='data:image/png;base64,([^']+)'", html)
    pngs = sorted(report.out_dir.glob("*.png"))
    assert len(uris) == len(pngs) >= 10
    for data in uris:
        img = Image.open(io.BytesIO(base64.b64decode(data)))
        img.verify()
    for p in pngs:
        with Image.open(p) as img:
            assert img.size[0] > 100 and img.size[1] > 100
        assert f"]({p.name})" in (report.out_dir / "report.md").read_text()


def test_page_is_self_contained(report):
    html = (report.out_dir / "index.html").read_text()
    assert "<script" not in html
    assert not re.findall(r"(?:src|href)=['\"]https?://", html)
    for link in re.findall(r"href='(run_[^']+\.html)'", html):
        page = (report.out_dir / link).read_text()
        assert not re.findall(r"<script[^>]+src=['\"]https?://", page)


def test_failing_check_is_red_at_the_top():
    bad = CheckResult("x", "b", 1.0, 1.0, 1e-12, False, "made to fail")
    good = CheckResult("x", "J", 0.0, 0.0, 1e-12, True)
    ver = {"cases": [{"name": "x", "n_samples": 1, "checks": [good.to_dict(), bad.to_dict()]}]}
    sec, failures = section_agreement(ver)
    assert failures == ["x/b"]
    html = render_html("t", Para("1 check(s) FAILED: x/b", css="banner-fail"), [sec])
    assert html.index("banner-fail") < html.index("<section")
    assert "<tr class='fail'>" in html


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
    assert "FAIL x/b" in capsys.readouterr().out
    assert "banner-fail" in (out / "index.html").read_text()
