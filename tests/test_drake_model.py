"""The SDFormat generator: committed files, a plain pydrake parse, model contents, bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from rrr_drake.cli import main
from rrr_drake.description.mechanism import PRESETS, load_mechanism
from rrr_drake.dynamics.kinematics import inverse_kinematics
from rrr_drake.errors import DrakeModelError, RRRError
from rrr_drake.reference.drake_model import ModelNames, committed_sdf_path, make_plant, make_sdf
from rrr_drake.verification import REPO_ROOT

#: Mass properties parsed back from the SDF against the mechanism: the generator writes
#: repr() of every float, which round-trips exactly; Drake stores unit inertias (I / m) and
#: multiplies back, so a few eps of rounding remain.
#: Coordinates that are zero in the mechanism come back exactly zero (atol = 0).
MASS_RTOL = 1e-14

#: Joint positions from Drake's poses against the closed-form IK points, m: both are a few
#: flops from the same angles, rounding only on ~0.2 m numbers.
POSITION_ATOL = 1e-14

#: A plain pydrake session: no rrr_drake import, only Drake's Parser on the committed files.
_PLAIN_SESSION = """
import json, sys
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
out = {}
for path in sys.argv[1:]:
    plant = MultibodyPlant(time_step=1e-3)
    Parser(plant).AddModels(path)
    plant.Finalize()
    actuated = sorted(
        plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()
    )
    out[path] = {
        "constraints": plant.num_constraints(),
        "velocities": plant.num_velocities(),
        "actuators": plant.num_actuators(),
        "actuated_joints": actuated,
        "rrr_loaded": any(m.startswith("rrr_drake") for m in sys.modules),
    }
