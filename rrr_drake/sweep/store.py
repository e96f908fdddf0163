"""A sweep's results directory: Parquet parts as rows arrive, the merged table at the end.

Layout of ``DIR``::

    spec.json          the spec's fingerprint (of the spec, its data and the package version)
                       and canonical form, and the version (a resume must match them)
    parts/*.parquet    one part per batch of finished tasks, each written atomically
    results.parquet    the merged rows (and results.csv), one per design x trajectory
    .lock              held (flock) by the run using DIR, with its pid; gone when it ends

A part is written to a temporary name and renamed, so a killed run leaves only whole parts.
Merging reads every part (and an earlier ``results.parquet``), keeps the first row of each
(design, trajectory), orders the rows as the spec orders its designs and trajectories, writes
both tables atomically and only then deletes the parts it read. One run at a time uses DIR:
a second is refused while the first holds the lock (:meth:`ResultStore.lock`).
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

import rrr_drake
from rrr_drake.errors import SweepError
from rrr_drake.io import atomic_write_bytes, atomic_write_text
from rrr_drake.sweep.metrics import (
    RETIME_METRICS,
    SIM_METRICS,
    TRAJECTORY_METRICS,
    WORKSPACE_METRICS,
)
from rrr_drake.sweep.spec import Design, SweepSpec

#: Unit of every results column (1: dimensionless; '' for labels).
UNITS = {
    "design": "",
    "trajectory": "",
    "base": "",
    "chains": "1",
    "status": "",
    "reason": "",
    "peak_tau_min_norm": "N m",
    "rms_tau_min_norm": "N m",
    "peak_tau_power": "N m",
    "preload_feasible": "",
    "energy_power": "J",
    "min_sigma_jx": "1",
    "usable_workspace_fraction": "1",
    "accel_capability": "m/s^2",
    "accel_capability_preload": "m/s^2",
    "sim_max_error": "m",
    "sim_max_loop_gap": "m",
    "cycle_time": "s",
    "cycle_time_preload": "s",
}

RESULTS = "results.parquet"
RESULTS_CSV = "results.csv"
SPEC_JSON = "spec.json"
PARTS = "parts"
LOCK = ".lock"


def schema(spec: SweepSpec) -> pa.Schema:
    """The results columns, in order."""
    fields = [
        pa.field("design", pa.string()),
        pa.field("trajectory", pa.string()),
        pa.field("base", pa.string()),
        pa.field("chains", pa.int64()),
    ]
    fields += [pa.field(name, pa.float64()) for name in spec.parameter_names]
    fields += [pa.field("status", pa.string()), pa.field("reason", pa.string())]
    names = TRAJECTORY_METRICS + WORKSPACE_METRICS + (SIM_METRICS if spec.simulate else ())
    for name in names + (RETIME_METRICS if spec.retime else ()):
        fields.append(pa.field(name, pa.bool_() if name == "preload_feasible" else pa.float64()))
    return pa.schema(fields)


def rows_table(rows: list[dict], sch: pa.Schema) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=sch)


class ResultStore:
    """The results directory of one spec."""

    def __init__(self, out: str | Path, spec: SweepSpec) -> None:
        self.out = Path(out)
        self.spec = spec
        self.schema = schema(spec)
        self._seq = 0

    @property
    def parts_dir(self) -> Path:
        return self.out / PARTS

    def check(self, *, resume: bool) -> None:
        """Check, writing nothing, that DIR is new or holds a sweep of this spec to resume.

        Raises:
            SweepError: DIR holds a sweep and ``resume`` is false, or of another spec.
        """
        meta = self.out / SPEC_JSON
        if self.out.exists() and not self.out.is_dir():
            raise SweepError(f"--out {self.out}: exists and is not a directory")
        held = meta.exists() or (self.out / RESULTS).exists() or any(self._parts())
        if held and not resume:
            raise SweepError(
                f"--out {self.out}: already holds a sweep; pass --resume to continue it or "
                "choose another directory"
            )
        fp = self.spec.fingerprint()
        if held and meta.exists():
            try:
                doc = json.loads(meta.read_text())
                old, old_version = doc.get("fingerprint"), doc.get("version")
            except (OSError, ValueError, AttributeError):
                old = old_version = None
            if old != fp and old_version != rrr_drake.__version__:
                was = old_version or "(version not recorded)"
                raise SweepError(
                    f"--out {self.out}: holds results computed by rrr_drake {was}, this is "
                    f"{rrr_drake.__version__}; they cannot be resumed: choose another directory"
                )
            if old != fp:
                raise SweepError(
                    f"--out {self.out}: holds a sweep of another spec (fingerprint {old}, "
                    f"this spec {fp}); choose another directory"
                )

    def create(self) -> None:
        """Create DIR and its parts directory and record the spec (after :meth:`check`)."""
        try:
            self.parts_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"--out {self.out}: cannot create: {exc.strerror}") from None
        meta = self.out / SPEC_JSON
        doc = {
            "fingerprint": self.spec.fingerprint(),
            "version": rrr_drake.__version__,
            "spec": self.spec.canonical(),
        }
        atomic_write_text(meta, json.dumps(doc, indent=1, sort_keys=True) + "\n")

    def _parts(self) -> list[Path]:
        d = self.parts_dir
        return sorted(d.glob("part-*.parquet")) if d.is_dir() else []

    def write_part(self, rows: list[dict]) -> Path | None:
        """Write one part (atomically); returns its path (None for no rows)."""
        if not rows:
            return None
        self._seq += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:06d}.parquet"
        buf = pa.BufferOutputStream()
        pq.write_table(rows_table(rows, self.schema), buf)
        path = self.parts_dir / name
        atomic_write_bytes(path, buf.getvalue().to_pybytes())
        return path

    def read_all(self, parts: list[Path] | None = None) -> pa.Table:
        """Every row written so far (results.parquet first, then the parts in write order;
        ``parts``: those parts only)."""
        tables = []
        for p in [self.out / RESULTS] + (self._parts() if parts is None else parts):
            if p.exists():
                t = pq.read_table(p)
                if t.schema.names != self.schema.names:
                    raise SweepError(f"{p}: columns differ from this spec's results")
                tables.append(t.cast(self.schema))
        return pa.concat_tables(tables) if tables else self.schema.empty_table()

    def done(self) -> set[tuple[str, str]]:
        """The (design, trajectory) pairs already in DIR."""
        t = self.read_all()
        return set(zip(t.column("design").to_pylist(), t.column("trajectory").to_pylist()))

    def merge(self, designs: list[Design]) -> pa.Table:
        """Merge everything into results.parquet / results.csv, in spec order, no duplicates;
        then delete the parts it read (and no part written meanwhile)."""
        read = self._parts()
        t = self.read_all(read)
        order = {d.key: d.index for d in designs}
        traj_order = {name: k for k, name in enumerate(self.spec.trajectories)}
        keys = list(zip(t.column("design").to_pylist(), t.column("trajectory").to_pylist()))
        first: dict[tuple[str, str], int] = {}
        for i, k in enumerate(keys):
            if k[0] in order and k[1] in traj_order:
                first.setdefault(k, i)
        idx = sorted(first.values(), key=lambda i: (order[keys[i][0]], traj_order[keys[i][1]]))
        merged = t.take(pa.array(idx, type=pa.int64()))
        buf = pa.BufferOutputStream()
        pq.write_table(merged, buf)
        atomic_write_bytes(self.out / RESULTS, buf.getvalue().to_pybytes())
        atomic_write_bytes(self.out / RESULTS_CSV, table_csv(merged))
        for p in read:
            p.unlink(missing_ok=True)
        return merged

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold DIR for this run (an flock on ``DIR/.lock``, released when the process ends).

        A DIR created here and left holding only the lock (a run that failed before its first
        write) is removed again.

        Raises:
            SweepError: another live run holds DIR (naming its pid), or DIR cannot be created.
        """
        if self.out.exists() and not self.out.is_dir():
            raise SweepError(f"--out {self.out}: exists and is not a directory")
        created = not self.out.exists()
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise SweepError(f"--out {self.out}: cannot create: {exc.strerror}") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                raise SweepError(
                    f"--out {self.out}: another sweep (pid {holder}) is running on this "
                    "directory; wait for it to end, or choose another directory"
                ) from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            try:
                yield
            finally:
                # the run's work is over: the lock file goes (a run that opens the name now
                # gets a new file; one that opened this one finds it locked and refuses)
                (self.out / LOCK).unlink(missing_ok=True)
                if created and not any(self.out.iterdir()):
                    self.out.rmdir()
        finally:
            os.close(fd)


def table_csv(t: pa.Table) -> bytes:
    """CSV bytes of a table (quotes only where needed; NaN as 'nan', null as empty)."""
    out = io.BytesIO()
    pacsv.write_csv(t, out, pacsv.WriteOptions(quoting_style="needed"))
    return out.getvalue()


def read_results(out: str | Path) -> pa.Table:
    """``DIR/results.parquet`` of a finished sweep."""
    path = Path(out) / RESULTS
    if not path.exists():
        raise SweepError(f"{path}: no merged results (run or resume the sweep first)")
    return pq.read_table(path)
