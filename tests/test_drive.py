"""Drives: the description (parsing, validation, presets) and the motor torques of ``id``."""

from __future__ import annotations

import csv
import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from rrr_drake.cli import main

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib
from rrr_drake.description.drive import Drive, drive_from_dict
from rrr_drake.description.mechanism import (
    PRESETS,
    load_mechanism,
    mechanism_to_toml,
    parse_mechanism_toml,
    preset_path,
)
from rrr_drake.description.trajectory import preset
from rrr_drake.dynamics.drives import (
    has_drives,
    motor_torque_violations,
    motor_torques,
    output_torque_bounds,
    without_drives,
)
from rrr_drake.dynamics.kinematics import inverse_kinematics
from rrr_drake.errors import MechanismError

#: Steps of the central differences of the IK angles, s: theta -> thetadot (5 points, FD_STEP)
#: and the rotor's kinetic energy E_r(t) -> dE_r/dt (5 points, FD_OUTER_STEP, each E_r from
#: FD thetadot). Truncation h^4 theta^(5) / 30 with theta^(5) ~ 1e9 rad/s^5 on the 40 ms move
#: is ~1e-8 rad/s for the inner stage; rounding eps |theta| / h ~ 1e-11 rad/s; the outer stage
#: divides E_r's errors by h again; against peak motor powers of ~400-800 W.
FD_STEP = 1.0e-5
FD_OUTER_STEP = 1.0e-4
#: The drive law in power form at each motor shaft, relative to the largest motor power: the
#: FD stages above and the CSV's 12 digits on tau, tau_motor and thetadot; 1.2e-9 measured
#: (3-RRR), 1e-8 allowed. The rotor's share is ~0.5 of the peak power, so a misplaced gear
#: ratio or inertia fails by orders of magnitude.
POWER_RTOL = 1.0e-8
#: Hand-derived values of a few products of short decimals: rounding only.
HAND_RTOL = 1.0e-14
#: The geared presets state 12 arcmin of play and 1 N m/arcmin in 5 significant digits.
PRESET_DIGITS_RTOL = 1.0e-4
#: Motor torque at an output bound against the motor limit: the bound is the limit carried
#: through the drive's affine map and back, rounding of ~1 N m numbers times N = 10.
BOUND_ATOL = 1.0e-13  # N m
#: A step just outside an output bound, N m: far above BOUND_ATOL, far below any real margin.
OUTSIDE_STEP = 1.0e-6
#: id --formulation drake against screw: both agree to ~1e-14 relative on b and tau (the
#: verify suite); tau_motor adds the acceleration from each formulation's own kinematics.
FORMULATION_RTOL = 1.0e-9

DRIVE_LINE = (
    "drive = { gear_ratio = 50.0, rotor_inertia = 2.0e-5, backlash = 0.0035, "
    "mesh_stiffness = 2.0e3, mesh_damping = 0.5, coulomb = 0.01, viscous = 1.0e-5 }"
)


def _preset_with(line: str, *, chain: int = 1) -> str:
    """The 4rrr preset with ``line`` added to chain ``chain``'s table."""
    text = preset_path("4rrr").read_text()
    parts = text.split("[[chains]]")
    head, rest = parts[chain].split("\n", 1)
    parts[chain] = head + "\n" + line + "\n" + rest
    return "[[chains]]".join(parts)


def _raises(text: str, *words: str) -> str:
    with pytest.raises(MechanismError) as info:
        parse_mechanism_toml(text, source="bad.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.toml"), msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


# --------------------------------------------------------------------------- description


def test_drive_table_parses_to_the_stated_values():
    mech = parse_mechanism_toml(_preset_with(DRIVE_LINE, chain=2), source="d.toml")
    assert has_drives(mech)
    assert mech.chains[0].drive is None and mech.chains[2].drive is None
    assert mech.chains[1].drive == Drive(
        gear_ratio=50.0,
        rotor_inertia=2.0e-5,
        backlash=0.0035,
        mesh_stiffness=2.0e3,
        mesh_damping=0.5,
        coulomb=0.01,
        viscous=1.0e-5,
    )
    # N^2 I_r by hand: 2500 x 2e-5 = 0.05 kg m^2
    assert mech.chains[1].drive.reflected_inertia == pytest.approx(0.05, rel=HAND_RTOL)
    # Round trip through the writer, and the optional keys default to 0.
    assert parse_mechanism_toml(mechanism_to_toml(mech)) == mech
    short = (
        "drive = { gear_ratio = 2.0, rotor_inertia = 0.0, backlash = 0.0, mesh_stiffness = 1.0 }"
    )
    d = parse_mechanism_toml(_preset_with(short)).chains[0].drive
    assert (d.mesh_damping, d.coulomb, d.viscous) == (0.0, 0.0, 0.0)
    assert not has_drives(without_drives(mech))


