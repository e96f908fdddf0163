"""Nothing lost: a sweep process killed mid-run and resumed, a worker killed mid-run, and a
scheduler and worker started as separate processes all give the rows of an uninterrupted
in-process computation (no Dask), exactly, with no duplicates.

Every wait is bounded (:data:`WAIT_S`); every process started here is killed at the end.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sweep_rows import assert_same_rows

from rrr_drake.sweep import parse_spec, run_sweep, sweep_rows
from rrr_drake.sweep.metrics import Study
from rrr_drake.sweep.run import dask_client, run_tasks
from rrr_drake.sweep.spec import designs
from rrr_drake.sweep.store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
#: Bound on every wait for a process or a file (a loaded 2-core machine starts a Dask worker
#: and imports the package in a few seconds).
WAIT_S = 120.0

#: 24 designs on a fine workspace grid (tens of ms each), so a run lasts long enough to be
#: stopped in the middle.
SPEC = """
base = "4rrr"
trajectories = ["paper", "preload"]
samples = 24
seed = 3
[workspace]
resolution = 41
[[parameters]]
name = "l1"
path = "chains.*.link1.length"
range = [0.18, 0.22]
[[parameters]]
name = "rp"
path = "platform_radius"
range = [0.04, 0.06]
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _wait_for(pred, what: str):
    t0 = time.monotonic()
    while time.monotonic() - t0 < WAIT_S:
        v = pred()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _parts(out: Path) -> list[Path]:
    d = out / "parts"
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


@pytest.fixture(scope="module")
def reference():
    spec = parse_spec(SPEC, source="spec")
    return spec, sweep_rows(spec)


def test_killed_sweep_process_resumes_to_the_same_rows(tmp_path, reference):
    spec, want = reference
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "rrr_drake", "sweep", str(path), "--out", str(out)]
    proc = subprocess.Popen(
        cmd + ["--workers", "1", "--chunk", "1"], env=_env(), start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _wait_for(lambda: _parts(out), "the first part")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the command, its cluster and its workers
        proc.wait(timeout=WAIT_S)
    assert not (out / "results.parquet").exists(), "the run ended before it was killed"
    n_parts = len(_parts(out))
    assert 1 <= n_parts < len(designs(spec))
    res = run_sweep(spec, out, workers=1, resume=True)
    assert res.skipped >= n_parts and res.computed == len(designs(spec)) - res.skipped
    assert_same_rows(res.table.to_pylist(), want)


def test_killed_worker_loses_nothing(tmp_path, reference):
    spec, want = reference
    store = ResultStore(tmp_path / "out", spec)
    store.check(resume=False)
    store.create()
    todo = designs(spec)
    with dask_client(workers=2) as client:
        client.wait_for_workers(2, timeout=WAIT_S)
        victim = next(iter(client.run(os.getpid).values()))
        seen = {}

        def kill_on_first_part():
            _wait_for(lambda: _parts(store.out), "the first part")
            seen["parts"] = len(_parts(store.out))
            os.kill(victim, signal.SIGKILL)

        killer = threading.Thread(target=kill_on_first_part, daemon=True)
        killer.start()
        failures = run_tasks(client, Study.from_spec(spec), todo, store, chunk=1)
        killer.join(timeout=WAIT_S)
    assert failures == []
    assert seen["parts"] < len(todo), "the run ended before the worker was killed"
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)
    assert_same_rows(store.merge(todo).to_pylist(), want)


def _start(cmd) -> subprocess.Popen:
    return subprocess.Popen(
        cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip


def _scheduler_address(proc: subprocess.Popen) -> str:
    lines: queue.Queue = queue.Queue()

    def read():
        for line in proc.stderr:
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    t0 = time.monotonic()
    while time.monotonic() - t0 < WAIT_S:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            assert proc.poll() is None, "the scheduler exited"
            continue
        if "Scheduler at:" in line:
            return line.split("Scheduler at:", 1)[1].strip()
    raise AssertionError("the scheduler did not print its address")


def test_external_scheduler_and_worker_give_the_same_rows(tmp_path, reference):
    spec, want = reference
    loopback = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0", "--no-dashboard"]
    procs = []
    try:
        sched = _start(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0", *loopback]
        )
        procs.append(sched)
        address = _scheduler_address(sched)
        assert address.startswith("tcp://127.0.0.1:")
        worker = [sys.executable, "-m", "distributed.cli.dask_worker", address]
        procs.append(_start([*worker, "--nworkers", "1", "--nthreads", "1", *loopback]))
        with dask_client(scheduler=address) as client:  # a sweep waits for workers: bound it
            client.wait_for_workers(1, timeout=WAIT_S)
        res = run_sweep(spec, tmp_path / "out", scheduler=address)
        assert_same_rows(res.table.to_pylist(), want)
    finally:
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=WAIT_S)