print(json.dumps(out))
"""


@pytest.mark.parametrize("preset", PRESETS)
def test_committed_sdf_equals_generator_output(preset):
    text = make_sdf(load_mechanism(preset), spec=preset)
    assert committed_sdf_path(preset).read_text() == text


@pytest.mark.parametrize("preset", PRESETS)
def test_committed_sdf_is_well_formed_xml(preset):
    # Drake's parser tolerates "--" inside comments; a strict XML parser does not.
    root = ET.parse(committed_sdf_path(preset)).getroot()
    assert root.tag == "sdf"
    assert not list(root.iter("collision"))


def test_committed_sdfs_parse_in_a_plain_pydrake_session():
    paths = [str(committed_sdf_path(p)) for p in ("4rrr", "3rrr")]
    res = subprocess.run(
        [sys.executable, "-c", _PLAIN_SESSION, *paths],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO_ROOT,
        timeout=120,  # s: a bound, so a hung parse fails instead of stalling the suite
    )
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for path, n in zip(paths, (4, 3)):
        info = out[path]
        assert not info["rrr_loaded"]
        assert info["constraints"] == n
        assert info["velocities"] == 2 * n + 3
        assert info["actuators"] == n
        # Exactly the joints at O_i carry an actuator; the passive joints at B_i do not.
        assert info["actuated_joints"] == [f"joint{i}1" for i in range(1, n + 1)]


def _body_mass_properties(plant, model, name):
    body = plant.GetBodyByName(name, model)
    G = body.default_spatial_inertia()  # about the body origin, in the body frame
    m = G.get_mass()
    com = G.get_com()
    I_zz_com = G.CalcRotationalInertia().ShiftToCenterOfMass(m, com).get_moments()[2]
    return m, com, I_zz_com


@pytest.mark.parametrize("spec", ["4rrr", "3rrr", "verify/mechanisms/asym4.toml"])
def test_mass_properties_and_geometry_match_the_mechanism(spec):
    mech = load_mechanism(spec if spec in PRESETS else REPO_ROOT / spec)
    plant, model = make_plant(mech)
    names = ModelNames(mech.n)
    m, com, izz = _body_mass_properties(plant, model, names.platform)
    p = mech.platform
    assert m == pytest.approx(p.mass, rel=MASS_RTOL)
    np.testing.assert_allclose(com[:2], p.com, rtol=MASS_RTOL, atol=0)
    assert izz == pytest.approx(p.inertia, rel=MASS_RTOL)
    for i, c in enumerate(mech.chains, start=1):
        for j, ln in ((1, c.link1), (2, c.link2)):
            m, com, izz = _body_mass_properties(plant, model, names.link(i, j))
            assert m == pytest.approx(ln.mass, rel=MASS_RTOL)
            np.testing.assert_allclose(com, [ln.com, 0.0, 0.0], rtol=MASS_RTOL, atol=0)
            assert izz == pytest.approx(ln.inertia, rel=MASS_RTOL)
    # Joint placement: at the IK configuration, joint i1 sits at O_i, joint i2 at B_i.
    x = np.array([[0.01, -0.02, 0.1]])
    poses = inverse_kinematics(mech, x)
    ctx = plant.CreateDefaultContext()
    q = np.zeros(plant.num_positions())
    for i in range(1, mech.n + 1):
        q[plant.GetJointByName(names.joint(i, 1), model).position_start()] = poses.theta1[0, i - 1]
        q[plant.GetJointByName(names.joint(i, 2), model).position_start()] = (
            poses.theta2[0, i - 1] - poses.theta1[0, i - 1]
        )
    q[plant.GetJointByName(names.planar_joint, model).position_start() + np.arange(3)] = x[0]
    plant.SetPositions(ctx, q)
    for i in range(1, mech.n + 1):
        X1 = plant.GetBodyByName(names.link(i, 1), model).EvalPoseInWorld(ctx)
        X2 = plant.GetBodyByName(names.link(i, 2), model).EvalPoseInWorld(ctx)
        np.testing.assert_allclose(X1.translation()[:2], mech.base[i - 1], atol=POSITION_ATOL)
        np.testing.assert_allclose(X2.translation()[:2], poses.p_WB[0, i - 1], atol=POSITION_ATOL)
    X_P = plant.GetBodyByName(names.platform, model).EvalPoseInWorld(ctx)
    np.testing.assert_allclose(X_P.translation()[:2], x[0, :2], atol=POSITION_ATOL)


def test_a_five_chain_mechanism_is_expressed():
    mech = load_mechanism(REPO_ROOT / "verify/mechanisms/sym5.toml")
    plant, _ = make_plant(mech, time_step=1e-3)
    assert (plant.num_constraints(), plant.num_velocities(), plant.num_actuators()) == (5, 13, 5)


def test_gravity_is_the_mechanisms():
    mech = replace(load_mechanism("3rrr"), gravity=(1.5, -9.0))
    plant, _ = make_plant(mech)
    np.testing.assert_array_equal(plant.gravity_field().gravity_vector(), [1.5, -9.0, 0.0])


@pytest.mark.parametrize("name", ["a--b", "x---y", "<&>", "end-"])
def test_names_are_safe_inside_the_xml_comment(name):
    mech = replace(load_mechanism("3rrr"), name=name)
    text = make_sdf(mech, spec=f"dir--{name}.toml")
    ET.fromstring(text)  # well-formed
    make_plant(mech, sdf_text=text)


@pytest.mark.parametrize(
    "where, change",
    [
        ("chain 2 base[0]", lambda m: _chain(m, 1, base=(math.nan, 0.0))),
        ("chain 1 attach[1]", lambda m: _chain(m, 0, attach=(0.0, math.inf))),
        ("platform.com[0]", lambda m: replace(m, platform=replace(m.platform, com=(math.nan, 0)))),
    ],
)
def test_a_mechanism_the_generator_cannot_express(where, change):
    with pytest.raises(RRRError) as exc:  # the Mechanism dataclasses refuse it already
        make_sdf(change(load_mechanism("4rrr")))
    msg = str(exc.value)
    assert where.split()[-1] in msg and "\n" not in msg


def _chain(mech, k, **kw):
    chains = list(mech.chains)
    chains[k] = replace(chains[k], **kw)
    return replace(mech, chains=tuple(chains))


@pytest.mark.parametrize("text", ["", "<sdf>", "<sdf version='1.7'><model name='m'></sdf>"])
def test_an_sdf_that_does_not_parse(text):
    with pytest.raises(DrakeModelError) as exc:
        make_plant(load_mechanism("3rrr"), sdf_text=text)
    assert "does not parse" in str(exc.value) and "\n" not in str(exc.value)


def test_cli_sdf_prints_the_committed_model_and_checks_it(capsys, tmp_path):
    assert main(["sdf", "-m", "3rrr"]) == 0
    assert capsys.readouterr().out == committed_sdf_path("3rrr").read_text()
    out = tmp_path / "m.sdf"
    assert main(["sdf", "-m", "4rrr", "--check", "-o", str(out)]) == 0
    assert "4 actuators, 4 constraints" in capsys.readouterr().err
    assert out.read_text() == committed_sdf_path("4rrr").read_text()


def test_a_subnormal_coordinate_still_gives_a_model_drake_parses():
    """SDFormat refuses subnormal numbers; the generator writes them as 0 (a change < 3e-308 m)."""
    mech = load_mechanism("4rrr")
    c0 = mech.chains[0]
    tiny = 1.165e-308  # below the smallest normal double, 2.2e-308
    odd = replace(mech, chains=(replace(c0, base=(c0.base[0], tiny)), *mech.chains[1:]))
    plant, _ = make_plant(odd, time_step=1e-3)
    link = plant.GetBodyByName(ModelNames(odd.n).link(1, 1))
    p_WO = plant.EvalBodyPoseInWorld(plant.CreateDefaultContext(), link).translation()
    assert p_WO[0] == c0.base[0] and p_WO[1] == 0.0