@pytest.mark.parametrize("name", ["4rrr-geared", "3rrr-geared"])
def test_geared_presets_are_the_presets_plus_a_drive(name):
    assert name in PRESETS
    geared, plain = load_mechanism(name), load_mechanism(name.removesuffix("-geared"))
    assert geared.name == name
    assert (geared.platform, geared.gravity) == (plain.platform, plain.gravity)
    for c, p in zip(geared.chains, plain.chains, strict=True):
        assert replace(c, drive=None, motor_torque_limit=None) == p
        assert c.drive is not None and c.motor_torque_limit is not None
        # 12 arcmin of play and 1 N m/arcmin, as the preset's comments state.
        assert c.drive.backlash == pytest.approx(math.radians(12 / 60), rel=PRESET_DIGITS_RTOL)
        stiffness = 1 / math.radians(1 / 60)
        assert c.drive.mesh_stiffness == pytest.approx(stiffness, rel=PRESET_DIGITS_RTOL)


@pytest.mark.parametrize(
    "line, words",
    [
        (
            DRIVE_LINE.replace("gear_ratio", "gear_ration"),
            ["'gear_ration'", "did you mean 'gear_ratio'"],
        ),
        (DRIVE_LINE.replace("coulomb", "columb"), ["chains[1].drive", "did you mean 'coulomb'"]),
        (DRIVE_LINE.replace("= 50.0", "= 0.5"), ["chains[1].drive.gear_ratio", ">= 1"]),
        (DRIVE_LINE.replace("= 2.0e-5", "= -2.0e-5"), ["drive.rotor_inertia", ">= 0"]),
        (DRIVE_LINE.replace("= 0.0035", "= -0.0035"), ["drive.backlash", ">= 0"]),
        (DRIVE_LINE.replace("= 2.0e3", "= 0.0"), ["drive.mesh_stiffness", "> 0"]),
        (DRIVE_LINE.replace("= 0.5", "= -0.5"), ["drive.mesh_damping", ">= 0"]),
        (DRIVE_LINE.replace("= 0.01", "= -0.01"), ["drive.coulomb", ">= 0"]),
        (DRIVE_LINE.replace("= 1.0e-5", "= -1.0e-5"), ["drive.viscous", ">= 0"]),
        (DRIVE_LINE.replace("= 50.0", '= "fifty"'), ["drive.gear_ratio", "expected a number"]),
        (DRIVE_LINE.replace("= 50.0", "= true"), ["drive.gear_ratio", "expected a number"]),
        (DRIVE_LINE.replace("= 50.0", "= nan"), ["drive.gear_ratio", "finite"]),
        (
            DRIVE_LINE.replace("backlash = 0.0035, ", ""),
            ["chains[1].drive", "missing key 'backlash'"],
        ),
        ("drive = 50.0", ["chains[1].drive", "expected an inline table"]),
        ("motor_torque_limit = -1.0", ["chains[1].motor_torque_limit", "positive"]),
        ("motor_torque_limt = 1.0", ["chains[1]", "motor_torque_limt"]),
    ],
)
def test_bad_drive_is_one_line_naming_file_chain_and_key(line, words):
    _raises(_preset_with(line), *words)


