"""Output helpers: safe file writes (no half-written output) and CSV formatting.

Every file the package writes goes through :func:`atomic_write_text` or
:func:`atomic_write_bytes`:

* a regular file (or a new one) is written to a temporary file beside it and renamed over
  it, so a failed or interrupted write leaves the old content (or nothing) behind;
* a symbolic link is followed: its target is replaced, the link stays;
* a path naming the process's own stdout or stderr (``/dev/stdout`` onto a file) is written
  through that descriptor;
* anything that is not a regular file (a device such as ``/dev/null``, a FIFO) is written in
  place, never replaced;
* ``-`` is standard output (see :func:`stdout_stream`);
* a failed write (``/dev/full``: "No space left on device") raises :class:`InputError`;
* a pipe closed by its reader (``rrr-drake id -o - | head -1``) is not an error of ours: its
  :class:`BrokenPipeError` propagates, and the CLI ends quietly with status 141.
"""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import TextIO

import numpy as np

from rrr_drake.errors import InputError

#: The path that means standard output.
STDOUT = "-"

_stdout: ContextVar[TextIO | None] = ContextVar("rrr_drake_stdout", default=None)


def is_stdout(path: str | Path | None) -> bool:
    """True when ``path`` is ``-`` (standard output)."""
    return path is not None and str(path) == STDOUT


@contextlib.contextmanager
def stdout_stream(stream: TextIO) -> Iterator[None]:
    """Within the block, writes to ``-`` go to ``stream`` (the CLI passes the real stdout
    while it sends the summary lines to stderr)."""
    token = _stdout.set(stream)
    try:
        yield
    finally:
        _stdout.reset(token)


