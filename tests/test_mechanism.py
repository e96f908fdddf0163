"""Mechanism files: presets, TOML round trip, validation of every bad input."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from rrr_drake.description.mechanism import (
    PRESETS,
    Chain,
    Link,
    Mechanism,
    Platform,
    load_mechanism,
    mechanism_to_toml,
    parse_mechanism_toml,
    preset_path,
)
from rrr_drake.errors import MechanismError, RRRError

#: The presets store base/attach points as 17-digit decimals of r (cos a, sin a); reading them
#: back, the radius agrees with the nominal value to a few ulps of 0.25 m (m) ...
PRESET_GEOMETRY_TOL = 1e-15
#: ... and atan2 of the point with the nominal angle to a few ulps of ~4 rad (rad).
PRESET_ANGLE_TOL = 1e-14

#: A valid 3-chain file; each bad-input case below edits one line of it.
GOOD = """\
name = "tri"
gravity = [0.0, -9.81]

[platform]
mass = 0.8
inertia = 1.0e-3
com = [0.01, -0.02]

[[chains]]
base = [0.0, 0.25]
attach = [0.0, 0.05]
elbow = 1
torque_limit = 40.0
link1 = { length = 0.2, mass = 0.5, inertia = 1.7e-3, com = 0.1 }
link2 = { length = 0.2, mass = 0.4, inertia = 1.3e-3, com = 0.1 }

[[chains]]
base = [-0.2, -0.15]
attach = [-0.04, -0.03]
elbow = -1
link1 = { length = 0.18, mass = 0.45, inertia = 1.5e-3, com = 0.07 }
link2 = { length = 0.23, mass = 0.35, inertia = 1.1e-3, com = 0.15 }

