"""The ``rrr-drake`` command line: one sub-command per module in ``rrr_drake.commands``.

Every :class:`~rrr_drake.errors.RRRError` becomes one line on stderr and exit status 2;
a failed check (``verify``, infeasible allocation, ...) exits with 1. An output option given
as ``-`` sends that output to stdout and every summary line to stderr. A standard output whose
reader has gone (``rrr-drake id -o - | head -1``) ends the command quietly with status 141,
128 + SIGPIPE, what ``cat`` or ``seq`` give in the same pipe.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import importlib
import os
import re
import sys

from rrr_drake.errors import RRRError

#: Sub-commands in help order; each module has ``HELP``, ``add_arguments(p)`` and ``run(args)``.
COMMANDS = (
    "id",
    "sdf",
    "trajectory",
    "verify",
    "allocate",
    "figures",
    "simulate",
    "report",
    "bench",
    "workspace",
    "sweep",
    "retime",
)


def _available():
    for name in COMMANDS:
        try:
            yield name, importlib.import_module(f"rrr_drake.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"rrr_drake.commands.{name}":
                raise


#: What argparse must read as a (negative) number, not as an option: a minus sign followed
#: by a digit or a decimal point (-1, -1e-4, -.5, -0.002,0,0.01) or inf/nan, so that a
#: command can reject the value with the real reason instead of "expected one argument".
NEGATIVE_NUMBER = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER  # no option of ours looks like one

    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too)
        if message.startswith("the following arguments are required: command"):
            names = ", ".join(name for name, _ in _available())
            message = f"give a command: {names} (`{self.prog} COMMAND --help` for its options)"
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rrr-drake",
        description="Dynamics of redundantly actuated planar n-RRR robots, verified with Drake.",
    )
    from rrr_drake import __version__

    parser.add_argument("--version", action="version", version=f"rrr-drake {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, mod in _available():
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(
            _run=mod.run,
            _output_dirs=getattr(mod, "OUTPUT_DIRS", ()),
            _options_of=_aliases(p, getattr(mod, "OPTION_OF_PARAMETER", {})),
        )
    return parser


#: Output-file options, checked before a command runs so a long run never ends on a bad path.
OUTPUT_FILE_OPTIONS = ("out", "json", "html")


def _check_outputs(args: argparse.Namespace) -> bool:
    """Check the output options; True when one of them is ``-`` (standard output)."""
    from rrr_drake.errors import InputError
    from rrr_drake.io import check_output_dir, check_output_file, is_stdout

    mod_dirs = getattr(args, "_output_dirs", ())
    to_stdout = []
    for key in OUTPUT_FILE_OPTIONS:
        value = getattr(args, key, None)
        if value:
            flag = f"--{key}"
            if key in mod_dirs:
                check_output_dir(value, flag)
            else:
                check_output_file(value, flag)
            if is_stdout(value):
                to_stdout.append(flag)
    if len(to_stdout) > 1:
        raise InputError(f"{' and '.join(to_stdout)}: only one output can go to standard output")
    return bool(to_stdout)


#: Exit status when standard output's reader closed the pipe: 128 + SIGPIPE, as a process the
#: signal ends reports it in the shell.
EXIT_BROKEN_PIPE = 141


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so the interpreter's final flush of what is still
    buffered for a closed pipe raises nothing (the recipe of Python's ``signal`` docs)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


#: How alike a mistyped option and a real one must be to be offered (difflib's ratio): a typo
#: or a dropped hyphen scores 0.9 and more (--mechanizm, --timestep), unrelated words of the
#: same length 0.6 (--duration against --allocation).
NEAR_OPTION = 0.7


def _parse(argv: list[str] | None) -> argparse.Namespace:
    """Parse; an unrecognized argument is named with its sub-command and the nearest option."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[
            args.command
        ]
        options = [o for a in sub._actions for o in a.option_strings]
        bad = next((e for e in extra if e.startswith("-")), extra[0])
        near = difflib.get_close_matches(bad.split("=", 1)[0], options, n=1, cutoff=NEAR_OPTION)
        hint = (
            f" (did you mean {near[0]}?)" if near else f" (`{sub.prog} --help` lists its options)"
        )
        what = "argument" if len(extra) == 1 else "arguments"
        sub.error(f"unrecognized {what}: {' '.join(extra)}{hint}")
    return args


def _aliases(p: argparse.ArgumentParser, option_of: dict[str, str]) -> dict[str, tuple]:
    """parameter -> every spelling of the option that sets it (``--time-step``, ``-H``)."""
    spellings = {o: tuple(a.option_strings) for a in p._actions for o in a.option_strings}
    return {param: spellings.get(opt, (opt,)) for param, opt in option_of.items()}


def _message(exc: RRRError, args: argparse.Namespace, argv: list[str]) -> str:
    """The error's line, naming the option as the user typed it (and its value) where the
    library named the parameter it sets."""
    options_of = getattr(args, "_options_of", {})
    mentioned = {name: max(spell, key=len) for name, spell in options_of.items()}  # --long
    spellings = options_of.get(exc.param)
    if spellings is None:
        return exc.with_options(str(exc), mentioned)
    option, typed = spellings[0], None
    for k, a in enumerate(argv):
        for o in spellings:
            if a == o and k + 1 < len(argv):
                option, typed = o, argv[k + 1]
            elif a.startswith(o + "=") and o.startswith("--"):
                option, typed = o, a.split("=", 1)[1]
    return exc.with_options(exc.for_option(option, typed), mentioned)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parse(argv)
    try:
        if not _check_outputs(args):
            status = int(args._run(args) or 0)
        else:
            # "-o -": the output goes to stdout, so every summary line goes to stderr.
            from rrr_drake.io import stdout_stream

            with stdout_stream(sys.stdout), contextlib.redirect_stdout(sys.stderr):
                status = int(args._run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except RRRError as exc:
        print(f"rrr-drake {args.command}: error: {_message(exc, args, argv)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rrr-drake {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
