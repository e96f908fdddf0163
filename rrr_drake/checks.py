"""Check results shared by the verification suite, the simulation studies and the report."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

KINDS = ("independent", "residual", "expectation")
"""``independent``: two computations that share no solve, no formula and no data beyond the
inputs. ``residual``: the residual of a solve that produced one of its sides (it can only fail
through ill-conditioning or a solver bug). ``expectation``: one computed figure against a
stated target or threshold (a conditioning bound, a study's verdict, a tracking target)."""

TOL_ON = ("rel", "abs")


@dataclass(frozen=True)
class CheckResult:
    """One check of one case.

    Attributes:
        case: case name (e.g. ``4rrr-paper``).
        check: check name (e.g. ``J``, ``b``, ``tau``, ``loop-pos``, ``force-balance``).
        max_abs: largest absolute error over the samples, in ``unit``.
        max_rel: largest relative error (error / a stated scale), over the samples; always
            dimensionless, NaN for a row that has no relative error (it bounds ``max_abs``).
        tol: the tolerance the check is held to, on the value ``tol_on`` names.
        passed: whether it passed.
        note: what is compared and why the tolerance is what it is; may carry a finding
            (for example a near-singular pose) that is reported, not hidden.
        kind: ``independent``, ``residual`` or ``expectation`` (see :data:`KINDS`).
        unit: unit of ``max_abs`` (``""`` for a dimensionless quantity); ``max_rel`` is always
            dimensionless.
        tol_on: which value ``tol`` bounds: ``rel`` (``max_rel``) or ``abs`` (``max_abs``, in
            ``unit``).
    """

    case: str
    check: str
    max_abs: float
    max_rel: float
    tol: float
    passed: bool
    note: str = ""
    kind: str = "independent"
    unit: str = ""
    tol_on: str = "rel"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"check {self.case}/{self.check}: kind {self.kind!r} not in {KINDS}")
        if self.tol_on not in TOL_ON:
            raise ValueError(
                f"check {self.case}/{self.check}: tol_on {self.tol_on!r} not in {TOL_ON}"
            )

    @property
    def bounded(self) -> float:
        """The value ``tol`` bounds: ``max_rel`` or ``max_abs`` (see ``tol_on``)."""
        return self.max_rel if self.tol_on == "rel" else self.max_abs

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("max_abs", "max_rel", "tol"):
            d[k] = float(d[k]) if np.isfinite(d[k]) else str(d[k])
        return d

    @staticmethod
    def from_dict(d: dict) -> CheckResult:
        return CheckResult(
            case=d["case"],
            check=d["check"],
            max_abs=float(d["max_abs"]),
            max_rel=float(d["max_rel"]),
            tol=float(d["tol"]),
            passed=bool(d["passed"]),
            note=d.get("note", ""),
            kind=d.get("kind", "independent"),
            unit=d.get("unit", ""),
            tol_on=d.get("tol_on", "rel"),
        )


def compare(
    case: str,
    check: str,
    a: np.ndarray,
    b: np.ndarray,
    *,
    tol: float,
    scale: float | None = None,
    note: str = "",
    kind: str = "independent",
    unit: str = "",
) -> CheckResult:
    """Compare two arrays sample by sample (first axis = samples).

    The relative error of a sample is ``|a - b|_max / scale_k`` with ``scale_k`` the largest
    magnitude of ``b`` in that sample (floored at ``scale`` if given, so that a sample where the
    reference is zero does not divide by zero).
    """
    a = np.asarray(a, dtype=float).reshape(len(a), -1)
    b = np.asarray(b, dtype=float).reshape(len(b), -1)
    err = np.abs(a - b).max(axis=1)
    ref = np.abs(b).max(axis=1)
    if scale is not None:
        ref = np.maximum(ref, scale)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(ref > 0, err / ref, np.where(err > 0, np.inf, 0.0))
    max_rel = float(rel.max())
    passed = bool(max_rel <= tol)
    return CheckResult(case, check, float(err.max()), max_rel, tol, passed, note, kind, unit)


def scaled_error(
    case: str,
    check: str,
    err: np.ndarray,
    *,
    scale: float,
    tol: float,
    note: str = "",
    kind: str = "independent",
    unit: str = "",
) -> CheckResult:
    """A row from errors (ideally 0) against one scale: max_abs = max err, max_rel = / scale.

    Args:
        err: non-negative errors, any shape (for example per sample), in ``unit``.
        scale: the magnitude the errors are relative to (the case's peak of the quantity), in
            ``unit``; a zero scale makes any non-zero error infinitely large.
    """
    max_abs = float(np.max(err))
    max_rel = max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else np.inf)
    passed = bool(max_rel <= tol)
    return CheckResult(case, check, max_abs, float(max_rel), tol, passed, note, kind, unit)
