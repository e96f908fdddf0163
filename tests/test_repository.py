"""The repository itself: lint and format clean, a README that is a front page, honest text."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: The README is a front page; the rest lives in docs/ by topic.
README_MAX_BYTES = 12 * 1024

#: Absolute paths that name a particular machine (home folders, scratch and work areas).
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:home|root|work|tmp|Users|mnt)/[\w.-]+")

#: Text that belongs to how the work was organised, not to the project.
PROCESS_NOTE = re.compile(r"\bissue\s+#?\d+|\bthe issue\b", re.IGNORECASE)


def _tracked_text_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    files = []
    for name in out:
        path = ROOT / name
        if path.suffix in {".png", ".jpg", ".parquet"} or not path.is_file():
            continue
        files.append(path)
    return files


def _ruff(*args: str) -> subprocess.CompletedProcess:
    if shutil.which("ruff") is None:
        pytest.skip("ruff is not installed")
    return subprocess.run(["ruff", *args], cwd=ROOT, capture_output=True, text=True)


def test_ruff_check_clean():
    proc = _ruff("check", ".")
    assert proc.returncode == 0, proc.stdout + proc.stderr


#: The Python trees; ruff would also reformat the code blocks of Markdown pages, which are
#: transcripts, not code to restyle.
PYTHON_TREES = ("rrr_drake", "tests", "benchmarks", "examples")


def test_ruff_format_clean():
    proc = _ruff("format", "--check", *PYTHON_TREES)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_readme_is_a_front_page():
    size = (ROOT / "README.md").stat().st_size
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes"


def test_markdown_links_resolve():
    link = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
    missing = []
    for md in [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in link.findall(md.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):  # a URL, not a file of ours
                continue
            if not (md.parent / target).exists():
                missing.append(f"{md.relative_to(ROOT)} -> {target}")
    assert not missing, missing


def test_no_machine_paths_or_process_notes():
    offenders = []
    for path in _tracked_text_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for pattern in (MACHINE_PATH, PROCESS_NOTE):
            for m in pattern.finditer(text):
                if path.name == "test_repository.py":
                    continue
                offenders.append(f"{path.relative_to(ROOT)}: {m.group(0)!r}")
    assert not offenders, offenders[:20]
