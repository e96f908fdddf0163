"""Mechanism description of a planar n-RRR parallel robot: typed, validated, immutable.

Conventions (SI units, angles in radians, stated once for the whole package):

* World frame W: the plane of motion is x-y, z out of the plane.
* Chain i: actuated revolute at the base point ``O_i`` (world), link i1 from ``O_i`` to the
  passive revolute ``B_i``, link i2 from ``B_i`` to the platform revolute ``C_i``.
* Platform frame P with origin O'; the pose is ``x = (x, y, phi)`` of P in W. ``attach`` is
  ``C_i`` in P.
* ``elbow = +1``: ``B_i`` lies left of the directed line ``O_i -> C_i``; ``-1``: right.
* A link's ``com`` is the distance of its centre of mass from its proximal joint along the
  link; its ``inertia`` is about its own centre of mass.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rrr_drake.drive import Drive, drive_from_dict
from rrr_drake.errors import MechanismError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESETS = ("4rrr", "3rrr", "4rrr-geared", "3rrr-geared")


def _number(value: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MechanismError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise MechanismError(f"{where}: expected a finite number, got {value!r}")
    if positive and v <= 0.0:
        raise MechanismError(f"{where}: must be positive, got {v:g}")
    if nonneg and v < 0.0:
        raise MechanismError(f"{where}: must be non-negative, got {v:g}")
    return v


def _vec2(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise MechanismError(f"{where}: expected an array of 2 numbers, got {value!r}")
    return (_number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]"))


@dataclass(frozen=True)
class Link:
    """A rigid link of a chain.

    Attributes:
        length: joint-to-joint length, m.
        mass: kg.
        inertia: moment of inertia about its centre of mass, kg m^2.
        com: distance of the centre of mass from the proximal joint along the link, m.
    """

    length: float
    mass: float
    inertia: float
    com: float

    def __post_init__(self) -> None:
        _number(self.length, "link.length", positive=True)
        _number(self.mass, "link.mass", positive=True)
        _number(self.inertia, "link.inertia", nonneg=True)
        _number(self.com, "link.com")

    @property
    def inertia_proximal(self) -> float:
        """Inertia about the proximal joint, kg m^2 (parallel-axis theorem)."""
        return self.inertia + self.mass * self.com**2


@dataclass(frozen=True)
class Chain:
    """One RRR chain: base point, platform attachment, working mode and links.

    ``torque_limit`` is the output (joint-side) limit, N m; ``drive`` the optional gearmotor
    (:class:`~rrr_drake.drive.Drive`, none: direct drive); ``motor_torque_limit`` the optional
    limit at the motor shaft, N m.
    """

    base: tuple[float, float]
    attach: tuple[float, float]
    elbow: int
    link1: Link
    link2: Link
    torque_limit: float | None = None
    drive: Drive | None = None
    motor_torque_limit: float | None = None

    def __post_init__(self) -> None:
        if self.elbow not in (1, -1):
            raise MechanismError(f"chain.elbow: expected +1 or -1, got {self.elbow!r}")
        if self.torque_limit is not None:
            _number(self.torque_limit, "chain.torque_limit", positive=True)
        if self.drive is not None and not isinstance(self.drive, Drive):
            raise MechanismError(f"chain.drive: expected a Drive, got {type(self.drive).__name__}")
        if self.motor_torque_limit is not None:
            _number(self.motor_torque_limit, "chain.motor_torque_limit", positive=True)


@dataclass(frozen=True)
class Platform:
    """The moving platform: mass (kg), inertia about its centre of mass (kg m^2), com in P (m)."""

    mass: float
    inertia: float
    com: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _number(self.mass, "platform.mass", positive=True)
        _number(self.inertia, "platform.inertia", nonneg=True)


@dataclass(frozen=True)
class Mechanism:
    """A planar n-RRR parallel mechanism (n >= 3).

    The array properties stack per-chain values in chain order, shapes ``(n,)`` or ``(n, 2)``.
    """

    chains: tuple[Chain, ...]
    platform: Platform
    gravity: tuple[float, float] = (0.0, 0.0)
    name: str = "n-RRR"
    source: str = field(default="<memory>", compare=False)

    def __post_init__(self) -> None:
        if len(self.chains) < 3:
            raise MechanismError(
                f"{self.source}: a planar parallel mechanism needs at least 3 chains, "
                f"got {len(self.chains)}"
            )

    @property
    def n(self) -> int:
        """Number of chains (= number of motors)."""
        return len(self.chains)

    @property
    def redundancy(self) -> int:
        """Degree of actuation redundancy, n - 3."""
        return self.n - 3

    @cached_property
    def base(self) -> np.ndarray:
        """O_i in W, (n, 2) m."""
        return np.array([c.base for c in self.chains], dtype=float)

    @cached_property
    def attach(self) -> np.ndarray:
        """C_i in P, (n, 2) m."""
        return np.array([c.attach for c in self.chains], dtype=float)

    @cached_property
    def elbow(self) -> np.ndarray:
        """Working mode of each chain, (n,) of +-1."""
        return np.array([c.elbow for c in self.chains], dtype=float)

    def _links(self, which: str, attr: str) -> np.ndarray:
        return np.array([getattr(getattr(c, which), attr) for c in self.chains], dtype=float)

    @cached_property
    def l1(self) -> np.ndarray:
        return self._links("link1", "length")

    @cached_property
    def l2(self) -> np.ndarray:
        return self._links("link2", "length")

    @cached_property
    def m1(self) -> np.ndarray:
        return self._links("link1", "mass")

    @cached_property
    def m2(self) -> np.ndarray:
        return self._links("link2", "mass")

    @cached_property
    def I1(self) -> np.ndarray:
        """Inertia of link i1 about its centre of mass, (n,)."""
        return self._links("link1", "inertia")

    @cached_property
    def I2(self) -> np.ndarray:
        return self._links("link2", "inertia")

    @cached_property
    def c1(self) -> np.ndarray:
        """Centre-of-mass distance of link i1 from O_i, (n,)."""
        return self._links("link1", "com")

    @cached_property
    def c2(self) -> np.ndarray:
        """Centre-of-mass distance of link i2 from B_i, (n,)."""
        return self._links("link2", "com")

    @cached_property
    def torque_limits(self) -> np.ndarray:
        """Per-motor torque limit, N m, inf where none is given, (n,)."""
        return np.array([np.inf if c.torque_limit is None else c.torque_limit for c in self.chains])

    @cached_property
    def gravity_vector(self) -> np.ndarray:
        return np.array(self.gravity, dtype=float)


# --------------------------------------------------------------------------- loading

_TOP_KEYS = {"name", "gravity", "platform", "chains"}
_PLATFORM_KEYS = {"mass", "inertia", "com"}
_CHAIN_KEYS = {"base", "attach", "elbow", "torque_limit", "link1", "link2"}
_CHAIN_KEYS |= {"drive", "motor_torque_limit"}  # optional gearmotor (rrr_drake.drive)
_LINK_KEYS = {"length", "mass", "inertia", "com"}


def _check_keys(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise MechanismError(
            f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})"
        )


def _require(table: Mapping[str, Any], key: str, where: str, kind: str) -> Any:
    if key not in table:
        raise MechanismError(f"{where}: missing key {key!r} (expected {kind})")
    return table[key]


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise MechanismError(f"{where}: expected a table, got {type(value).__name__}")
    return value


def _link(data: Any, where: str) -> Link:
    t = _table(data, where)
    _check_keys(t, _LINK_KEYS, where)
    length = _number(_require(t, "length", where, "a number, m"), f"{where}.length", positive=True)
    mass = _number(_require(t, "mass", where, "a number, kg"), f"{where}.mass", positive=True)
    inertia = _number(
        _require(t, "inertia", where, "a number, kg m^2"), f"{where}.inertia", nonneg=True
    )
    com = _number(_require(t, "com", where, "a number, m"), f"{where}.com")
    return Link(length=length, mass=mass, inertia=inertia, com=com)


def mechanism_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Mechanism:
    """Build a validated :class:`Mechanism` from a parsed TOML document.

    Raises:
        MechanismError: naming the source, the key and the expected type.
    """
    _check_keys(data, _TOP_KEYS, source)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise MechanismError(f"{source}: name: expected a string, got {type(name).__name__}")
    gravity = _vec2(data.get("gravity", [0.0, 0.0]), f"{source}: gravity")
    p = _table(_require(data, "platform", source, "a [platform] table"), f"{source}: platform")
    _check_keys(p, _PLATFORM_KEYS, f"{source}: platform")
    platform = Platform(
        mass=_number(
            _require(p, "mass", f"{source}: platform", "a number, kg"),
            f"{source}: platform.mass",
            positive=True,
        ),
        inertia=_number(
            _require(p, "inertia", f"{source}: platform", "a number, kg m^2"),
            f"{source}: platform.inertia",
            nonneg=True,
        ),
        com=_vec2(p.get("com", [0.0, 0.0]), f"{source}: platform.com"),
    )
    raw_chains = _require(data, "chains", source, "an array of [[chains]] tables")
    if not isinstance(raw_chains, list):
        raise MechanismError(f"{source}: chains: expected an array of tables")
    if len(raw_chains) < 3:
        raise MechanismError(
            f"{source}: chains: a planar parallel mechanism needs at least 3 chains, "
            f"got {len(raw_chains)}"
        )
    chains = []
    for i, raw in enumerate(raw_chains, start=1):
        where = f"{source}: chains[{i}]"
        c = _table(raw, where)
        _check_keys(c, _CHAIN_KEYS, where)
        elbow = _require(c, "elbow", where, "+1 or -1")
        if isinstance(elbow, bool) or elbow not in (1, -1):
            raise MechanismError(f"{where}.elbow: expected +1 or -1, got {elbow!r}")
        limit = c.get("torque_limit")
        if limit is not None:
            limit = _number(limit, f"{where}.torque_limit", positive=True)
        motor_limit = c.get("motor_torque_limit")
        if motor_limit is not None:
            motor_limit = _number(motor_limit, f"{where}.motor_torque_limit", positive=True)
        chains.append(
            Chain(
                base=_vec2(_require(c, "base", where, "[x, y], m"), f"{where}.base"),
                attach=_vec2(_require(c, "attach", where, "[x, y], m"), f"{where}.attach"),
                elbow=int(elbow),
                link1=_link(_require(c, "link1", where, "an inline table"), f"{where}.link1"),
                link2=_link(_require(c, "link2", where, "an inline table"), f"{where}.link2"),
                torque_limit=limit,
                drive=None if "drive" not in c else drive_from_dict(c["drive"], f"{where}.drive"),
                motor_torque_limit=motor_limit,
            )
        )
    return Mechanism(
        chains=tuple(chains), platform=platform, gravity=gravity, name=name, source=source
    )


def parse_mechanism_toml(text: str, *, source: str = "<string>") -> Mechanism:
    """Parse mechanism TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MechanismError(f"{source}: not valid TOML: {exc}") from None
    return mechanism_from_dict(data, source=source)


