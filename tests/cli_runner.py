"""Run ``rrr-drake`` as a user does: a child process, its output captured, its time bounded."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

#: A hung command fails its test instead of stalling the suite (the slowest CLI test run here
#: takes a few seconds).
CLI_TIMEOUT_S = 120


def run_cli(
    *argv: str, cwd: Path, python: str | Path = sys.executable, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``python -m rrr_drake ARGV`` in ``cwd``, with this process's environment (or ``env``);
    ``python``: another interpreter (an installed package's venv)."""
    return subprocess.run(
        [str(python), "-m", "rrr_drake", *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=dict(os.environ) if env is None else env,
        timeout=CLI_TIMEOUT_S,
    )
