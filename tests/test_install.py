"""A non-editable install: the wheel carries the verification suite, and ``verify`` and
``report --cases`` run from an empty directory with nothing of the clone on the path."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from cli_runner import run_cli

REPO = Path(__file__).resolve().parents[1]

#: Building the wheel and making the venv, without downloads: the build uses this
#: interpreter's setuptools and wheel, the venv sees this interpreter's packages (Drake, numpy,
#: ...) and the wheel is installed without its dependencies.
BUILD_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A venv holding the package installed from a freshly built wheel: its python."""
    if importlib.util.find_spec("wheel") is None:
        pytest.skip("the `wheel` package (the test extra) is needed to build a wheel offline")
    root = tmp_path_factory.mktemp("install")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", "--no-build-isolation", "--no-deps", "-w", str(root / "dist"), str(REPO)],
        check=True,
        capture_output=True,
        timeout=BUILD_TIMEOUT_S,
        env=_env(),
    )
    (wheel,) = (root / "dist").glob("rrr_drake-*.whl")
    venv.create(root / "venv", system_site_packages=True, with_pip=False)
    python = root / "venv" / "bin" / "python"
    subprocess.run(
        # --ignore-installed: into the venv even where the interpreter's own site-packages
        # (which the venv sees) hold an (editable) rrr_drake already
        [*pip, "--python", str(python), "install", "--no-deps", "--ignore-installed", str(wheel)],
        check=True,
        capture_output=True,
        timeout=BUILD_TIMEOUT_S,
        env=_env(),
    )
    return python


def _env() -> dict:
    """This environment without the clone on the path (a user's shell after ``pip install``)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@pytest.mark.slow
def test_verify_runs_from_an_empty_directory_after_a_wheel_install(installed, tmp_path):
    probe = subprocess.run(
        [str(installed), "-c", "import rrr_drake; print(rrr_drake.__file__)"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        check=True,
    )
    # the package imported is the wheel's copy in the venv, not the clone
    assert Path(probe.stdout.strip()).is_relative_to(installed.parents[1])
    r = run_cli("verify", "--quick", cwd=tmp_path, python=installed, env=_env())
    assert r.returncode == 0, r.stderr
    assert "verify: PASS" in r.stdout
    # every case of the clone's suite ran, the ones whose mechanism is a file among them
    for f in sorted((REPO / "verify" / "cases").glob("*.toml")):
        name = tomllib.loads(f.read_text()).get("name", f.stem)
        assert f"\n{name} " in r.stdout, name
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_an_installed_report_takes_cases_whose_paths_are_relative_to_the_case_file(
    installed, tmp_path
):
    # a case outside the suite, naming its mechanism relative to itself
    (tmp_path / "mine").mkdir()
    mech = (REPO / "verify" / "mechanisms" / "asym4.toml").read_text()
    (tmp_path / "mine" / "m.toml").write_text(mech)
    (tmp_path / "mine" / "c.toml").write_text(
        'name = "mine"\nmechanism = "m.toml"\n[trajectory]\npreset = "circle"\n'
        "center = [0.01, -0.005]\nn_samples = 101\n"
    )
    out = tmp_path / "rep"
    r = run_cli(
        "report",
        "--quick",
        "--no-html-runs",
        "--cases",
        "mine/c.toml",
        "--out",
        str(out),
        cwd=tmp_path,
        python=installed,
        env=_env(),
    )
    assert r.returncode == 0, r.stderr
    report = (out / "report.md").read_text()
    assert "mine" in report and "asym4-mixed" not in report  # the given case, alone
