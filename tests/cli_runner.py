"""Run ``rrr-drake`` as a user does: a child process, its output captured, its time bounded."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

#: A hung command fails its test instead of stalling the suite (the slowest CLI test run here
#: takes a few seconds).
CLI_TIMEOUT_S = 120


def run_cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m rrr_drake ARGV`` in ``cwd``, with this process's environment."""
    return subprocess.run(
        [sys.executable, "-m", "rrr_drake", *argv],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=dict(os.environ),
        timeout=CLI_TIMEOUT_S,
    )
