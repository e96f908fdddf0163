"""One output directory, one sweep at a time: a second live run is refused naming the first's
pid, a merge deletes only the parts it read, results of another package version are not
resumed; a failed task's traceback goes to a log file, not the terminal; an unreachable
scheduler fails within its short timeout, having said what it waits for."""

from __future__ import annotations

import json
import time

import pytest
from cli_runner import run_cli

import rrr_drake
import rrr_drake.sweep.run as sweep_run
from rrr_drake.errors import SweepError
from rrr_drake.sweep import parse_spec, run_sweep, sweep_rows
from rrr_drake.sweep.metrics import Study
from rrr_drake.sweep.run import ERROR_LOG, SCHEDULER_TIMEOUT
from rrr_drake.sweep.spec import designs
from rrr_drake.sweep.store import PARTS, SPEC_JSON, ResultStore

SPEC = """
base = ["4rrr"]
trajectories = ["paper"]
samples = 2
seed = 3
[workspace]
resolution = 5
[[parameters]]
name = "mp"
path = "platform.mass"
range = [0.4, 0.7]
"""
#: Process start, the imports and the connection attempt: the attempt itself is bounded by
#: SCHEDULER_TIMEOUT; 30 s more covers a loaded machine's start-up.
STARTUP_S = 30.0


@pytest.fixture()
def spec_file(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return path


def test_a_second_live_run_on_a_directory_is_refused_naming_the_holder(tmp_path, spec_file):
    spec = parse_spec(SPEC, source="spec")
    store = ResultStore(tmp_path / "out", spec)
    with store.lock():  # this process is the live run
        holder = (tmp_path / "out" / ".lock").read_text().strip()
        r = run_cli("sweep", str(spec_file), "--out", "out", "--workers", "1", cwd=tmp_path)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert f"another sweep (pid {holder}) is running" in line
    assert not (tmp_path / "out" / SPEC_JSON).exists()  # the refused run wrote nothing


def test_a_refused_start_leaves_no_directory(tmp_path):
    spec = parse_spec(SPEC, source="spec")
    with pytest.raises(SweepError, match="no Dask scheduler answered"):
        run_sweep(spec, tmp_path / "new", scheduler="tcp://127.0.0.1:1")
    assert not (tmp_path / "new").exists()


def test_merge_deletes_only_the_parts_it_read(tmp_path, monkeypatch):
    spec = parse_spec(SPEC, source="spec")
    rows = sweep_rows(spec)
    store = ResultStore(tmp_path / "out", spec)
    store.check(resume=False)
    store.create()
    store.write_part(rows[:1])
    other = ResultStore(tmp_path / "out", spec)  # another writer on the same directory
    read_all = ResultStore.read_all

    def read_then_other_writes(self, parts=None):
        table = read_all(self, parts)
        monkeypatch.setattr(ResultStore, "read_all", read_all)
        other.write_part(rows[1:])  # a part that arrives after the merge listed the parts
        return table

    monkeypatch.setattr(ResultStore, "read_all", read_then_other_writes)
    merged = store.merge(designs(spec))
    assert merged.num_rows == 1
    left = sorted((tmp_path / "out" / PARTS).glob("*.parquet"))
    assert len(left) == 1  # the late part survives, for the next merge
    assert store.merge(designs(spec)).num_rows == len(rows)


def test_results_of_another_version_are_not_resumed(tmp_path, spec_file, monkeypatch):
    spec = parse_spec(SPEC, source="spec")
    fp = spec.fingerprint()
    monkeypatch.setattr(rrr_drake, "__version__", "0.0.1")
    assert spec.fingerprint() != fp  # the version is part of the fingerprint
    out = tmp_path / "out"
    (out / PARTS).mkdir(parents=True)
    doc = {"fingerprint": spec.fingerprint(), "version": "0.0.1", "spec": spec.canonical()}
    (out / SPEC_JSON).write_text(json.dumps(doc))
    monkeypatch.undo()
    r = run_cli("sweep", str(spec_file), "--out", "out", "--resume", cwd=tmp_path)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert f"computed by rrr_drake 0.0.1, this is {rrr_drake.__version__}" in line


def test_an_unreachable_scheduler_says_what_it_waits_for_and_fails_soon(tmp_path, spec_file):
    t0 = time.monotonic()
    r = run_cli("sweep", str(spec_file), "--out", "out", "--scheduler", "tcp://127.0.0.1:1",
                cwd=tmp_path)  # fmt: skip
    wall = time.monotonic() - t0
    assert r.returncode == 2
    assert "connecting to the Dask scheduler at tcp://127.0.0.1:1" in r.stdout
    (line,) = r.stderr.strip().splitlines()
    assert f"no Dask scheduler answered within {SCHEDULER_TIMEOUT:g} s" in line
    assert wall < SCHEDULER_TIMEOUT + STARTUP_S
    assert not (tmp_path / "out").exists()


def test_failed_tasks_log_their_tracebacks_to_a_file_not_the_terminal(tmp_path, monkeypatch, capfd):
    spec = parse_spec(SPEC, source="spec")
    good = Study.from_spec(spec)
    # a study whose trajectories are missing: every task raises a TypeError on its worker
    broken = Study(**{**good.__dict__, "trajectory_data": None})
    monkeypatch.setattr(sweep_run.Study, "from_spec", classmethod(lambda cls, s: broken))
    with pytest.raises(SweepError) as err:
        run_sweep(spec, tmp_path / "out", workers=1)
    log = tmp_path / "out" / ERROR_LOG
    assert f"(every traceback in {log})" in str(err.value)
    text = log.read_text()
    assert "TypeError" in text and 'File "' in text  # the worker's traceback
    terminal = capfd.readouterr()
    assert "Compute Failed" not in terminal.err + terminal.out
    assert "Traceback" not in terminal.err + terminal.out
