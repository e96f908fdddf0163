"""``rrr-drake allocate`` with drives: tau_motor columns and the motor torque limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rrr_drake.cli import main
from rrr_drake.commands.allocate import allocate_columns

PRESET = Path(__file__).resolve().parent.parent / "rrr_drake" / "presets" / "4rrr-geared.toml"
#: A motor limit that the paper's 10 g move exceeds near its end (its peak tau_motor is 0.64
#: N m), so that some samples are feasible and some are not.
LOW_LIMIT = 0.55
#: Both CSVs carry 12 significant digits of the same torques (torques ~0.5 N m).
CSV_RTOL, CSV_ATOL = 1e-10, 1e-12


def _limited(tmp_path: Path) -> Path:
    text = PRESET.read_text().replace(
        "motor_torque_limit = 1.11", f"motor_torque_limit = {LOW_LIMIT}"
    )
    path = tmp_path / "limited.toml"
    path.write_text(text)
    return path


def _csv(path: Path):
    return np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")


def test_motor_limit_makes_exactly_the_samples_id_flags_infeasible(tmp_path, capsys):
    mech = _limited(tmp_path)
    out, ref = tmp_path / "alloc.csv", tmp_path / "id.csv"
    args = ["allocate", "-m", str(mech), "-t", "paper", "--backend", "closed-form"]
    assert main([*args, "-o", str(out)]) == 1
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if "motor torque limit" in ln]
    assert lines and f"> {LOW_LIMIT:g} N m" in lines[0]
    assert main(["id", "-m", str(mech), "-t", "paper", "-o", str(ref)]) == 0
    a, d = _csv(out), _csv(ref)
    assert list(a.dtype.names) == allocate_columns(4, drives=True)
    # id's min-norm motor torques (the id command's own pipeline) flag the same samples.
    tm = np.column_stack([d[f"tau_motor_{i}"] for i in range(1, 5)])
    over = (np.abs(tm) > LOW_LIMIT).any(axis=1)
    assert 0 < over.sum() < over.size
    assert np.array_equal(a["status"] == "infeasible", over)
    ok = ~over
    am = np.column_stack([a[f"tau_motor_{i}"] for i in range(1, 5)])
    assert np.all(np.abs(am[ok]) <= LOW_LIMIT)
    # Both commands' CSVs carry 12 digits of the same min-norm torques.
    assert np.allclose(am[ok], tm[ok], rtol=CSV_RTOL, atol=CSV_ATOL)


def test_plain_mechanism_keeps_the_plain_allocate_header(tmp_path, capsys):
    out = tmp_path / "plain.csv"
    assert main(["allocate", "-t", "paper", "--backend", "closed-form", "-o", str(out)]) == 0
    assert out.read_text().splitlines()[0].split(",") == allocate_columns(4)
