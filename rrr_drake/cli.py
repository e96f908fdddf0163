"""The ``rrr-drake`` command line: one sub-command per module in ``rrr_drake.commands``.

Every :class:`~rrr_drake.errors.RRRError` becomes one line on stderr and exit status 2;
a failed check (``verify``, infeasible allocation, ...) exits with 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from rrr_drake.errors import RRRError

#: Sub-commands in help order; each module has ``HELP``, ``add_arguments(p)`` and ``run(args)``.
COMMANDS = ("id", "sdf", "verify", "allocate", "figures", "simulate", "report", "bench")
COMMANDS += ("sweep", "workspace")


def _available():
    for name in COMMANDS:
        try:
            yield name, importlib.import_module(f"rrr_drake.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"rrr_drake.commands.{name}":
                raise


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too)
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
        p.set_defaults(_run=mod.run, _output_dirs=getattr(mod, "OUTPUT_DIRS", ()))
    return parser


#: Output-file options, checked before a command runs so a long run never ends on a bad path.
OUTPUT_FILE_OPTIONS = ("out", "json", "html")


def _check_outputs(args: argparse.Namespace) -> None:
    from rrr_drake.io import check_output_dir, check_output_file

    mod_dirs = getattr(args, "_output_dirs", ())
    for key in OUTPUT_FILE_OPTIONS:
        value = getattr(args, key, None)
        if value:
            flag = f"--{key}"
            if key in mod_dirs:
                check_output_dir(value, flag)
            else:
                check_output_file(value, flag)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _check_outputs(args)
        return int(args._run(args) or 0)
    except RRRError as exc:
        print(f"rrr-drake {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rrr-drake {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
