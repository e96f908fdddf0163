"""``rrr-drake workspace``: cond(J), sigma_min(J_x) and acceleration-capability maps."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
from pathlib import Path

import numpy as np

from rrr_drake.commands._common import add_mechanism, finite_float, wrote
from rrr_drake.errors import InputError
from rrr_drake.studies.capability_certificate import DIRECTIONS, LP_RTOL
from rrr_drake.studies.workspace import GRID_POINT_BYTES, MAX_RESOLUTION
from rrr_drake.text import counted

#: ``--out`` names a directory.
OUTPUT_DIRS = ("out",)

HELP = (
    "workspace maps over a grid of positions: cond(J), sigma_min(J_x) and the acceleration "
    "capability with and without preload (PNG, CSV, JSON)"
)

#: Fewest radial-LP directions: the certificate's upper side allows r (1 + c / K^2), c ~ 4.93,
#: so 360 directions resolve the radius to 4e-5.
MIN_DIRECTIONS = 360
#: Most radial-LP directions: one pose's LP takes about 13 kB and 0.4 ms per direction (measured
#: on 4rrr: 0.35 GB and 7 s a pose at 20,000), and past ~2,200 directions the bound c / K^2
#: is already below the LP's own accuracy LP_RTOL, so more buy nothing but memory and time.
MAX_DIRECTIONS = 20_000

CSV_HEADER = ("x", "y", "cond", "sigma_min_jx", "accel_capability", "accel_capability_preload")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_mechanism(p)
    p.add_argument(
        "--compare",
        metavar="M2",
        default=None,
        help="a second mechanism (preset or TOML) drawn on the same colour scale",
    )
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="output directory")
    p.add_argument("--phi", type=finite_float, default=0.0, help="platform angle, rad (0)")
    p.add_argument(
        "--half-width", type=finite_float, default=0.15, metavar="M",
        help="grid from -M to +M in x and y, m (default 0.15)",
    )  # fmt: skip
    p.add_argument("--resolution", type=int, default=61, help="grid points per axis (61)")
    p.add_argument(
        "--mu-min", type=finite_float, default=0.2, metavar="N_M",
        help="preload bound of the preload capability map, N m (default 0.2)",
    )  # fmt: skip
    p.add_argument(
        "--lp-check", type=int, default=5, metavar="K",
        help="certify the capability at K random grid points and the centre with radial LPs "
        "(default 5; 0: none)",
    )  # fmt: skip
    p.add_argument(
        "--lp-directions", type=int, default=DIRECTIONS, metavar="D",
        help=f"directions of each point's radial LP, {MIN_DIRECTIONS} to {MAX_DIRECTIONS} "
        f"(default {DIRECTIONS})",
    )  # fmt: skip
    p.add_argument(
        "--cond-limit", type=finite_float, default=1.0e4,
        help="no capability where cond(J) exceeds this (default 1e4)",
    )  # fmt: skip


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "mechanism"


def run(args: argparse.Namespace) -> int:
    from rrr_drake.description.mechanism import load_mechanism
    from rrr_drake.io import atomic_write_text, csv_text
    from rrr_drake.studies.capability import capability_map
    from rrr_drake.studies.capability_certificate import lp_check
    from rrr_drake.studies.capability_plots import write_workspace_figures

    if not args.half_width > 0:
        raise InputError(f"--half-width {args.half_width:g}: must be positive")
    if args.resolution < 2:
        raise InputError(f"--resolution {args.resolution}: need at least 2 points per axis")
    if args.resolution > MAX_RESOLUTION:
        raise InputError(
            f"--resolution {args.resolution}: at most {MAX_RESOLUTION} points per axis (a "
            f"{args.resolution} x {args.resolution} grid needs about "
            f"{args.resolution**2 * GRID_POINT_BYTES / 2**30:.1f} GB)"
        )
    if args.mu_min < 0:
        raise InputError(f"--mu-min {args.mu_min:g}: must be >= 0")
    if args.lp_check < 0:
        raise InputError(f"--lp-check {args.lp_check}: must be >= 0")
    if args.lp_directions < MIN_DIRECTIONS:
        raise InputError(f"--lp-directions {args.lp_directions}: must be >= {MIN_DIRECTIONS}")
    if args.lp_directions > MAX_DIRECTIONS:
        raise InputError(
            f"--lp-directions {args.lp_directions}: at most {MAX_DIRECTIONS} (one pose's LP "
            f"takes about 13 kB per direction; past ~2,200 the bound is below the LP's accuracy)"
        )
    if not args.cond_limit > 1:
        raise InputError(f"--cond-limit {args.cond_limit:g}: must exceed 1")
    mechs = [load_mechanism(args.mechanism)]
    if args.compare:
        mechs.append(load_mechanism(args.compare))
    names = [_slug(m.name) for m in mechs]
    if len(names) == 2 and names[0] == names[1]:
        names = [f"{names[0]}_1", f"{names[1]}_2"]
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create directory: {exc.strerror}") from None
    maps, summary, written = [], {}, []
    for mech, name in zip(mechs, names):
        m = capability_map(
            mech, half_width=args.half_width, resolution=args.resolution, phi=args.phi,
            mu_min=args.mu_min, cond_limit=args.cond_limit,
        )  # fmt: skip
        m = dataclasses.replace(m, mechanism=name)
        maps.append(m)
        X, Y = np.meshgrid(m.xs, m.ys)
        cols = [X, Y, m.cond, m.sigma_min_Jx, m.capability, m.capability_preload]
        csv_path = out / f"{name}_workspace.csv"
        atomic_write_text(csv_path, csv_text(CSV_HEADER, [c.ravel() for c in cols]))
        written.append(csv_path)
        summary[name] = _summary(m)
        if args.lp_check:
            summary[name]["lp_check"] = lp_check(
                mech, m, points=args.lp_check, directions=args.lp_directions
            )
    paths = write_workspace_figures(maps, out)
    clean = {k: {kk: _nan_to_none(v) for kk, v in s.items()} for k, s in summary.items()}
    atomic_write_text(out / "workspace.json", json.dumps(clean, indent=2) + "\n")
    written += [*paths, out / "workspace.json"]
    failed = False
    for mech, (name, s) in zip(mechs, summary.items()):
        preload = (
            f"with preload {s['capability_preload_centre']:.4g} m/s^2"
            + _binds_text(s["binds_preload_centre"])
            if mech.n > 3
            else f"with preload n/a: {mech.n} chains, no actuation redundancy, no preload"
        )
        limits = "output and motor torque limits" if s["motor_limited"] else "output torque limits"
        print(
            f"{name}: reachable {s['reachable_fraction']:.3f} of the grid, "
            f"min sigma_min(J_x) {s['min_sigma_min_jx']:.4g} (1, unit wrench rows), capability "
            f"({limits}) at the "
            f"centre {s['capability_centre']:.4g} m/s^2{_binds_text(s['binds_centre'])} "
            f"({preload})"
        )
        if "lp_check" in s:
            c = s["lp_check"]
            parts = [("", c["capability"])] + (
                [(" with preload", c["preload"])] if c["preload"] else []
            )
            for label, part in parts:
                verdict = "ok" if part["ok"] else "FAILED"
                print(
                    f"{name}: certificate{label} (radial LP, {c['directions']} directions, at "
                    f"{counted(c['points'], 'grid point')}): t_min / r - 1 in "
                    f"[{part['min_excess']:.2g}, {part['max_excess']:.2g}], allowed "
                    f"[{-LP_RTOL:.0e}, c / K^2 = {c['bound']:.2g}] (c = {c['c']:.4f}): {verdict}"
                )
                failed |= not part["ok"]
    for p in written:
        wrote(p, indent="")
    return 1 if failed else 0


def _binds_text(binds: str | None) -> str:
    return "" if binds is None else f", {binds} limits bind"


def _nan_to_none(v):
    return None if isinstance(v, float) and not np.isfinite(v) else v


def _summary(m) -> dict:
    def centre(a):
        j = int(np.argmin(np.abs(m.xs)))
        i = int(np.argmin(np.abs(m.ys)))
        return a[i, j].item()

    def stat(fn, a):
        return float(fn(a)) if np.any(np.isfinite(a)) else float("nan")

    return {
        "phi_rad": m.phi,
        "half_width_m": float(m.xs[-1]),
        "resolution": int(m.xs.size),
        "cond_limit": m.cond_limit,
        "mu_min_Nm": m.mu_min,
        "reachable_fraction": float(np.mean(np.isfinite(m.cond))),
        "min_sigma_min_jx": stat(np.nanmin, m.sigma_min_Jx),
        "capability_centre": centre(m.capability),
        "capability_preload_centre": centre(m.capability_preload),
        "capability_max": stat(np.nanmax, m.capability),
        "capability_preload_max": stat(np.nanmax, m.capability_preload),
        "motor_limited": m.motor_limited,
        "binds_centre": centre(m.binds) or None,
        "binds_preload_centre": centre(m.binds_preload) or None,
        "binds_fraction": _fractions(m.binds),
        "binds_preload_fraction": _fractions(m.binds_preload),
        "preload_reference_chains": [i + 1 for i in m.reference] if m.reference else None,
    }


def _fractions(binds) -> dict:
    """Fraction of the mapped grid points where each kind of limit binds."""
    from rrr_drake.studies.capability import BINDS

    mapped = binds != ""
    total = int(mapped.sum())
    return {b: (float((binds == b).sum() / total) if total else None) for b in BINDS}
