"""The verification suite: the paper's screw formulation held against the Drake reference.

Every case (``verify/cases/*.toml``, :mod:`~rrr_drake.verification.cases`) gives a mechanism and
a trajectory; :func:`run_case` compares the two formulations on every sample and adds the rows
measured from Drake's frame poses (:mod:`~rrr_drake.verification.case_checks`,
:mod:`~rrr_drake.verification.frame_checks`) and the model audit, the plant as built against the
mechanism file as written (:mod:`~rrr_drake.verification.audit`). Every row has a kind,
``independent``, ``residual`` or ``expectation`` (:data:`rrr_drake.checks.KINDS`), and the suite
counts them apart (:mod:`~rrr_drake.verification.text`).
Tolerances and their reasons: :mod:`~rrr_drake.verification.tolerances`.
"""

from rrr_drake.verification.case_checks import CaseResult, run_case
from rrr_drake.verification.cases import (
    DEFAULT_CASES_DIR,
    REPO_ROOT,
    Case,
    CaseError,
    case_files,
    case_from_dict,
    load_case,
)
from rrr_drake.verification.frame_checks import fd_rows, fd_weights, working_mode_row
from rrr_drake.verification.suite import (
    VerificationReport,
    environment,
    run_verification,
    sim_study_results,
)
from rrr_drake.verification.text import format_counts, format_summary, format_table
from rrr_drake.verification.tolerances import (
    AUDIT_TOL,
    B_TOL,
    DEFAULT_EXPECT_COND_MIN,
    FD_ACCELERATION_TOL,
    FD_STEP,
    FD_VELOCITY_TOL,
    FORCE_BALANCE_TOL,
    HAND_TAU_TOL,
    J_TOL,
    LOOP_ACCELERATION_TOL,
    LOOP_POSITION_TOL,
    LOOP_VELOCITY_TOL,
    QUICK_MAX_SAMPLES,
    REL_FLOOR,
    TAU_TOL,
    TOLERANCE_NOTES,
    TOLERANCES,
)

__all__ = [
    "AUDIT_TOL",
    "HAND_TAU_TOL",
    "B_TOL",
    "DEFAULT_CASES_DIR",
    "DEFAULT_EXPECT_COND_MIN",
    "FD_ACCELERATION_TOL",
    "FD_STEP",
    "FD_VELOCITY_TOL",
    "FORCE_BALANCE_TOL",
    "J_TOL",
    "LOOP_ACCELERATION_TOL",
    "LOOP_POSITION_TOL",
    "LOOP_VELOCITY_TOL",
    "QUICK_MAX_SAMPLES",
    "REL_FLOOR",
    "REPO_ROOT",
    "TAU_TOL",
    "TOLERANCES",
    "TOLERANCE_NOTES",
    "Case",
    "CaseError",
    "CaseResult",
    "VerificationReport",
    "case_files",
    "case_from_dict",
    "environment",
    "fd_rows",
    "fd_weights",
    "format_counts",
    "format_summary",
    "format_table",
    "load_case",
    "run_case",
    "run_verification",
    "sim_study_results",
    "working_mode_row",
]
