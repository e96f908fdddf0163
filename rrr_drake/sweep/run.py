"""Running a sweep on Dask: a local cluster by default, or an existing scheduler's cluster.

Designs are sent in chunks (one task per chunk, :func:`rrr_drake.sweep.metrics.evaluate_designs`);
the rows of each batch of finished tasks become one Parquet part at once, so a run stopped in
any way keeps every finished row. A worker that dies mid-task is Dask's business: the scheduler
hands its tasks to another worker (``distributed.scheduler.allowed-failures`` times).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import traceback
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import pyarrow as pa

from rrr_drake.errors import SweepError
from rrr_drake.io import atomic_write_text
from rrr_drake.progress import Progress
from rrr_drake.sweep.metrics import Study, evaluate_designs
from rrr_drake.sweep.spec import Design, SweepSpec, designs
from rrr_drake.sweep.store import ResultStore
from rrr_drake.text import counted

#: Seconds to wait for a local cluster to start (its worker processes import Drake).
CONNECT_TIMEOUT = 15.0
#: Seconds to wait for a running scheduler to answer: one on the network answers within a
#: second; a wrong address or a scheduler not yet started should not hold the command longer.
SCHEDULER_TIMEOUT = 5.0
#: The file in the output directory that holds the tracebacks of failed tasks (their workers'
#: own log lines are kept off the terminal).
ERROR_LOG = "sweep-errors.log"
#: Tasks per worker the designs are cut into (enough for balance, few for small overhead).
TASKS_PER_WORKER = 4
#: Largest chunk, designs per task (keeps a lost task cheap and the progress bar moving).
MAX_CHUNK = 50


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did: the merged table and the design counts."""

    table: pa.Table
    n_designs: int
    computed: int
    skipped: int


def quiet_dask() -> None:
    """Keep distributed's log lines (worker restarts, closed streams) off the terminal."""
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)