[[chains]]
base = [0.22, -0.1]
attach = [0.045, -0.02]
elbow = 1
link1 = { length = 0.21, mass = 0.5, inertia = 1.7e-3, com = 0.1 }
link2 = { length = 0.19, mass = 0.4, inertia = 1.3e-3, com = 0.09 }
"""


def _edit(old: str, new: str, *, count: int = 1) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new, count)


def _drop_chains(keep: int) -> str:
    head, *chains = GOOD.split("[[chains]]")
    return head + "".join("[[chains]]" + c for c in chains[:keep])


def _raises(text: str, *words: str) -> str:
    """Parse ``text``; assert a one-line MechanismError that names every word."""
    with pytest.raises(RRRError) as info:
        parse_mechanism_toml(text, source="bad.toml")
    assert isinstance(info.value, MechanismError)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("bad.toml")
    for w in words:
        assert w in msg, (w, msg)
    return msg


def test_good_file_parses_to_the_stated_values():
    mech = parse_mechanism_toml(GOOD, source="good.toml")
    assert mech.n == 3 and mech.redundancy == 0
    assert mech.name == "tri"
    assert mech.gravity == (0.0, -9.81)
    assert mech.platform == Platform(mass=0.8, inertia=1.0e-3, com=(0.01, -0.02))
    assert mech.chains[1].elbow == -1
    assert mech.chains[1].link2 == Link(length=0.23, mass=0.35, inertia=1.1e-3, com=0.15)
    assert mech.chains[0].torque_limit == 40.0 and mech.chains[1].torque_limit is None
    assert list(mech.torque_limits) == [40.0, math.inf, math.inf]
    assert list(mech.l1) == [0.2, 0.18, 0.21]
    assert mech.base.shape == (3, 2) and mech.attach.shape == (3, 2)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load(name):
    mech = load_mechanism(name)
    assert mech.n == int(name[0])  # 4rrr, 4rrr-geared: 4 chains
    assert mech.name == name
    # The file on disk is the same preset.
    assert load_mechanism(preset_path(name)) == mech


def test_presets_are_identical_chain_by_chain():
    m4, m3 = load_mechanism("4rrr"), load_mechanism("3rrr")
    assert m4.platform == m3.platform
    assert m4.gravity == m3.gravity
    ref = m4.chains[0]
    for mech, angles in ((m4, (45, 135, 225, 315)), (m3, (90, 210, 330))):
        for chain, deg in zip(mech.chains, angles, strict=True):
            assert chain.link1 == ref.link1
            assert chain.link2 == ref.link2
            assert chain.elbow == ref.elbow
            assert chain.torque_limit == ref.torque_limit
            a = math.radians(deg)
            for p, r in ((chain.base, 0.25), (chain.attach, 0.05)):
                assert math.hypot(*p) == pytest.approx(r, abs=PRESET_GEOMETRY_TOL)
                da = math.remainder(math.atan2(p[1], p[0]) - a, 2 * math.pi)
                assert abs(da) <= PRESET_ANGLE_TOL


@pytest.mark.parametrize("name", PRESETS)
def test_round_trip_presets(name):
    mech = load_mechanism(name)
    assert parse_mechanism_toml(mechanism_to_toml(mech)) == mech


def test_round_trip_asymmetric_and_awkward_name():
    mech = parse_mechanism_toml(GOOD)
    # A name with both quote characters and a backslash must survive the round trip.
    odd = replace(mech, name="O'Brien's \"odd\" 3-RRR \\ v2")
    for m in (mech, odd):
        back = parse_mechanism_toml(mechanism_to_toml(m))
        assert back == m
        assert back.chains[1].torque_limit is None


def test_dataclasses_build_the_same_mechanism():
    mech = parse_mechanism_toml(GOOD)
    built = Mechanism(
        chains=tuple(
            Chain(
                base=c.base,
                attach=c.attach,
                elbow=c.elbow,
                link1=Link(**vars(c.link1)),
                link2=Link(**vars(c.link2)),
                torque_limit=c.torque_limit,
            )
            for c in mech.chains
        ),
        platform=Platform(mass=0.8, inertia=1.0e-3, com=(0.01, -0.02)),
        gravity=(0.0, -9.81),
        name="tri",
    )
    assert built == mech


# ----------------------------------------------------------------------------- bad input

MISSING = [
    ("[platform]\nmass = 0.8\n", "[platform]\n", "'mass'", "number"),
    ("inertia = 1.0e-3\ncom", "com", "'inertia'", "number"),
    ("base = [0.0, 0.25]\n", "", "'base'", "[x, y]"),
    ("attach = [0.0, 0.05]\n", "", "'attach'", "[x, y]"),
    ("elbow = 1\ntorque_limit", "torque_limit", "'elbow'", "+1 or -1"),
    (
        "link1 = { length = 0.2, mass = 0.5, inertia = 1.7e-3, com = 0.1 }\n",
        "",
        "'link1'",
        "table",
    ),
    ("{ length = 0.2, mass = 0.4,", "{ mass = 0.4,", "'length'", "number"),
    ("mass = 0.5, inertia = 1.7e-3, com = 0.1 }", "mass = 0.5, com = 0.1 }", "'inertia'", "num"),
    ("inertia = 1.7e-3, com = 0.1 }", "inertia = 1.7e-3 }", "'com'", "number"),
]


@pytest.mark.parametrize(("old", "new", "key", "kind"), MISSING)
def test_missing_key_names_key_and_type(old, new, key, kind):
    _raises(_edit(old, new), "missing key", key, kind)


def test_missing_top_level_tables():
    head, _, _ = GOOD.partition("[platform]")
    _raises(head, "missing key", "'platform'", "table")
    no_chains = GOOD.split("[[chains]]")[0]
    _raises(no_chains, "missing key", "'chains'", "array")


MISTYPED = [
    ("mass = 0.8", "mas = 0.8", "'mas'"),
    ("elbow = 1\ntorque_limit", "elbows = 1\nelbow = 1\ntorque_limit", "'elbows'"),
    ("{ length = 0.2, mass = 0.5", "{ lenght = 0.2, length = 0.2, mass = 0.5", "'lenght'"),
    ('name = "tri"', 'name = "tri"\ngravty = [0.0, 0.0]', "'gravty'"),
]


@pytest.mark.parametrize(("old", "new", "key"), MISTYPED)
def test_mistyped_key_is_named(old, new, key):
    _raises(_edit(old, new), "unknown key", key, "allowed")


WRONG_TYPE = [
    ("mass = 0.8", 'mass = "heavy"', ["platform.mass", "expected a number", "str"]),
    ("inertia = 1.0e-3\ncom", "inertia = true\ncom", ["platform.inertia", "expected a number"]),
    ("com = [0.01, -0.02]", "com = [0.01]", ["platform.com", "array of 2 numbers"]),
    ("base = [0.0, 0.25]", 'base = "origin"', ["chains[1].base", "array of 2 numbers"]),
    ("attach = [0.0, 0.05]", 'attach = [0.0, "x"]', ["chains[1].attach[1]", "a number"]),
    ("elbow = 1\ntorque", "elbow = 0\ntorque", ["chains[1].elbow", "+1 or -1"]),
    ("elbow = 1\ntorque", 'elbow = "1"\ntorque', ["chains[1].elbow", "+1 or -1"]),
    ("elbow = 1\ntorque", "elbow = true\ntorque", ["chains[1].elbow", "+1 or -1"]),
    ("torque_limit = 40.0", 'torque_limit = "40"', ["chains[1].torque_limit", "a number"]),
    (
        "link1 = { length = 0.2, mass = 0.5, inertia = 1.7e-3, com = 0.1 }",
        "link1 = 0.2",
        ["chains[1].link1", "a table"],
    ),
    ("com = 0.1 }", 'com = "mid" }', ["chains[1].link1.com", "a number"]),
    ("gravity = [0.0, -9.81]", "gravity = [0.0, -9.81, 0.0]", ["gravity", "array of 2"]),
    ('name = "tri"', "name = 3", ["name", "a string"]),
    ("mass = 0.8", "mass = inf", ["platform.mass", "finite"]),
    ("com = 0.1 }", "com = nan }", ["chains[1].link1.com", "finite"]),
]


@pytest.mark.parametrize(("old", "new", "words"), WRONG_TYPE)
def test_wrong_type_names_key_and_expected_type(old, new, words):
    _raises(_edit(old, new), *words)


def test_platform_must_be_a_table():
    head, _, rest = GOOD.partition("[platform]")
    rest = rest.split("[[chains]]", 1)[1]
    _raises("platform = 3\n" + head + "[[chains]]" + rest, "platform", "expected a table", "int")


def test_chains_must_be_an_array_of_tables():
    text = GOOD.split("[[chains]]")[0] + "[chains]\nbase = [0.0, 0.0]\n"
    _raises(text, "chains", "array of tables")


NON_POSITIVE = [
    ("mass = 0.8", "mass = 0.0", "platform.mass"),
    ("mass = 0.8", "mass = -0.8", "platform.mass"),
    ("{ length = 0.2, mass = 0.5", "{ length = 0.0, mass = 0.5", "chains[1].link1.length"),
    ("{ length = 0.2, mass = 0.4", "{ length = -0.2, mass = 0.4", "chains[1].link2.length"),
    ("length = 0.2, mass = 0.5,", "length = 0.2, mass = 0,", "chains[1].link1.mass"),
    ("length = 0.2, mass = 0.4,", "length = 0.2, mass = -1,", "chains[1].link2.mass"),
    ("torque_limit = 40.0", "torque_limit = 0.0", "chains[1].torque_limit"),
]


@pytest.mark.parametrize(("old", "new", "key"), NON_POSITIVE)
def test_non_positive_length_or_mass(old, new, key):
    _raises(_edit(old, new), key, "must be positive")


def test_negative_inertia():
    _raises(_edit("inertia = 1.0e-3\ncom", "inertia = -1.0e-3\ncom"), "platform.inertia", "non-neg")


@pytest.mark.parametrize("keep", [0, 1, 2])
def test_fewer_than_three_chains(keep):
    text = _drop_chains(keep) if keep else "chains = []\n" + GOOD.split("[[chains]]")[0]
    _raises(text, "at least 3 chains", f"got {keep}")


MALFORMED = [
    GOOD[: len(GOOD) // 2],  # truncated inside a table
    _edit("gravity = [0.0, -9.81]", "gravity = [0.0, -9.81"),
    _edit("mass = 0.8", "mass = 0.8\nmass = 0.9"),
    _edit("[platform]", "[platform"),
    "name = ",
]


@pytest.mark.parametrize("text", MALFORMED)
def test_malformed_toml(text):
    _raises(text, "not valid TOML")


def test_file_errors(tmp_path):
    with pytest.raises(MechanismError, match="no such mechanism file or preset"):
        load_mechanism(tmp_path / "nope.toml")
    with pytest.raises(MechanismError, match="cannot read"):
        load_mechanism(tmp_path)
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe\x00 not utf-8")
    with pytest.raises(MechanismError, match="cannot read"):
        load_mechanism(bad)


def test_dataclass_validation():
    link = Link(length=0.2, mass=0.3, inertia=1e-3, com=0.1)
    with pytest.raises(MechanismError, match="length"):
        Link(length=-0.2, mass=0.3, inertia=1e-3, com=0.1)
    with pytest.raises(MechanismError, match="mass"):
        Platform(mass=0.0, inertia=1e-3)
    with pytest.raises(MechanismError, match="elbow"):
        Chain(base=(0.0, 0.0), attach=(0.0, 0.0), elbow=0, link1=link, link2=link)
    chain = Chain(base=(0.0, 0.25), attach=(0.0, 0.05), elbow=1, link1=link, link2=link)
    with pytest.raises(MechanismError, match="at least 3 chains"):
        Mechanism(chains=(chain, chain), platform=Platform(mass=0.5, inertia=1e-3))
    # Values are stored as floats whatever number type was given.
    assert Link(length=1, mass=2, inertia=0, com=0).length == 1.0
    assert isinstance(Link(length=1, mass=2, inertia=0, com=0).mass, float)


#: A uniform rod of mass m and length L: m L^2 / 12 about its centre (the preset's inertia),
#: m L^2 / 3 about an end (a separate closed form, integral of m/L s^2 ds over [0, L]); the
#: two agree to rounding of 0.2 m numbers.
ROD_TOL = 1e-15


@pytest.mark.parametrize("name", PRESETS)
def test_proximal_inertia_is_the_rod_about_its_end(name):
    mech = load_mechanism(name)
    for c in mech.chains:
        for ln in (c.link1, c.link2):
            assert ln.com == pytest.approx(ln.length / 2, rel=ROD_TOL)  # the presets' are rods
            end = ln.mass * ln.length**2 / 3
            assert ln.inertia_proximal == pytest.approx(end, rel=ROD_TOL)
    ends = [c.link1.mass * c.link1.length**2 / 3 for c in mech.chains]
    assert mech.I1_proximal == pytest.approx(ends, rel=ROD_TOL)
    ends = [c.link2.mass * c.link2.length**2 / 3 for c in mech.chains]
    assert mech.I2_proximal == pytest.approx(ends, rel=ROD_TOL)


def _chain_block(k: int) -> str:
    """The text of chain k (1-based) of GOOD."""
    return "[[chains]]" + GOOD.split("[[chains]]")[k]


def test_a_chain_listed_twice_is_refused_naming_both():
    _raises(GOOD + "\n" + _chain_block(2), "chains[2] and chains[4]", "same base", "twice")


def test_chains_that_differ_only_in_elbow_are_still_one_chain_twice():
    twin = _chain_block(1).replace("elbow = 1\n", "elbow = -1\n")
    _raises(GOOD + "\n" + twin, "chains[1] and chains[4]")


def test_same_base_other_attach_is_allowed():
    other = _chain_block(1).replace("attach = [0.0, 0.05]", "attach = [0.01, 0.05]")
    assert parse_mechanism_toml(GOOD + "\n" + other).n == 4


@pytest.mark.parametrize("point", ["[0.0, 0.0]", "[0.01, -0.02]"])
def test_a_common_attach_point_is_refused(point):
    """All chains attached at one platform point: no torque about it (J^T has rank 2)."""
    import re

    text = re.sub(r"attach = \[[^]]*\]", f"attach = {point}", GOOD)
    _raises(text, "every chain attaches to the platform at the same point", "not controllable")


def test_a_common_attach_point_makes_J_rank_2():
    """The reason the description is refused, checked on J itself: with distinct attach
    points moved onto one another in steps, cond(J) grows without bound."""
    import numpy as np

    from rrr_drake.dynamics.kinematics import condition_number, inverse_kinematics, screw_jacobian

    mech = parse_mechanism_toml(GOOD)
    conds = []
    for shrink in (1.0, 1e-3, 1e-6):
        chains = tuple(replace(c, attach=tuple(shrink * np.array(c.attach))) for c in mech.chains)
        m = replace(mech, chains=chains)
        J = screw_jacobian(m, inverse_kinematics(m, np.zeros(3))).J
        conds.append(float(condition_number(J)[0]))
    # The moment arm of the chains' forces scales with the attach radius, so cond(J) grows
    # like 1 / shrink (27, 3.9e4, 3.9e7 here); each 1e-3 step must multiply it by >= 1e2.
    assert conds[0] < 100 and conds[1] > 1e2 * conds[0] and conds[2] > 1e2 * conds[1], conds