def test_bad_drive_on_the_command_line_exits_2_without_output(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(_preset_with(DRIVE_LINE.replace("gear_ratio", "gear_ration")))
    out = tmp_path / "out.csv"
    rc = main(["id", "-m", str(bad), "-t", "paper", "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists()
    assert "\n" not in err and "did you mean 'gear_ratio'" in err and "Traceback" not in err


def test_drive_dataclass_validates_when_built_in_code():
    with pytest.raises(MechanismError, match="drive.gear_ratio"):
        Drive(gear_ratio=0.9, rotor_inertia=0.0, backlash=0.0, mesh_stiffness=1.0)
    with pytest.raises(MechanismError, match="drive.mesh_stiffness"):
        Drive(gear_ratio=1.0, rotor_inertia=0.0, backlash=0.0, mesh_stiffness=math.inf)
    with pytest.raises(MechanismError, match="drive.motor_speed_limit"):
        Drive(
            gear_ratio=1.0,
            rotor_inertia=0.0,
            backlash=0.0,
            mesh_stiffness=1.0,
            motor_speed_limit=0.0,
        )


def test_motor_speed_limit_is_optional_and_round_trips():
    base = {"gear_ratio": 50.0, "rotor_inertia": 7e-6, "backlash": 0.0, "mesh_stiffness": 1e3}
    assert drive_from_dict(base, "t").motor_speed_limit is None  # absent: no limit, not 0
    d = drive_from_dict({**base, "motor_speed_limit": 314.0}, "t")
    assert d.motor_speed_limit == 314.0
    assert drive_from_dict(tomllib.loads(f"d = {d.to_toml()}")["d"], "t") == d
    assert "motor_speed_limit" not in drive_from_dict(base, "t").to_toml()
    with pytest.raises(MechanismError, match="motor_speed_limit: must be > 0"):
        drive_from_dict({**base, "motor_speed_limit": -1.0}, "file.toml: chains[1].drive")


# --------------------------------------------------------------------------- motor torques


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def _fd_theta_dot(mech, traj, t) -> np.ndarray:
    """thetadot of the actuated joints at times t by the 5-point central difference of the IK
    angles along the analytic trajectory (independent of the screw kinematics)."""
    th = {m: inverse_kinematics(mech, traj.at(t + m * FD_STEP)[0]).theta1 for m in (-2, -1, 1, 2)}
    return (8 * (th[1] - th[-1]) - (th[2] - th[-2])) / (12 * FD_STEP)


@pytest.mark.parametrize("name", ["4rrr-geared", "3rrr-geared"])
def test_id_tau_motor_is_the_drive_law_at_finite_difference_rates(tmp_path, name):
    """The CSV's tau_motor against the drive law written out here in power form, with the
    rates and accelerations from finite differences of the IK angles (independent of the screw
    kinematics): tau_motor N thetadot = tau thetadot + dE_r/dt + c omega tanh(omega / omega_s)
    + d omega^2, omega = N thetadot, E_r = I_r omega^2 / 2 the rotor's kinetic energy (its rate
    by finite differences in time). Multiplied by the motor speed this is the law itself, term
    by term, not an energy balance of a simulated run: it checks the kinematic inputs of the
    rotor term (thetaddot, the gear ratio's placement, the friction's speed) and the CSV, not
    the law. The energy balance of a simulated geared run is
    tests/test_simulation_drives.py::test_geared_run_balances_motor_work_against_drakes_energy_and_the_drive_losses."""
    out = tmp_path / "id.csv"
    assert main(["id", "-m", name, "-t", "paper", "-o", str(out)]) == 0
    header, data = _read(out)
    mech = load_mechanism(name)
    n = mech.n
    col = {h: k for k, h in enumerate(header)}
    assert header[-n:] == [f"tau_motor_{i}" for i in range(1, n + 1)]
    tau = data[:, [col[f"tau_{i}"] for i in range(1, n + 1)]]
    theta_dot = data[:, [col[f"theta_dot_{i}"] for i in range(1, n + 1)]]
    tau_motor = data[:, -n:]

    traj = preset("paper")
    d = mech.chains[0].drive  # the presets carry one drive on every chain
    N, I_r, c, visc = d.gear_ratio, d.rotor_inertia, d.coulomb, d.viscous
    w_s = d.stiction_velocity
    E_r = {
        m: 0.5 * I_r * (N * _fd_theta_dot(mech, traj, traj.t + m * FD_OUTER_STEP)) ** 2
        for m in (-2, -1, 1, 2)
    }
    dE_r = (8 * (E_r[1] - E_r[-1]) - (E_r[2] - E_r[-2])) / (12 * FD_OUTER_STEP)
    omega_m = N * theta_dot  # motor shaft speed
    P_motor = tau_motor * omega_m
    P_parts = tau * theta_dot + dE_r + c * omega_m * np.tanh(omega_m / w_s) + visc * omega_m**2
    scale = np.abs(P_motor).max()
    np.testing.assert_allclose(P_motor, P_parts, rtol=0, atol=POWER_RTOL * scale)
    # The rotor's share is not negligible (else the balance would not test it).
    assert np.abs(dE_r).max() > 1e3 * POWER_RTOL * scale
    # The move starts at rest: tanh(0) = 0, no Coulomb term, and no power, in the first row.
    assert np.all(theta_dot[0] == 0.0)


def test_id_drake_formulation_gives_the_same_motor_torques(tmp_path):
    paths = {f: tmp_path / f"{f}.csv" for f in ("screw", "drake")}
    for f, p in paths.items():
        argv = ["id", "-m", "4rrr-geared", "-t", "circle", "--formulation", f, "-o", str(p)]
        assert main(argv) == 0
    (h1, a), (h2, b) = _read(paths["screw"]), _read(paths["drake"])
    assert h1 == h2
    scale = np.abs(a[:, -4:]).max()
    np.testing.assert_allclose(a[:, -4:], b[:, -4:], rtol=0, atol=FORMULATION_RTOL * scale)


def test_id_without_drives_keeps_its_header(tmp_path):
    out = tmp_path / "plain.csv"
    assert main(["id", "-m", "4rrr", "-t", "paper", "-o", str(out)]) == 0
    header, _ = _read(out)
    assert not any(h.startswith("tau_motor") for h in header)
    assert header[-1] == "cond_J"


def _one_chain_drive_mech(limit: float):
    mech = load_mechanism("4rrr")
    d = Drive(
        gear_ratio=10.0,
        rotor_inertia=1.0e-3,
        backlash=0.0,
        mesh_stiffness=1.0e3,
        coulomb=0.1,
        viscous=0.01,
    )
    chains = (replace(mech.chains[0], drive=d, motor_torque_limit=limit),) + mech.chains[1:]
    return replace(mech, chains=chains)


def test_motor_torque_by_hand_and_the_limit_check():
    # tau = 5 N m, thetadot = 2 rad/s, thetaddot = 3 rad/s^2 on N = 10, I_r = 1e-3, c = 0.1,
    # d = 0.01: 5/10 + 1e-3*10*3 + 0.1 + 0.01*10*2 = 0.5 + 0.03 + 0.1 + 0.2 = 0.83 N m.
    tau = np.array([[5.0, 1.0, 1.0, 1.0]])
    rate, acc = np.array([[2.0, 0.0, 0.0, 0.0]]), np.array([[3.0, 0.0, 0.0, 0.0]])
    tm = motor_torques(_one_chain_drive_mech(1.0), tau, rate, acc)
    assert tm[0, 0] == pytest.approx(0.83, rel=HAND_RTOL)
    assert list(tm[0, 1:]) == [1.0, 1.0, 1.0]  # direct drives: tau_motor = tau
    ok = motor_torque_violations(_one_chain_drive_mech(0.84), tau, rate, acc)
    bad = motor_torque_violations(_one_chain_drive_mech(0.82), tau, rate, acc)
    assert not ok.any and ok.first() is None
    assert bad.any and bad.mask.tolist() == [[True, False, False, False]]
    msg = bad.first(t=np.array([0.25]))
    assert "motor 1" in msg and "0.83" in msg and "0.82" in msg and "t = 0.25 s" in msg


def test_output_bounds_are_the_motor_limit_on_the_output_side():
    mech = _one_chain_drive_mech(0.5)
    rng = np.random.default_rng(7)
    rate, acc = rng.normal(size=(200, 4)), rng.normal(size=(200, 4)) * 50
    lo, hi = output_torque_bounds(mech, rate, acc)
    assert np.all(np.isinf(lo[:, 1:])) and np.all(np.isinf(hi[:, 1:]))
    # At either bound the motor torque sits exactly on its limit (with the right sign).
    for bound, sign in ((lo, -1.0), (hi, 1.0)):
        tau = np.where(np.isfinite(bound), bound, 0.0)
        tm = motor_torques(mech, tau, rate, acc)[:, 0]
        np.testing.assert_allclose(tm, sign * 0.5, rtol=0, atol=BOUND_ATOL)
    # Inside the box no violation; just outside, the violation the check reports.
    mid = np.where(np.isfinite(lo), 0.5 * (np.where(np.isfinite(lo), lo, 0.0) + hi), 0.0)
    assert not motor_torque_violations(mech, mid, rate, acc).any
    out = np.where(np.isfinite(hi), hi + OUTSIDE_STEP, 0.0)
    assert motor_torque_violations(mech, out, rate, acc).mask[:, 0].all()
