"""Sweep specs (TOML): parsing, validation, and the designs they describe.

A spec names one or more base mechanisms, the trajectories every design must move, and the
parameters that vary; see ``docs/sweeps.md`` for the format. Every error is a one-line
:class:`~rrr_drake.errors.SweepError` naming the spec and the key, raised before any work.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rrr_drake.description.mechanism import (
    PRESETS as MECHANISM_PRESETS,
)
from rrr_drake.description.mechanism import (
    Mechanism,
    load_mechanism,
    mechanism_from_dict,
    mechanism_to_toml,
    parse_mechanism_toml,
)
from rrr_drake.description.trajectory import PRESETS as TRAJECTORY_PRESETS
from rrr_drake.description.trajectory import Trajectory, load_trajectory
from rrr_drake.errors import MechanismError, RRRError, SweepError
from rrr_drake.studies.workspace import MAX_RESOLUTION

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The derived parameter paths: every base point O_i (platform point C_i) moved along its ray
#: from the origin of W (of P) to this radius, m.
DERIVED_PATHS = ("base_radius", "platform_radius")

_TOP_KEYS = {"base", "trajectories", "samples", "seed", "grid", "simulate", "parameters"}
_TOP_KEYS |= {"workspace", "simulation", "retime"}
_PARAMETER_KEYS = {"name", "path", "range", "values"}
_WORKSPACE_KEYS = {"half_width", "resolution", "phi", "cond_limit", "preload_min"}
_SIMULATION_KEYS = {"time_step"}
#: Column names the results already use; a parameter may not take one.
RESERVED_NAMES = {"design", "trajectory", "base", "chains", "status", "reason"}


@dataclass(frozen=True)
class Parameter:
    """One varied quantity: its column ``name``, its mechanism ``path``, a ``range`` [lo, hi]
    (Sobol) or a list of ``values``."""

    name: str
    path: str
    range: tuple[float, float] | None = None
    values: tuple[float, ...] | None = None


@dataclass(frozen=True)
class WorkspaceGrid:
    """The study's workspace grid (square, centred on the origin) and its limits.

    Attributes:
        half_width: m; resolution: points per axis; phi: platform angle, rad.
        cond_limit: a grid point is usable where cond(J) <= this.
        preload_min: mu_min of the preload capability, N m.
    """

    half_width: float = 0.15
    resolution: int = 21
    phi: float = 0.0
    cond_limit: float = 100.0
    preload_min: float = 0.2


@dataclass(frozen=True)
class Design:
    """One design: its index in the spec's order, parameter values, base and mechanism TOML.

    ``key`` is a stable hash of the mechanism description (the TOML text), 16 hex digits.
    """

    index: int
    base: str
    values: tuple[float, ...]
    toml: str
    key: str

    def mechanism(self) -> Mechanism:
        """The design's mechanism (parsed from its TOML)."""
        return parse_mechanism_toml(self.toml, source=f"design {self.key}")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec.

    Attributes:
        source: where it came from (for messages).
        bases: base mechanism names as given (presets or paths).
        base_dicts: each base's mechanism in dict form (the TOML tables).
        trajectories: trajectory names as given, and ``trajectory_data`` the loaded ones.
        parameters, samples, seed, grid, simulate, workspace, sim_time_step: as in the file.
    """

    source: str
    bases: tuple[str, ...]
    base_dicts: tuple[dict, ...]
    trajectories: tuple[str, ...]
    trajectory_data: tuple[Trajectory, ...]
    parameters: tuple[Parameter, ...]
    samples: int | None
    seed: int
    grid: bool
    simulate: bool
    workspace: WorkspaceGrid
    sim_time_step: float | None
    retime: bool = False

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def fingerprint(self) -> str:
        """A hash of everything the results depend on (spec, base mechanisms, trajectories, and
        the version of rrr_drake that computes them)."""
        import rrr_drake

        h = hashlib.sha256()
        h.update(f"rrr_drake {rrr_drake.__version__}\n".encode())
        h.update(json.dumps(self.canonical(), sort_keys=True).encode())
        for tr in self.trajectory_data:
            for a in (tr.t, tr.x, tr.xi, tr.xi_dot, tr.wrench):
                if a is not None:
                    h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return h.hexdigest()[:16]

    def canonical(self) -> dict:
        return {
            "bases": list(self.bases),
            "base_dicts": list(self.base_dicts),
            "trajectories": list(self.trajectories),
            "parameters": [p.__dict__ for p in self.parameters],
            "samples": self.samples,
            "seed": self.seed,
            "grid": self.grid,
            "simulate": self.simulate,
            "workspace": self.workspace.__dict__,
            "sim_time_step": self.sim_time_step,
        } | ({"retime": True} if self.retime else {})  # specs without it keep their hash


def _err(source: str, msg: str) -> SweepError:
    return SweepError(f"{source}: {msg}")


def _check_keys(table: Mapping, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise SweepError(
            f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})"
        )


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SweepError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _resolve(entry: str, presets, base_dir: Path) -> str:
    if entry in presets:
        return entry
    p = Path(entry)
    return str(p if p.is_absolute() else base_dir / p)


def mechanism_dict(mech: Mechanism) -> dict:
    """A mechanism as the dict of its TOML tables (round-trips with ``mechanism_from_dict``)."""
    return tomllib.loads(mechanism_to_toml(mech))


def _path_parts(path: str, base: dict, where: str) -> list[list]:
    """The concrete key lists a path names in ``base`` ('*' = every chain, k = chain k)."""
    if path in DERIVED_PATHS:
        return [[path]]
    parts = path.split(".")
    targets: list[list] = [[]]
    node_sets = [base]
    for part in parts:
        new_targets, new_nodes = [], []
        for tgt, node in zip(targets, node_sets):
            if isinstance(node, list):
                if part == "*":
                    idx = range(len(node))
                else:
                    try:
                        k = int(part)
                    except ValueError:
                        raise SweepError(
                            f"{where}: path {path!r}: {part!r} is not a chain number or '*'"
                        ) from None
                    if not 1 <= k <= len(node):
                        raise SweepError(
                            f"{where}: path {path!r}: chain {k} does not exist (1..{len(node)})"
                        )
                    idx = [k - 1]
                for i in idx:
                    new_targets.append(tgt + [i])
                    new_nodes.append(node[i])
            elif isinstance(node, Mapping) and part in node:
                new_targets.append(tgt + [part])
                new_nodes.append(node[part])
            else:
                raise SweepError(f"{where}: path {path!r} does not exist in the mechanism")
        targets, node_sets = new_targets, new_nodes
    for node in node_sets:
        if isinstance(node, bool) or not isinstance(node, float):
            raise SweepError(f"{where}: path {path!r} is not a number of the mechanism")
    return targets


def _radial(points: list, r: float, what: str) -> None:
    for p in points:
        norm = math.hypot(p[0], p[1])
        if norm == 0.0:
            raise MechanismError(f"{what}: a point at the origin has no radial direction")
        p[0], p[1] = p[0] * r / norm, p[1] * r / norm


def apply_values(base: dict, parameters, values) -> dict:
    """A copy of the mechanism dict ``base`` with every parameter set to its value."""
    data = copy.deepcopy(base)
    for par, v in zip(parameters, values):
        if par.path == "base_radius":
            _radial([c["base"] for c in data["chains"]], v, "base_radius")
        elif par.path == "platform_radius":
            _radial([c["attach"] for c in data["chains"]], v, "platform_radius")
        else:
            for keys in _path_parts(par.path, data, par.name):
                node = data
                for k in keys[:-1]:
                    node = node[k]
                node[keys[-1]] = float(v)
    return data


def _parameter(raw: Any, k: int, grid: bool, source: str) -> Parameter:
    where = f"{source}: parameters[{k}]"
    if not isinstance(raw, Mapping):
        raise SweepError(f"{where}: expected a table")
    _check_keys(raw, _PARAMETER_KEYS, where)
    name, path = raw.get("name"), raw.get("path")
    if not isinstance(name, str) or not name.isidentifier():
        raise SweepError(f"{where}: name: expected an identifier, got {name!r}")
    if name in RESERVED_NAMES:
        raise SweepError(f"{where}: name {name!r} is a results column")
    if not isinstance(path, str) or not path:
        raise SweepError(f"{where}: path: expected a string, got {path!r}")
    has_range, has_values = "range" in raw, "values" in raw
    if has_range == has_values:
        raise SweepError(f"{where} ({name}): give exactly one of range or values")
    if has_range:
        if grid:
            raise SweepError(f"{where} ({name}): grid = true needs values, not a range")
        r = raw["range"]
        if not isinstance(r, list) or len(r) != 2:
            raise SweepError(f"{where} ({name}): range: expected [lo, hi], got {r!r}")
        lo, hi = _num(r[0], f"{where}.range[0]"), _num(r[1], f"{where}.range[1]")
        if not lo < hi:
            raise SweepError(f"{where} ({name}): range [{lo:g}, {hi:g}] needs lo < hi")
        return Parameter(name, path, range=(lo, hi))
    vals = raw["values"]
    if not isinstance(vals, list) or not vals:
        raise SweepError(f"{where} ({name}): values: expected a non-empty array of numbers")
    return Parameter(
        name, path, values=tuple(_num(v, f"{where}.values[{i}]") for i, v in enumerate(vals))
    )


def _workspace(raw: Any, source: str) -> WorkspaceGrid:
    where = f"{source}: workspace"
    if not isinstance(raw, Mapping):
        raise SweepError(f"{where}: expected a table")
    _check_keys(raw, _WORKSPACE_KEYS, where)
    ws = WorkspaceGrid()
    kw = {k: _num(v, f"{where}.{k}") for k, v in raw.items()}
    if "resolution" in kw:
        r = raw["resolution"]
        if isinstance(r, bool) or not isinstance(r, int) or not 2 <= r <= MAX_RESOLUTION:
            raise SweepError(
                f"{where}.resolution: expected an integer from 2 to {MAX_RESOLUTION} (points "
                f"per axis), got {r!r}"
            )
        kw["resolution"] = int(r)
    ws = WorkspaceGrid(**{**ws.__dict__, **kw})
    if not ws.half_width > 0:
        raise SweepError(f"{where}.half_width: must be positive, got {ws.half_width:g}")
    if not ws.cond_limit > 1:
        raise SweepError(f"{where}.cond_limit: must exceed 1, got {ws.cond_limit:g}")
    if ws.preload_min < 0:
        raise SweepError(f"{where}.preload_min: must be >= 0, got {ws.preload_min:g}")
    return ws


def parse_spec(text: str, *, source: str = "<spec>", base_dir: str | Path = ".") -> SweepSpec:
    """Parse and validate a spec (TOML text); paths in it are relative to ``base_dir``.

    Raises:
        SweepError: malformed TOML, unknown or missing keys, bad values, a parameter path
            that does not exist, or a design that is not a valid mechanism.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _err(source, f"not valid TOML: {exc}") from None
    _check_keys(data, _TOP_KEYS, source)
    base_dir = Path(base_dir)
    raw_base = data.get("base")
    bases = [raw_base] if isinstance(raw_base, str) else raw_base
    if not isinstance(bases, list) or not bases or not all(isinstance(b, str) for b in bases):
        raise _err(
            source, f"base: expected a mechanism (preset or path) or a list, got {raw_base!r}"
        )
    raw_traj = data.get("trajectories")
    if (
        not isinstance(raw_traj, list)
        or not raw_traj
        or not all(isinstance(t, str) for t in raw_traj)
    ):
        raise _err(source, f"trajectories: expected a non-empty array of names, got {raw_traj!r}")
    if len(set(raw_traj)) != len(raw_traj):
        raise _err(source, "trajectories: listed twice")
    grid = data.get("grid", False)
    simulate = data.get("simulate", False)
    retime = data.get("retime", False)
    for key, v in (("grid", grid), ("simulate", simulate), ("retime", retime)):
        if not isinstance(v, bool):
            raise _err(source, f"{key}: expected true or false, got {v!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(source, f"seed: expected an integer >= 0, got {seed!r}")
    samples = data.get("samples")
    if grid and samples is not None:
        raise _err(source, "samples: not used with grid = true (the grid is every combination)")
    bad_samples = isinstance(samples, bool) or not isinstance(samples, int) or samples < 1
    if not grid and bad_samples:
        raise _err(source, f"samples: expected an integer >= 1, got {samples!r}")
    raw_pars = data.get("parameters", [])
    if not isinstance(raw_pars, list):
        raise _err(source, "parameters: expected an array of [[parameters]] tables")
    pars = tuple(_parameter(p, k, grid, source) for k, p in enumerate(raw_pars, start=1))
    names = [p.name for p in pars]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _err(source, f"parameters: name {dup[0]!r} used twice")
    ws = _workspace(data.get("workspace", {}), source)
    sim = data.get("simulation", {})
    if not isinstance(sim, Mapping):
        raise _err(source, "simulation: expected a table")
    _check_keys(sim, _SIMULATION_KEYS, f"{source}: simulation")
    time_step = None
    if "time_step" in sim:
        time_step = _num(sim["time_step"], f"{source}: simulation.time_step")
        if not time_step > 0:
            raise _err(source, f"simulation.time_step: must be positive, got {time_step:g}")
    try:
        mechs = [load_mechanism(_resolve(b, MECHANISM_PRESETS, base_dir)) for b in bases]
        trajs = [load_trajectory(_resolve(t, TRAJECTORY_PRESETS, base_dir)) for t in raw_traj]
    except RRRError as exc:
        raise _err(source, str(exc)) from None
    base_dicts = tuple(mechanism_dict(m) for m in mechs)
    for bd in base_dicts:
        for p in pars:
            _path_parts(p.path, bd, f"{source}: parameters ({p.name})")
    spec = SweepSpec(
        source=source,
        bases=tuple(bases),
        base_dicts=base_dicts,
        trajectories=tuple(raw_traj),
        trajectory_data=tuple(trajs),
        parameters=pars,
        samples=samples,
        seed=seed,
        grid=grid,
        simulate=simulate,
        workspace=ws,
        sim_time_step=time_step,
        retime=retime,
    )
    designs(spec)  # every design must be a valid mechanism, before any work
    return spec


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a spec file (relative paths in it are relative to its directory)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{path}: cannot read the spec: {exc}") from None
    return parse_spec(text, source=str(path), base_dir=path.parent)


def parameter_points(spec: SweepSpec) -> np.ndarray:
    """The parameter values of every design, (D, P), in the spec's order.

    Sobol (``grid = false``): ``samples`` scrambled Sobol points (scipy.stats.qmc, seeded);
    a range maps linearly, a values list takes ``values[floor(u k)]``. Grid: every
    combination of the values lists, the last parameter fastest.
    """
    pars = spec.parameters
    if not pars:
        return np.zeros((1 if spec.grid else spec.samples, 0))
    if spec.grid:
        return np.array(list(itertools.product(*(p.values for p in pars))), dtype=float)
    from scipy.stats import qmc

    sampler = qmc.Sobol(d=len(pars), scramble=True, rng=spec.seed)
    with warnings.catch_warnings():  # balance warning when samples is not a power of 2
        warnings.simplefilter("ignore", UserWarning)
        u = sampler.random(spec.samples)
    cols = []
    for j, p in enumerate(pars):
        if p.range is not None:
            lo, hi = p.range
            cols.append(lo + u[:, j] * (hi - lo))
        else:
            k = len(p.values)
            cols.append(np.asarray(p.values)[np.minimum((u[:, j] * k).astype(int), k - 1)])
    return np.stack(cols, axis=1)


def design_key(toml: str) -> str:
    """The stable design hash: sha256 of the mechanism TOML text, 16 hex digits."""
    return hashlib.sha256(toml.encode()).hexdigest()[:16]


def designs(spec: SweepSpec) -> list[Design]:
    """Every distinct design of the spec (bases x parameter points), in order.

    Raises:
        SweepError: a design that is not a valid mechanism (naming it and its values).
    """
    points = parameter_points(spec)
    out, seen = [], set()
    for base, bd in zip(spec.bases, spec.base_dicts):
        for row in points:
            values = tuple(float(v) for v in row)
            label = ", ".join(f"{p.name} = {v:g}" for p, v in zip(spec.parameters, values))
            try:
                mech = mechanism_from_dict(
                    apply_values(bd, spec.parameters, values), source=f"design ({label})"
                )
            except MechanismError as exc:
                raise _err(spec.source, f"base {base}: {exc}") from None
            toml = mechanism_to_toml(mech)
            key = design_key(toml)
            if key in seen:
                continue
            seen.add(key)
            out.append(Design(index=len(out), base=base, values=values, toml=toml, key=key))
    return out
