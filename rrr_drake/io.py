"""Output helpers: atomic file writes (no half-written output) and CSV formatting."""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rrr_drake.errors import InputError


def _umask_mode() -> int:
    """The mode an ordinary ``open(..., "w")`` would give a new file (0666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_output_file(path: str | Path, flag: str) -> None:
    """Fail early (before any long computation) on an output file that cannot be written.

    Raises:
        InputError: the directory does not exist, or ``path`` is a directory.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(f"{flag} {path}: is a directory, expected a file")
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"{flag} {path}: directory {parent} is not writable")


def check_output_dir(path: str | Path, flag: str) -> None:
    """Fail early on an output directory that exists as a file or whose parent is missing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag} {path}: exists and is not a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not path.exists() and not parent.is_dir():
        raise InputError(f"{flag} {path}: parent directory {parent} does not exist")
    target = path if path.exists() else parent
    if not os.access(target, os.W_OK):
        raise InputError(f"{flag} {path}: directory {target} is not writable")


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    Raises:
        InputError: the target directory does not exist or is not writable.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{path}: directory {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.chmod(tmp, _umask_mode())  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Binary twin of :func:`atomic_write_text`."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{path}: directory {parent} does not exist")
    fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, _umask_mode())  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def csv_text(header: Sequence[str], columns: Sequence[np.ndarray], fmt: str = "%.12g") -> str:
    """CSV text from numeric columns (each (N,) or (N, k)); string columns allowed."""
    parts = []
    for c in columns:
        c = np.asarray(c)
        parts.append(c[:, None] if c.ndim == 1 else c)
    n = parts[0].shape[0]
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    for k in range(n):
        row = []
        for p in parts:
            for v in p[k]:
                row.append(v if isinstance(v, str) else fmt % v)
        buf.write(",".join(row) + "\n")
    return buf.getvalue()


def numbered(prefix: str, n: int) -> list[str]:
    """``prefix_1 .. prefix_n``."""
    return [f"{prefix}_{i}" for i in range(1, n + 1)]
