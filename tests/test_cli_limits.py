"""Arguments whose size is bounded before any work: one line, exit 2, nothing written."""

from __future__ import annotations

import pytest
from cli_runner import run_cli

from rrr_drake.errors import SweepError
from rrr_drake.studies.workspace import MAX_RESOLUTION
from rrr_drake.sweep import parse_spec

SPEC = 'base = ["4rrr"]\ntrajectories = ["paper"]\nsamples = 1\n[workspace]\nresolution = {r}\n'


def test_workspace_refuses_a_grid_too_large_before_it_creates_the_directory(tmp_path):
    r = run_cli("workspace", "--resolution", "100000", "--out", "ws", cwd=tmp_path)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert f"--resolution 100000: at most {MAX_RESOLUTION} points per axis" in line
    assert not (tmp_path / "ws").exists()


@pytest.mark.parametrize("r", [1, MAX_RESOLUTION + 1, 100000])
def test_a_sweep_spec_bounds_its_workspace_resolution(r):
    with pytest.raises(
        SweepError, match=f"resolution: expected an integer from 2 to {MAX_RESOLUTION}"
    ):
        parse_spec(SPEC.format(r=r), source="spec")


def test_the_largest_workspace_resolution_is_accepted():
    spec = parse_spec(SPEC.format(r=MAX_RESOLUTION), source="spec")
    assert spec.workspace.resolution == MAX_RESOLUTION
