"""Build step: the wheel carries a copy of the verification suite (``verify/``).

Everything else about the package is in pyproject.toml. ``verify/`` stays a top-level folder
of the repository; building the package copies its cases and mechanisms into
``rrr_drake/verify/`` so that ``rrr-drake verify`` and ``rrr-drake report`` find them after a
non-editable install (:func:`rrr_drake.verification.cases.suite_root`).
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

SUITE = Path(__file__).resolve().parent / "verify"
SUITE_FILES = ("cases/*.toml", "mechanisms/*.toml")


def suite_files() -> list[Path]:
    files = sorted(f for pattern in SUITE_FILES for f in SUITE.glob(pattern))
    if not files:
        raise SystemExit(f"{SUITE}: no verification cases to package")
    return files


class BuildPyWithSuite(build_py):
    """build_py, then the suite's TOML files into the built package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads verify/ in the clone
        for f in suite_files():
            dest = Path(self.build_lib, "rrr_drake", "verify", f.relative_to(SUITE))
            self.mkpath(str(dest.parent))
            self.copy_file(str(f), str(dest))


class SdistWithSuite(sdist):
    """sdist with the suite's files, so that a wheel built from it carries them too."""

    def add_defaults(self):
        super().add_defaults()
        self.filelist.extend(str(f.relative_to(SUITE.parent)) for f in suite_files())


setup(cmdclass={"build_py": BuildPyWithSuite, "sdist": SdistWithSuite})