def preset_path(name: str) -> Path:
    """Path of a built-in preset TOML file."""
    return Path(str(resources.files("rrr_drake") / "presets" / f"{name}.toml"))


def load_mechanism(spec: str | Path) -> Mechanism:
    """Load a mechanism from a preset name (``4rrr``, ``3rrr``) or a TOML file path.

    Raises:
        MechanismError: unknown preset, unreadable file or invalid content.
    """
    spec = str(spec)
    if spec in PRESETS:
        path = preset_path(spec)
        return parse_mechanism_toml(path.read_text(), source=spec)
    path = Path(spec)
    if not path.exists():
        raise MechanismError(
            f"{spec}: no such mechanism file or preset (presets: {', '.join(PRESETS)})"
        )
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise MechanismError(f"{spec}: cannot read: {exc}") from None
    return parse_mechanism_toml(text, source=spec)


def mechanism_to_toml(mech: Mechanism) -> str:
    """Write a mechanism back as TOML in the contract format (round-trips with the loader)."""

    def f(v: float) -> str:
        return repr(float(v))

    # A JSON string literal is a valid TOML basic string (same escapes), whatever the quotes.
    lines = [f"name = {json.dumps(mech.name, ensure_ascii=False)}"]
    lines.append(f"gravity = [{f(mech.gravity[0])}, {f(mech.gravity[1])}]")
    p = mech.platform
    lines += [
        "",
        "[platform]",
        f"mass = {f(p.mass)}",
        f"inertia = {f(p.inertia)}",
        f"com = [{f(p.com[0])}, {f(p.com[1])}]",
    ]
    for c in mech.chains:
        lines += [
            "",
            "[[chains]]",
            f"base = [{f(c.base[0])}, {f(c.base[1])}]",
            f"attach = [{f(c.attach[0])}, {f(c.attach[1])}]",
            f"elbow = {c.elbow}",
        ]
        if c.torque_limit is not None:
            lines.append(f"torque_limit = {f(c.torque_limit)}")
        if c.motor_torque_limit is not None:
            lines.append(f"motor_torque_limit = {f(c.motor_torque_limit)}")
        if c.drive is not None:
            lines.append(f"drive = {c.drive.to_toml()}")
        for key, ln in (("link1", c.link1), ("link2", c.link2)):
            lines.append(
                f"{key} = {{ length = {f(ln.length)}, mass = {f(ln.mass)}, "
                f"inertia = {f(ln.inertia)}, com = {f(ln.com)} }}"
            )
    return "\n".join(lines) + "\n"
