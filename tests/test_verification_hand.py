"""The hand-computed cases: torques derived by hand from the files' raw numbers.

Both formulations read the mechanism through one loader and share its units and sign
conventions, so an error there (a gravity sign, a unit of the inertia, the direction of the
torque) would pass every cross-check between them. Here the expected torques come from the
statics and Newton-Euler of the platform alone, worked out by hand for layouts that make them
short (verify/mechanisms/hand*.toml explain the layout):

    f_i = (2 / n) t_i . F + M_z / (n a),   tau_i = -l1 f_i + c1 m1 (u_i x g),

with (F, M_z) = (m_p (a - g), I_p alpha) the wrench the chains apply to the platform at its
centre of mass O'. The numbers are read from the TOML files with tomllib, never through the
package's loader.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

import rrr_drake.description.mechanism as mechanism_module
from rrr_drake.verification import DEFAULT_CASES_DIR, HAND_TAU_TOL, load_case, run_case

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

HAND_CASES = ("hand3-static", "hand4-translation", "hand5-rotation")

#: The layout is exact up to the rounding of the typed coordinates (~1e-17 m); 1e-12 m.
LAYOUT_ATOL = 1e-12


def _read(path):
    return tomllib.loads(path.read_text())


def _hand_torques(case_data: dict, mech: dict) -> np.ndarray:
    """tau_i by hand, from the case's pose and the mechanism file's numbers."""
    pose = case_data["pose"]
    assert pose["x"] == [0.0, 0.0, 0.0] and pose.get("xi", [0.0, 0.0, 0.0]) == [0.0, 0.0, 0.0]
    a_x, a_y, alpha = pose.get("xi_dot", [0.0, 0.0, 0.0])
    g = np.array(case_data.get("gravity", mech.get("gravity", [0.0, 0.0])), dtype=float)
    p = mech["platform"]
    assert p.get("com", [0.0, 0.0]) == [0.0, 0.0]  # the centroid is O'
    F = p["mass"] * (np.array([a_x, a_y]) - g)
    M_z = p["inertia"] * alpha
    chains = mech["chains"]
    n = len(chains)
    angle0 = np.arctan2(chains[0]["attach"][1], chains[0]["attach"][0])
    tau = []
    for k, c in enumerate(chains):
        C = np.array(c["attach"], dtype=float)
        a = float(np.hypot(*C))
        u = C / a
        t = np.array([-u[1], u[0]])
        l1, l2 = c["link1"]["length"], c["link2"]["length"]
        # The layout the derivation needs: chains equally spaced at one radius, link i2 along
        # t_i into C_i, link i1 perpendicular to it, link i2 negligible, l1 the same for all.
        angle = angle0 + 2 * np.pi * k / n
        np.testing.assert_allclose(u, [np.cos(angle), np.sin(angle)], atol=LAYOUT_ATOL)
        np.testing.assert_allclose(a, np.hypot(*chains[0]["attach"]), rtol=LAYOUT_ATOL)
        np.testing.assert_allclose(c["base"], (a + l1) * u - l2 * t, atol=LAYOUT_ATOL)
        assert l1 == chains[0]["link1"]["length"]
        assert c["elbow"] == 1 and c["link2"]["mass"] <= 1e-9
        f = 2.0 / n * (t @ F) + M_z / (n * a)
        m1, c1 = c["link1"]["mass"], c["link1"]["com"]
        tau.append(-l1 * f + c1 * m1 * (u[0] * g[1] - u[1] * g[0]))
    return np.array(tau)


def _files(name):
    path = DEFAULT_CASES_DIR / f"{name}.toml"
    data = _read(path)
    return path, data, _read(path.parent / data["mechanism"])  # relative to the case file


@pytest.mark.parametrize("name", HAND_CASES)
def test_both_formulations_give_the_hand_torques(name):
    path, data, mech = _files(name)
    expected = _hand_torques(data, mech)
    res = run_case(load_case(path))
    peak = np.abs(expected).max()
    for tau in (res.tau_screw[0], res.tau_drake[0]):
        assert np.abs(tau - expected).max() <= HAND_TAU_TOL * peak
    # The case file states the same numbers (its tau-expected row), to its 15 digits.
    np.testing.assert_allclose(data["expect_tau"], expected, rtol=0, atol=1e-14 * peak)
    row = next(r for r in res.checks if r.check == "tau-expected")
    assert row.passed


def test_the_hand_cases_cover_gravity_translation_and_rotation():
    kinds = set()
    for name in HAND_CASES:
        _, data, mech = _files(name)
        a_x, a_y, alpha = data["pose"].get("xi_dot", [0.0, 0.0, 0.0])
        g = data.get("gravity", mech.get("gravity", [0.0, 0.0]))
        massive = any(c["link1"]["mass"] > 1e-6 for c in mech["chains"])
        if (a_x, a_y, alpha) == (0.0, 0.0, 0.0) and any(g):
            kinds.add("static under gravity" + (" with link masses" if massive else ""))
        elif alpha == 0.0 and not massive:
            kinds.add("translation")
        elif (a_x, a_y) == (0.0, 0.0) and not massive:
            kinds.add("rotation")
    assert kinds == {"static under gravity with link masses", "translation", "rotation"}


def _flip_gravity(mech):
    return dataclasses.replace(mech, gravity=(-mech.gravity[0], -mech.gravity[1]))


def _inertia_in_g_cm2(mech):
    """The platform inertia read as if the file gave g cm^2 (a unit slip, 1e-7 of kg m^2)."""
    p = dataclasses.replace(mech.platform, inertia=mech.platform.inertia * 1e-7)
    return dataclasses.replace(mech, platform=p)


@pytest.mark.parametrize(
    "name, fault",
    [("hand3-static", _flip_gravity), ("hand4-translation", _flip_gravity),
     ("hand5-rotation", _inertia_in_g_cm2)],
)  # fmt: skip
def test_an_error_shared_by_both_formulations_fails_the_hand_case(monkeypatch, name, fault):
    """A sign or unit slip in the loader both formulations read: they agree with each other
    (J, b, tau pass), the hand-computed torques do not."""
    real = mechanism_module.mechanism_from_dict
    monkeypatch.setattr(
        mechanism_module,
        "mechanism_from_dict",
        lambda data, *, source="<dict>": fault(real(data, source=source)),
    )
    path, _, _ = _files(name)
    rows = {r.check: r for r in run_case(load_case(path)).checks}
    assert rows["J"].passed and rows["b"].passed and rows["tau"].passed
    assert not rows["tau-expected"].passed and rows["tau-expected"].max_rel > 0.1
