"""Safe writes: regular files replaced atomically, links followed, devices and FIFOs written
in place, failed writes reported, ``-`` as standard output."""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from cli_runner import run_cli

from rrr_drake.description.trajectory import preset
from rrr_drake.errors import InputError
from rrr_drake.io import atomic_write_bytes, atomic_write_text, check_output_file, streamed_write

#: Rows of ``id`` on its default trajectory (the paper's move).
N_ROWS = preset("paper").n_samples


def test_regular_file_is_replaced_and_keeps_its_mode(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("old\n")
    p.chmod(0o640)
    atomic_write_text(p, "new\n")
    assert p.read_text() == "new\n"
    assert stat.S_IMODE(p.stat().st_mode) == 0o640
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.csv"]  # no temporary left


def test_new_file_gets_the_umask_mode(tmp_path):
    p = tmp_path / "new.csv"
    atomic_write_bytes(p, b"x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask


def test_symlink_is_followed_and_kept(tmp_path):
    target = tmp_path / "real" / "data.csv"
    target.parent.mkdir()
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    atomic_write_text(link, "new\n")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new\n"
    assert sorted(x.name for x in target.parent.iterdir()) == ["data.csv"]


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "made.csv")
    atomic_write_text(link, "x\n")
    assert link.is_symlink() and (tmp_path / "made.csv").read_text() == "x\n"


def test_device_is_written_in_place():
    atomic_write_text("/dev/null", "discarded\n")
    assert Path("/dev/null").is_char_device()
    check_output_file("/dev/null", "--out")


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_full_device_reports_no_space():
    with pytest.raises(InputError, match="/dev/full: cannot write: No space left on device"):
        atomic_write_text("/dev/full", "x" * 10000)
    assert Path("/dev/full").is_char_device()


def test_fifo_is_written_in_place(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    atomic_write_text(fifo, "through the pipe\n")
    reader.join(timeout=10)
    assert got == ["through the pipe\n"]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_failed_replace_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "a.csv"
    p.write_text("old\n")

    def fail(*args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(InputError, match="a.csv: cannot write: No space left on device"):
        atomic_write_text(p, "new\n")
    assert p.read_text() == "old\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.csv"]


def test_missing_directory_and_directory_target(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        atomic_write_text(tmp_path / "no" / "a.csv", "x")
    with pytest.raises(InputError, match="is a directory"):
        atomic_write_text(tmp_path, "x")


def test_dash_is_standard_output(capsys):
    atomic_write_text("-", "t,x\n0,1\n")
    assert capsys.readouterr().out == "t,x\n0,1\n"


# ------------------------------------------------------------------------ the CLI


def test_cli_dash_writes_the_csv_to_stdout_and_the_summary_to_stderr(tmp_path):
    proc = run_cli("id", "-o", "-", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("t,theta_1,") and len(lines) == 1 + N_ROWS
    assert "peak single-motor |tau|" in proc.stderr
    assert f"wrote standard output ({N_ROWS} rows)" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_id_through_a_symlink(tmp_path):
    (tmp_path / "real.csv").write_text("old\n")
    (tmp_path / "link.csv").symlink_to("real.csv")
    proc = run_cli("id", "-o", "link.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "link.csv").is_symlink()
    assert (tmp_path / "real.csv").read_text().startswith("t,theta_1,")


def test_cli_only_one_output_on_stdout(tmp_path):
    proc = run_cli("simulate", "-o", "-", "--html", "-", cwd=tmp_path)
    assert proc.returncode == 2
    assert "only one output can go to standard output" in proc.stderr


def test_cli_sdf_names_the_file_it_wrote(tmp_path):
    proc = run_cli("sdf", "-o", "m.sdf", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "wrote m.sdf (SDFormat, 4 chains)"
    assert (tmp_path / "m.sdf").read_text().startswith("<?xml")


@pytest.mark.skipif(not Path("/dev/stdout").is_symlink(), reason="no /dev/stdout link")
def test_cli_dev_stdout_writes_into_the_pipe_and_keeps_the_link(tmp_path):
    """/dev/stdout -> /proc/self/fd/1 -> a pipe here: written in place, not replaced."""
    proc = run_cli("id", "-o", "/dev/stdout", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("t,theta_1,")
    assert f"wrote /dev/stdout ({N_ROWS} rows)" in proc.stdout
    assert Path("/dev/stdout").is_symlink()


@pytest.mark.skipif(not Path("/dev/stdout").is_symlink(), reason="no /dev/stdout link")
def test_cli_dev_stdout_onto_a_file_writes_through_the_shells_descriptor(tmp_path):
    """`> out.txt` then `-o /dev/stdout`: the link leads to out.txt; renaming a new file over
    it would leave the shell's descriptor on the old, empty inode."""
    out = tmp_path / "out.txt"
    with open(out, "w") as f:
        inode = os.fstat(f.fileno()).st_ino
        proc = subprocess.run(
            [sys.executable, "-m", "rrr_drake", "id", "-o", "/dev/stdout"],
            stdout=f,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
            timeout=120,
        )
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_ino == inode
    text = out.read_text()
    assert text.startswith("t,theta_1,") and f"wrote /dev/stdout ({N_ROWS} rows)" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def _stream_rows(path, rows, *, keep=True):
    with streamed_write(path) as out:
        for row in rows:
            out.write(row)
        if keep is not None:
            out.finish(keep=keep)


def test_streamed_rows_replace_a_file_only_when_kept(tmp_path):
    p = tmp_path / "run.csv"
    p.write_text("old\n")
    _stream_rows(p, ["a\n", "b\n"], keep=False)
    assert p.read_text() == "old\n"
    _stream_rows(p, ["a\n", "b\n"], keep=None)  # left without a finish: an interrupted run
    assert p.read_text() == "old\n"
    _stream_rows(p, ["a\n", "b\n"])
    assert p.read_text() == "a\nb\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["run.csv"]  # no temporary left


def test_streamed_rows_follow_a_symlink_and_write_devices_in_place(tmp_path):
    target = tmp_path / "real.csv"
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    _stream_rows(link, ["a\n"])
    assert link.is_symlink() and target.read_text() == "a\n"
    _stream_rows("/dev/null", ["a\n"])
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_streamed_rows_report_a_full_device():
    with pytest.raises(InputError, match="No space left on device"):
        _stream_rows("/dev/full", ["a\n" * 10000])
