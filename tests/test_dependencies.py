"""pyproject.toml declares ranges that hold the versions the suite runs on."""

from __future__ import annotations

import sys
from importlib.metadata import version
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

packaging = pytest.importorskip("packaging.requirements")

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


@pytest.mark.parametrize("name", ["drake", "numpy", "scipy", "matplotlib", "tqdm", "toppra"])
def test_installed_version_is_in_the_declared_range(name):
    deps = tomllib.loads(PYPROJECT.read_text())["project"]["dependencies"]
    reqs = [packaging.Requirement(d) for d in deps]
    (req,) = [r for r in reqs if r.name == name]
    assert req.specifier.contains(version(name), prereleases=True), (name, str(req))
