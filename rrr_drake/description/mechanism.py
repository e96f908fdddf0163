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

from rrr_drake.description.drive import Drive, drive_from_dict
from rrr_drake.errors import MechanismError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PRESETS = ("4rrr", "3rrr", "4rrr-geared", "3rrr-geared")

#: Why a description whose chains all attach at one platform point is refused (the same words
#: wherever it is caught: every command loads its mechanism through this module).
SINGULAR_ATTACH_REASON = (
    "each chain pushes along a line through it, so no torque about it can be applied and the "
    "platform rotation is not controllable (J^T has rank 2 at every pose); attach the chains "
    "at distinct points"
)


def _pt(p) -> str:
    return f"({float(p[0]):g}, {float(p[1]):g}) m"


class _FieldError(MechanismError):
    """A field of a description is invalid; the loader adds where the field is."""

    def __init__(self, owner: str, key: str, reason: str) -> None:
        super().__init__(f"{owner}.{key}: {reason}")
        self.key = key
        self.reason = reason


def _number(
    value: Any, owner: str, key: str, *, positive: bool = False, nonneg: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _FieldError(owner, key, f"expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise _FieldError(owner, key, f"expected a finite number, got {value!r}")
    if positive and v <= 0.0:
        raise _FieldError(owner, key, f"must be positive, got {v:g}")
    if nonneg and v < 0.0:
        raise _FieldError(owner, key, f"must be non-negative, got {v:g}")
    return v


def _vec2(value: Any, owner: str, key: str) -> tuple[float, float]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _FieldError(owner, key, f"expected an array of 2 numbers, got {value!r}")
    return (_number(value[0], owner, f"{key}[0]"), _number(value[1], owner, f"{key}[1]"))


def _set(obj: Any, **values: Any) -> None:
    """Store validated (converted) values on a frozen dataclass."""
    for k, v in values.items():
        object.__setattr__(obj, k, v)


@dataclass(frozen=True)
class Link:
    """A rigid link of a chain (validated on construction; values stored as floats).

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
        _set(
            self,
            length=_number(self.length, "link", "length", positive=True),
            mass=_number(self.mass, "link", "mass", positive=True),
            inertia=_number(self.inertia, "link", "inertia", nonneg=True),
            com=_number(self.com, "link", "com"),
        )

    @property
    def inertia_proximal(self) -> float:
        """Inertia about the proximal joint, kg m^2 (parallel-axis theorem).

        The one place the package applies the parallel-axis theorem to a link; batched per
        chain as :attr:`Mechanism.I1_proximal` and :attr:`Mechanism.I2_proximal`.
        """
        return self.inertia + self.mass * self.com**2


@dataclass(frozen=True)
class Chain:
    """One RRR chain: base point, platform attachment, working mode and links.

    ``torque_limit`` is the output (joint-side) limit, N m; ``drive`` the optional gearmotor
    (:class:`~rrr_drake.description.drive.Drive`, none: direct drive); ``motor_torque_limit`` the
    optional limit at the motor shaft, N m.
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
        elbow = self.elbow
        if isinstance(elbow, bool) or elbow not in (1, -1):
            raise _FieldError("chain", "elbow", f"expected +1 or -1, got {elbow!r}")
        for key in ("link1", "link2"):
            if not isinstance(getattr(self, key), Link):
                raise _FieldError("chain", key, "expected a Link")
        if self.drive is not None and not isinstance(self.drive, Drive):
            got = type(self.drive).__name__
            raise _FieldError("chain", "drive", f"expected a Drive, got {got}")
        limit = self.torque_limit
        motor_limit = self.motor_torque_limit
        _set(
            self,
            base=_vec2(self.base, "chain", "base"),
            attach=_vec2(self.attach, "chain", "attach"),
            elbow=int(elbow),
            torque_limit=None
            if limit is None
            else _number(limit, "chain", "torque_limit", positive=True),
            motor_torque_limit=None
            if motor_limit is None
            else _number(motor_limit, "chain", "motor_torque_limit", positive=True),
        )


@dataclass(frozen=True)
class Platform:
    """The moving platform: mass (kg), inertia about its centre of mass (kg m^2), com in P (m)."""

    mass: float
    inertia: float
    com: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _set(
            self,
            mass=_number(self.mass, "platform", "mass", positive=True),
            inertia=_number(self.inertia, "platform", "inertia", nonneg=True),
            com=_vec2(self.com, "platform", "com"),
        )


#: Two points of a description closer than this (m) are one point: far below any
#: manufacturing meaning, and above the round-off of a coordinate typed in metres.
SAME_POINT = 1e-12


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
        where = self.source
        if not isinstance(self.name, str):
            raise MechanismError(
                f"{where}: name: expected a string, got {type(self.name).__name__}"
            )
        try:
            gravity = _vec2(self.gravity, "mechanism", "gravity")
        except _FieldError as exc:
            raise MechanismError(f"{where}: {exc.key}: {exc.reason}") from None
        _set(self, chains=tuple(self.chains), gravity=gravity)
        if len(self.chains) < 3:
            raise MechanismError(
                f"{where}: chains: a planar parallel mechanism needs at least 3 chains, "
                f"got {len(self.chains)}"
            )
        for i, c in enumerate(self.chains, start=1):
            if not isinstance(c, Chain):
                raise MechanismError(f"{where}: chains[{i}]: expected a Chain")
        if not isinstance(self.platform, Platform):
            raise MechanismError(f"{where}: platform: expected a Platform")
        base, attach = self.base, self.attach
        for i in range(self.n):
            for j in range(i + 1, self.n):
                if np.all(np.abs(base[i] - base[j]) <= SAME_POINT) and np.all(
                    np.abs(attach[i] - attach[j]) <= SAME_POINT
                ):
                    raise MechanismError(
                        f"{where}: chains[{i + 1}] and chains[{j + 1}] have the same base "
                        f"{_pt(base[i])} and attach {_pt(attach[i])}: one chain listed twice"
                    )
        if np.all(np.abs(attach - attach[0]) <= SAME_POINT):
            raise MechanismError(
                f"{where}: every chain attaches to the platform at the same point "
                f"{_pt(attach[0])} in P: {SINGULAR_ATTACH_REASON}"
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
    def I1_proximal(self) -> np.ndarray:
        """Inertia of link i1 about O_i (parallel axes, :attr:`Link.inertia_proximal`), (n,)."""
        return self._links("link1", "inertia_proximal")

    @cached_property
    def I2_proximal(self) -> np.ndarray:
        """Inertia of link i2 about B_i (parallel axes, :attr:`Link.inertia_proximal`), (n,)."""
        return self._links("link2", "inertia_proximal")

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
_CHAIN_KEYS |= {"drive", "motor_torque_limit"}  # optional gearmotor (rrr_drake.description.drive)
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


def _build(cls: type, where: str, **fields: Any) -> Any:
    """``cls(**fields)``, with a field error reported at ``where`` (the dataclass validates)."""
    try:
        return cls(**fields)
    except _FieldError as exc:
        raise MechanismError(f"{where}.{exc.key}: {exc.reason}") from None


def _link(data: Any, where: str) -> Link:
    t = _table(data, where)
    _check_keys(t, _LINK_KEYS, where)
    return _build(
        Link,
        where,
        length=_require(t, "length", where, "a number, m"),
        mass=_require(t, "mass", where, "a number, kg"),
        inertia=_require(t, "inertia", where, "a number, kg m^2"),
        com=_require(t, "com", where, "a number, m"),
    )


def mechanism_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Mechanism:
    """Build a validated :class:`Mechanism` from a parsed TOML document.

    This function checks the document's structure (tables, known and required keys); the
    values are validated by the dataclasses themselves, and reported here by their key.

    Raises:
        MechanismError: naming the source, the key and the expected type.
    """
    _check_keys(data, _TOP_KEYS, source)
    p = _table(_require(data, "platform", source, "a [platform] table"), f"{source}: platform")
    _check_keys(p, _PLATFORM_KEYS, f"{source}: platform")
    platform = _build(
        Platform,
        f"{source}: platform",
        mass=_require(p, "mass", f"{source}: platform", "a number, kg"),
        inertia=_require(p, "inertia", f"{source}: platform", "a number, kg m^2"),
        com=p.get("com", (0.0, 0.0)),
    )
    raw_chains = _require(data, "chains", source, "an array of [[chains]] tables")
    if not isinstance(raw_chains, list):
        raise MechanismError(f"{source}: chains: expected an array of tables")
    chains = []
    for i, raw in enumerate(raw_chains, start=1):
        where = f"{source}: chains[{i}]"
        c = _table(raw, where)
        _check_keys(c, _CHAIN_KEYS, where)
        chains.append(
            _build(
                Chain,
                where,
                base=_require(c, "base", where, "[x, y], m"),
                attach=_require(c, "attach", where, "[x, y], m"),
                elbow=_require(c, "elbow", where, "+1 or -1"),
                link1=_link(_require(c, "link1", where, "an inline table"), f"{where}.link1"),
                link2=_link(_require(c, "link2", where, "an inline table"), f"{where}.link2"),
                torque_limit=c.get("torque_limit"),
                drive=None if "drive" not in c else drive_from_dict(c["drive"], f"{where}.drive"),
                motor_torque_limit=c.get("motor_torque_limit"),
            )
        )
    return Mechanism(
        chains=tuple(chains),
        platform=platform,
        gravity=data.get("gravity", (0.0, 0.0)),
        name=data.get("name", Path(source).stem),
        source=source,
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