def _umask_mode() -> int:
    """The mode an ordinary ``open(..., "w")`` would give a new file (0666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def check_output_file(path: str | Path, flag: str) -> None:
    """Fail early (before any long computation) on an output file that cannot be written.

    ``-`` (standard output) and existing non-regular files (devices, FIFOs) pass; a symbolic
    link is judged by its target.

    Raises:
        InputError: the directory does not exist, or ``path`` is a directory.
    """
    if is_stdout(path):
        return
    path = Path(path)
    if path.exists() and not path.is_file() and not path.is_dir():  # a device, FIFO, pipe
        if not os.access(path, os.W_OK):
            raise InputError(f"{flag} {path}: is not writable")
        return
    path = Path(os.path.realpath(path)) if path.is_symlink() else path
    if path.is_dir():
        raise InputError(f"{flag} {path}: is a directory, expected a file")
    parent = _parent(path)
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"{flag} {path}: directory {parent} is not writable")


def check_output_dir(path: str | Path, flag: str) -> None:
    """Fail early on an output directory that exists as a file or whose parent is missing."""
    if is_stdout(path):
        raise InputError(f"{flag} -: standard output is a stream, expected a directory")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag} {path}: exists and is not a directory")
    parent = _parent(path)
    if not path.exists() and not parent.is_dir():
        raise InputError(f"{flag} {path}: parent directory {parent} does not exist")
    target = path if path.exists() else parent
    if not os.access(target, os.W_OK):
        raise InputError(f"{flag} {path}: directory {target} is not writable")


def _write_stdout(data: bytes) -> None:
    stream = _stdout.get() or sys.stdout
    try:
        stream.flush()
        buffer = getattr(stream, "buffer", None)
        if buffer is not None:
            # A reader that closes the pipe mid-write makes BufferedWriter.write return the
            # part written without raising: write the rest until done or the pipe says so.
            view = memoryview(data)
            while view:
                n = buffer.write(view)
                if not n:
                    raise InputError("standard output: cannot write: nothing was accepted")
                view = view[n:]
            buffer.flush()
        else:
            stream.write(data.decode("utf-8"))
            stream.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise InputError(f"standard output: cannot write: {exc.strerror or exc}") from None


def _own_stream(st: os.stat_result | None) -> int | None:
    """The standard stream (1 or 2) whose open file ``st`` describes, or None."""
    if st is None:
        return None
    for fd in (1, 2):
        try:
            own = os.fstat(fd)
        except OSError:
            continue
        if (own.st_dev, own.st_ino) == (st.st_dev, st.st_ino):
            return fd
    return None


def _write_fd(fd: int, data: bytes, shown: Path) -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise InputError(f"{shown}: cannot write: {exc.strerror}") from None


def _temporary_beside(shown: Path) -> tuple[Path, int, str]:
    """The file to replace (a link's target), and a new temporary file (fd, path) beside it."""
    target = Path(os.path.realpath(shown)) if shown.is_symlink() else shown
    parent = _parent(target)
    if not parent.is_dir():
        raise InputError(f"{shown}: directory {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"{shown}: cannot write: {exc.strerror}") from None
    return target, fd, tmp


def _write(path: str | Path, data: bytes) -> None:
    if is_stdout(path):
        _write_stdout(data)
        return
    shown = Path(path)
    try:
        st = os.stat(shown)  # follows links, also /dev/stdout -> /proc/self/fd/1 -> a pipe
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise InputError(f"{shown}: cannot write: {exc.strerror}") from None
    fd = _own_stream(st)
    if fd is not None:
        # /dev/stdout, /proc/self/fd/1, ... onto a file the shell opened for us: write through
        # that descriptor (a rename would leave the shell's file empty).
        _write_fd(fd, data, shown)
        return
    if st is not None and not stat.S_ISREG(st.st_mode):
        if stat.S_ISDIR(st.st_mode):
            raise InputError(f"{shown}: is a directory, expected a file")
        # A device, a FIFO or a pipe is not ours to replace: write into it.
        try:
            with open(shown, "wb") as f:
                f.write(data)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise InputError(f"{shown}: cannot write: {exc.strerror}") from None
        return
    # A regular file or a new one: replace the target of a symbolic link, keep the link.
    target, fd, tmp = _temporary_beside(shown)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())  # a full disk shows here, not after the rename
        # mkstemp creates 0600: keep the mode of the file replaced, else what open() gives.
        os.chmod(tmp, stat.S_IMODE(st.st_mode) if st is not None else _umask_mode())
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputError(f"{shown}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class StreamedFile:
    """A text file written row by row as a long run goes (see :func:`streamed_write`)."""

    def __init__(self, file: TextIO, shown: str, commit=None, discard=None) -> None:
        self.file = file
        self._shown = shown
        self._commit = commit
        self._discard = discard
        self.done = False

    def write(self, text: str) -> None:
        try:
            self.file.write(text)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise InputError(f"{self._shown}: cannot write: {exc.strerror or exc}") from None

    def finish(self, keep: bool = True) -> None:
        """Close; ``keep``: put the rows in place (else remove them where they were ours)."""
        if self.done:
            return
        self.done = True
        try:
            self.file.flush()
            if self._commit is None:
                return
            if keep:
                os.fsync(self.file.fileno())
        except BrokenPipeError:
            raise
        except OSError as exc:
            self._close_discard()
            raise InputError(f"{self._shown}: cannot write: {exc.strerror or exc}") from None
        if keep:
            self.file.close()
            self._commit()
        else:
            self._close_discard()

    def _close_discard(self) -> None:
        with contextlib.suppress(OSError):
            self.file.close()
        if self._discard is not None:
            self._discard()


@contextlib.contextmanager
def streamed_write(path: str | Path) -> Iterator[StreamedFile]:
    """Stream text to ``path`` with the rules of :func:`atomic_write_text`.

    A regular (or new) file is written to a temporary file beside the link's target and renamed
    onto it by ``finish(keep=True)``; ``finish(keep=False)``, or leaving the block without a
    finish, removes the temporary file and leaves the old file untouched. ``-``, the process's
    own standard streams, devices and FIFOs are written in place as the rows come.
    """
    if is_stdout(path):
        out = StreamedFile(_stdout.get() or sys.stdout, "standard output")
        try:
            yield out
        finally:
            out.finish()
        return
    shown = Path(path)
    try:
        st = os.stat(shown)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise InputError(f"{shown}: cannot write: {exc.strerror}") from None
    fd = _own_stream(st)
    if fd is not None or (st is not None and not stat.S_ISREG(st.st_mode)):
        if st is not None and stat.S_ISDIR(st.st_mode):
            raise InputError(f"{shown}: is a directory, expected a file")
        try:
            f = os.fdopen(os.dup(fd), "w") if fd is not None else open(shown, "w")  # noqa: SIM115
        except OSError as exc:
            raise InputError(f"{shown}: cannot write: {exc.strerror}") from None
        out = StreamedFile(f, str(shown))
        try:
            yield out
        finally:
            out.finish()
            with contextlib.suppress(OSError):
                f.close()
        return
    target, tmp_fd, tmp = _temporary_beside(shown)
    mode = stat.S_IMODE(st.st_mode) if st is not None else _umask_mode()

    def commit() -> None:
        try:
            os.chmod(tmp, mode)  # mkstemp creates 0600
            os.replace(tmp, target)
        except OSError as exc:
            Path(tmp).unlink(missing_ok=True)
            raise InputError(f"{shown}: cannot write: {exc.strerror or exc}") from None

    out = StreamedFile(
        os.fdopen(tmp_fd, "w", newline=""),
        str(shown),
        commit=commit,
        discard=lambda: Path(tmp).unlink(missing_ok=True),
    )
    try:
        yield out
    finally:
        if not out.done:
            out.finish(keep=False)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` safely; ``-`` is standard output.

    Raises:
        InputError: the directory does not exist, is not writable, or the write failed
            (e.g. no space left on the device); nothing is left half-written.
    """
    _write(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Binary twin of :func:`atomic_write_text`."""
    _write(path, bytes(data))


def csv_text(header: Sequence[str], columns: Sequence[np.ndarray], fmt: str = "%.12g") -> str:
    """CSV text from numeric columns (each (N,) or (N, k)); string columns allowed."""
    return ",".join(header) + "\n" + csv_rows(columns, fmt)


def csv_header(header: Sequence[str]) -> str:
    """The header line of :func:`csv_text`, for a file streamed in blocks."""
    return ",".join(header) + "\n"


def csv_rows(columns: Sequence[np.ndarray], fmt: str = "%.12g") -> str:
    """The data rows of :func:`csv_text` (no header): one block of a streamed file."""
    flat: list[list] = []
    cell: list[str] = []
    for c in columns:
        c = np.asarray(c)
        c = c[:, None] if c.ndim == 1 else c
        for j in range(c.shape[1]):
            values = c[:, j].tolist()
            is_text = c.dtype.kind in "US" or (
                c.dtype.kind == "O" and all(isinstance(v, str) for v in values)
            )
            flat.append(values)
            cell.append("%s" if is_text else fmt)
    if not flat:
        return ""
    row = ",".join(cell) + "\n"
    return "".join(row % values for values in zip(*flat))


def numbered(prefix: str, n: int) -> list[str]:
    """``prefix_1 .. prefix_n``."""
    return [f"{prefix}_{i}" for i in range(1, n + 1)]
