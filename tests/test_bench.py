"""The benchmark's plumbing and its JSON contract; no speed is asserted here."""

from __future__ import annotations

import json
import math

from rrr_drake.bench import TARGETS_NOTE
from rrr_drake.cli import main

CONTRACT_KEYS = (
    "screw_id_samples_per_s",
    "drake_reference_us_per_sample",
    "mp_allocation_us_per_sample",
    "closed_form_allocation_us_per_sample",
    "sim_realtime_factor_h1e-3",
    "sim_realtime_factor_h1e-4",
    "peak_memory_mb_n1e5",
    "sweep_designs_per_s",
)


def test_bench_json_contract(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    res = json.loads(out.read_text())
    for key in CONTRACT_KEYS:
        assert math.isfinite(res[key]) and res[key] > 0, key
        assert key.split(" ")[0] in table
    assert res["machine"]["cores"] >= 1 and res["machine"]["cpu"]
    assert set(res["versions"]) >= {"drake", "numpy", "scipy", "python"}
    assert ">= 1e+06" in table  # the targets are printed beside the figures
    (key_line,) = [x for x in table.splitlines() if x.startswith("screw_id_samples_per_s")]
    assert key_line.startswith("screw_id_samples_per_s (N = 1e5)")  # the N the key is measured at
    assert TARGETS_NOTE in table  # a MISSED target is explained, and the exit status stays 0