@contextmanager
def dask_client(*, scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A distributed Client: to ``scheduler`` (tcp://host:port), or to a local cluster of
    ``workers`` single-threaded processes bound to 127.0.0.1 (started and stopped here).

    Raises:
        SweepError: the scheduler cannot be reached, or a bad worker count.
    """
    from distributed import Client, LocalCluster

    quiet_dask()
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(
                f"scheduler {scheduler}: no Dask scheduler answered within "
                f"{SCHEDULER_TIMEOUT:g} s: {exc}"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    n = (os.cpu_count() or 1) if workers is None else workers
    if n < 1:
        raise SweepError(f"--workers {n}: need at least 1")
    with _workers_ignore_sigint():
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address="127.0.0.1:0",  # loopback only; and no dashboard pages on it
            scheduler_kwargs={"dashboard": False},
            worker_dashboard_address=None,
            # a failed task's "Compute Failed" and its traceback (ERROR) stay off the
            # terminal too: run_sweep writes the tracebacks to ERROR_LOG instead
            silence_logs=logging.CRITICAL,
        )
    try:
        client = Client(cluster, timeout=CONNECT_TIMEOUT)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (an ignored signal stays ignored across exec
    and Python then installs no KeyboardInterrupt handler), so that Ctrl-C on the terminal,
    which reaches the whole process group, stops the command and not its workers (they would
    print tracebacks). The command's own handler is back once they run."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _identity(x):
    return x


def _chunks(todo: list[Design], n_workers: int, chunk: int | None) -> list[list[Design]]:
    if chunk is None:
        chunk = max(1, min(MAX_CHUNK, math.ceil(len(todo) / (TASKS_PER_WORKER * n_workers))))
    return [todo[i : i + chunk] for i in range(0, len(todo), chunk)]


def run_tasks(
    client, study: Study, todo: list[Design], store: ResultStore, *, chunk: int | None = None
) -> list[str]:
    """Evaluate ``todo`` on the client's cluster, one part per batch of finished tasks.

    Returns:
        One entry per failed task (its designs are not written; the others are): its line, then
        the worker's traceback.
    """
    from distributed import as_completed

    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    chunks = _chunks(todo, n_workers, chunk)
    token = uuid.uuid4().hex[:12]
    # The study is a task of its own: if the worker holding it dies, Dask recomputes it.
    study_f = client.submit(_identity, study, key=f"sweep-study-{token}")
    futures, chunk_of = [], {}
    for i, ch in enumerate(chunks):
        f = client.submit(evaluate_designs, study_f, ch, key=f"sweep-designs-{token}-{i:06d}")
        futures.append(f)
        chunk_of[f.key] = ch
    failures = []
    with Progress(len(todo), "sweep: designs") as bar:
        try:
            for batch in as_completed(futures, raise_errors=False).batches():
                rows, count = [], 0
                for f in batch:
                    ch = chunk_of[f.key]
                    if f.status == "error":
                        exc = f.exception()
                        tb = "".join(traceback.format_tb(f.traceback()))
                        failures.append(
                            f"designs {ch[0].index}-{ch[-1].index} ({ch[0].key}...): "
                            f"{type(exc).__name__}: {exc}\n{tb}"
                        )
                        continue
                    rows.extend(f.result())
                    count += len(ch)
                store.write_part(rows)
                bar.update(count)
        except BaseException:
            client.cancel(futures)
            raise
    return failures


def pending(spec: SweepSpec, store: ResultStore | None, all_designs: list[Design]) -> list[Design]:
    """The designs with a trajectory row missing from ``store`` (all of them without one)."""
    if store is None:
        return list(all_designs)
    done = store.done()
    return [d for d in all_designs if any((d.key, t) not in done for t in spec.trajectories)]


def run_sweep(
    spec: SweepSpec,
    out,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    chunk: int | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep into the directory ``out`` and merge its results.

    Args:
        spec: the validated spec.
        out: results directory (see :mod:`rrr_drake.sweep.store`).
        scheduler: address of an existing Dask scheduler; None: a local cluster.
        workers: processes of the local cluster (default: the number of cores).
        resume: continue the sweep already in ``out``, skipping its finished designs.
        chunk: designs per task (default: about 4 tasks per worker, at most 50 designs).

    Raises:
        SweepError: ``out`` holds another sweep (or one and no ``resume``); the scheduler is
            unreachable; some tasks failed (every other row is kept: fix and resume).
    """
    store = ResultStore(out, spec)
    with store.lock():
        return _run_locked(spec, store, scheduler, workers, resume, chunk)


def _run_locked(spec, store, scheduler, workers, resume, chunk) -> SweepOutcome:
    out = store.out
    store.check(resume=resume)
    all_designs = designs(spec)
    todo = pending(spec, store if resume else None, all_designs)
    failures: list[str] = []
    if todo:
        with dask_client(scheduler=scheduler, workers=workers) as client:
            store.create()  # only once the cluster answers: a failed start writes nothing
            failures = run_tasks(client, Study.from_spec(spec), todo, store, chunk=chunk)
    else:
        store.create()
    table = store.merge(all_designs)
    log = store.out / ERROR_LOG
    if not failures:
        log.unlink(missing_ok=True)  # an earlier run's, whose tasks have now all run
    else:
        atomic_write_text(log, "\n".join(failures))
        raise SweepError(
            f"{counted(len(failures), 'task')} failed, their designs have no rows (the others "
            f"are kept in {out}; --resume retries them): {failures[0].splitlines()[0]} "
            f"(every traceback in {log})"
        )
    return SweepOutcome(
        table=table, n_designs=len(all_designs), computed=len(todo),
        skipped=len(all_designs) - len(todo),
    )  # fmt: skip


def sweep_rows(spec: SweepSpec) -> list[dict]:
    """Every row of the spec computed in this process, without Dask, in spec order."""
    return evaluate_designs(Study.from_spec(spec), designs(spec))
