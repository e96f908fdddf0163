"""``rrr-drake sdf``: print or write the SDFormat model of a mechanism."""

from __future__ import annotations

import argparse
import sys

from rrr_drake.commands import _common
from rrr_drake.io import atomic_write_text
from rrr_drake.reference.drake_model import make_sdf

HELP = "SDFormat model of a mechanism with drake:ball_constraint loop closures"


def add_arguments(p: argparse.ArgumentParser) -> None:
    _common.add_mechanism(p)
    p.add_argument("--out", "-o", metavar="FILE.sdf", help="write to FILE instead of stdout")
    p.add_argument(
        "--check",
        action="store_true",
        help="also parse the model with Drake and report its size",
    )


def run(args: argparse.Namespace) -> int:
    mech = _common.mechanism(args)
    text = make_sdf(mech, spec=args.mechanism)
    if args.check:
        from rrr_drake.reference.drake_model import make_plant

        plant, _ = make_plant(mech, sdf_text=text)
        print(
            f"{mech.name}: parsed: {plant.num_velocities()} velocities, "
            f"{plant.num_actuators()} actuators, {plant.num_constraints()} constraints",
            file=sys.stderr,
        )
    if args.out:
        atomic_write_text(args.out, text)
        _common.wrote(args.out, f"SDFormat, {mech.n} chains", indent="")
    else:
        sys.stdout.write(text)
    return 0
