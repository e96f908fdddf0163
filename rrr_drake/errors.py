"""Typed exceptions of rrr_drake, all under :class:`RRRError`.

Every message is one line that names what is wrong and where (file, key, chain, sample).
"""

from __future__ import annotations


class RRRError(Exception):
    """Base class of every error rrr_drake raises on purpose.

    ``param``: the message begins with this parameter's name (``time_step -1: ...``); the
    command line writes the option that sets it instead (``--time-step -1: ...``), so each
    error names what its caller typed. ``mentions``: other parameters the message names as
    words (a remedy: ``raise it with max_steps``); the command line writes their options too.
    """

    def __init__(self, *args, param: str | None = None, mentions: tuple[str, ...] = ()) -> None:
        super().__init__(*args)
        self.param = param
        self.mentions = tuple(mentions)

    def with_options(self, text: str, option_of: dict[str, str]) -> str:
        """``text`` with each of ``mentions`` that ``option_of`` maps written as its option."""
        import re

        for name in self.mentions:
            if name in option_of:
                text = re.sub(rf"(?<![\w-]){re.escape(name)}(?![\w-])", option_of[name], text)
        return text

    def for_option(self, option: str, typed: str | None = None) -> str:
        """The message with ``option`` (and the value as ``typed``) in place of the
        parameter's name (and value) at its start."""
        text = str(self)
        if self.param is None or not text.startswith(self.param):
            return text
        rest = text[len(self.param) :]
        if typed is not None and rest.startswith(" "):  # the value: the next word
            value, space, tail = rest[1:].partition(" ")
            colon = ":" if value.endswith(":") else ""
            rest = f" {typed}{colon}{space}{tail}"
        return option + rest


class MechanismError(RRRError):
    """A mechanism description is malformed or physically invalid."""


class TrajectoryError(RRRError):
    """A trajectory (preset parameters or CSV file) is malformed."""


class UnreachablePoseError(RRRError):
    """A chain cannot reach the requested platform pose."""


class SingularityError(RRRError):
    """A pose is at or near a singularity of the Jacobian."""


class ConvergenceError(RRRError):
    """An iterative solve (forward kinematics) did not converge."""


class AllocationError(RRRError):
    """Bad allocation settings (bounds, preload, method)."""


class InfeasibleRetimeError(AllocationError):
    """No motion along the path satisfies the limits (an infeasible result, not bad input)."""


class DrakeModelError(RRRError):
    """The SDF model cannot be generated or parsed, or a loop cannot be closed."""


class SimulationError(RRRError):
    """A simulation was stopped (singular or unreachable state)."""


class InputError(RRRError):
    """Bad command-line input not covered by a more specific error."""


class SweepError(RRRError):
    """A design-sweep spec or results directory is malformed or inconsistent."""
