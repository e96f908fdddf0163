"""Long trajectories in blocks: ``id`` and ``allocate`` give, block by block, exactly what one
pass over the whole gives, and a long MathematicalProgram run says first how long it takes.

Peak memory itself is measured by ``benchmarks/bench_long_runs.py`` (not in a test)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_runner import run_cli

import rrr_drake.commands.allocate as allocate_command
import rrr_drake.reference.formulations as formulations
from rrr_drake.cli import main
from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import preset, trajectory_to_csv
from rrr_drake.reference.formulations import torque_profile, torque_profile_blocks

#: Blocks of 7 and 37 samples: the coarsest splits, with boundaries everywhere along a preset.
SMALL_BLOCK = 7
CLI_BLOCK = 37
#: The same per-sample arithmetic on the same inputs, in another batch: bitwise equal in
#: practice; 1e-12 of each column's scale leaves room for a BLAS kernel that blocks a batch
#: differently (an exact identity up to round-off).
SAME_RTOL = 1e-12


@pytest.mark.parametrize("formulation", ["screw", "drake"])
@pytest.mark.parametrize("mech_name", ["4rrr", "tests/mechanisms/asym4-geared-all.toml"])
def test_blocks_give_the_whole_profile(formulation, mech_name):
    mech = load_mechanism(mech_name)
    # phi swings 0.8 rad: a 4-RRR's actuated angle passes -pi, so the blocks must unwrap
    # across their boundaries as one pass does
    traj = preset("circle", phi_amplitude=0.8, n_samples=101)
    whole = torque_profile(mech, traj, formulation=formulation)
    parts = list(
        torque_profile_blocks(mech, traj, formulation=formulation, block_samples=SMALL_BLOCK)
    )
    assert len(parts) == -(-traj.n_samples // SMALL_BLOCK)
    for key in ("t", "theta", "theta_dot", "theta_ddot", "J", "b", "tau", "cond"):
        a = getattr(whole, key)
        b = np.concatenate([getattr(p, key) for p in parts])
        scale = np.abs(a).max()
        assert np.all(np.abs(a - b) <= SAME_RTOL * scale), key
    if mech_name == "4rrr":
        assert whole.theta.min() < -np.pi  # the unwrapping was exercised


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_id_in_blocks_writes_what_one_pass_writes(tmp_path, capsys, monkeypatch):
    argv = ["id", "-m", "4rrr-geared", "-t", "circle"]
    rc, one, _ = _run([*argv, "-o", str(tmp_path / "one.csv")], capsys)
    assert rc == 0
    monkeypatch.setattr(formulations, "BLOCK_SAMPLES", CLI_BLOCK)
    rc, blocks, _ = _run([*argv, "-o", str(tmp_path / "blocks.csv")], capsys)
    assert rc == 0
    assert (tmp_path / "one.csv").read_bytes() == (tmp_path / "blocks.csv").read_bytes()
    assert one.replace("one.csv", "X") == blocks.replace("blocks.csv", "X")


def test_an_unreachable_pose_in_a_later_block_is_named_in_the_whole(tmp_path, monkeypatch):
    traj = preset("paper")
    x = traj.x.copy()
    x[250, 0] = 5.0  # 5 m away: out of every chain's reach
    bad = type(traj)(t=traj.t, x=x, xi=traj.xi, xi_dot=traj.xi_dot)
    path = tmp_path / "far.csv"
    path.write_text(trajectory_to_csv(bad))
    for cmd in ("id", "allocate"):
        r = run_cli(cmd, "-t", str(path), "--no-consistency-check", cwd=tmp_path)
        assert r.returncode == 2
        (line,) = r.stderr.strip().splitlines()
        assert f"sample 250 (t = {traj.t[250]:.6g} s)" in line, line


@pytest.mark.parametrize("backend", ["closed-form", "mp"])
def test_cli_allocate_in_blocks_gives_what_one_pass_gives(tmp_path, capsys, monkeypatch, backend):
    # power with either preload sign and tight limits: pattern switches and two infeasible runs,
    # so the blocks' boundaries cut through both
    argv = ["allocate", "-t", "circle", "--method", "power", "--preload-sign", "either"]
    argv += ["--tau-max", "0.14", "--backend", backend]

    def run(name):
        rc, out, _ = _run(
            [*argv, "-o", str(tmp_path / f"{name}.csv"), "--json", str(tmp_path / f"{name}.json")],
            capsys,
        )
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        cert = doc["summary"].get("certificate", {})
        for key in ("mp_seconds", "closed_form_seconds"):  # wall times differ run to run
            cert.pop(key, None)
        text = "\n".join(ln for ln in out.splitlines() if "wrote" not in ln)
        return rc, (tmp_path / f"{name}.csv").read_bytes(), doc, text

    rc1, csv1, doc1, text1 = run("one")
    monkeypatch.setattr(allocate_command, "BLOCK_SAMPLES", CLI_BLOCK)
    rc2, csv2, doc2, text2 = run("blocks")
    assert rc1 == rc2 == 1  # infeasible samples
    assert "INFEASIBLE: 44 of 401 samples, in 2 runs" in text1  # what the case is chosen for
    assert doc1["summary"]["n_switches"] > 0
    assert csv1 == csv2
    assert doc1 == doc2
    assert text1 == text2


def test_a_long_mathematical_program_run_says_first_how_long_it_takes(capsys, monkeypatch):
    monkeypatch.setattr(allocate_command, "LARGE_N", 100)
    rc, out, _ = _run(["allocate", "-t", "circle", "--method", "power"], capsys)
    assert rc == 0
    lines = out.splitlines()
    (k,) = [i for i, ln in enumerate(lines) if "--backend closed-form" in ln]
    first_summary = next(i for i, ln in enumerate(lines) if ln.startswith("mechanism "))
    assert k < first_summary  # before the run's results, not after them
    assert "for 401 samples" in lines[k] and "measured on the first 256" in lines[k]


def test_cli_allocate_in_blocks_on_six_chains_measures_every_mu_against_one_triple(
    tmp_path, capsys, monkeypatch
):
    # n > 4: the mu_j columns are internal forces against three reference chains, which the run
    # picks over the whole move (the best conditioned triple); in blocks it must pick the same
    # triple for every block, or the columns would change meaning at a block's edge.
    mech = str(Path(__file__).resolve().parents[1] / "verify" / "mechanisms" / "asym6.toml")
    argv = ["allocate", "-m", mech, "-t", "paper", "--method", "power", "--preload-min", "0.2"]
    argv += ["--backend", "closed-form"]

    def run(name):
        out = tmp_path / f"{name}.csv"
        rc, text, _ = _run([*argv, "-o", str(out)], capsys)
        return rc, out.read_bytes(), "\n".join(ln for ln in text.splitlines() if "wrote" not in ln)

    one = run("one")
    monkeypatch.setattr(allocate_command, "BLOCK_SAMPLES", CLI_BLOCK)
    blocks = run("blocks")
    assert one == blocks
