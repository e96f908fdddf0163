"""Every script in examples/ runs to completion (exit 0) as a user would run it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

#: A generous wall-clock bound so a hung example fails instead of stalling the suite.
EXAMPLE_TIMEOUT_S = 300


def test_there_are_examples():
    assert len(EXAMPLES) >= 4


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(script)],  # as the docstrings say; outputs go to the cwd
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=EXAMPLE_TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip(), "an example prints what it found"
    assert "Traceback" not in proc.stderr
