"""The compare-formulations report: one self-contained HTML page and a Markdown twin.

Sections, one module each: conventions and parameters (:mod:`.conventions`); formulation
agreement per verification case, independent checks, solver residuals and expectations
counted apart (:mod:`.agreement`); 3-RRR against 4-RRR (:mod:`.comparison`); allocation
strategies and the paper's figures (:mod:`.allocation`); workspace conditioning and capability maps
(:mod:`.workspace`); simulated runs (:mod:`.simulation`); environment (:mod:`.environment`).
:func:`build_report` (:mod:`.build`) runs them and writes the files.
"""

from rrr_drake.report.agreement import check_counts, describe_counts, section_agreement
from rrr_drake.report.build import ReportOutcome, build_report

__all__ = [
    "ReportOutcome",
    "build_report",
    "check_counts",
    "describe_counts",
    "section_agreement",
]
