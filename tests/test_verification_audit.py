"""The model audit sees what the two formulations cannot: a fault in the loader both read.

Each test injects a fault into :func:`rrr_drake.description.mechanism.mechanism_from_dict` (the
loader every command goes through), runs the suite's cases, and checks that the audit rows fail
while the screw-vs-Drake cross-checks, which read the same faulty mechanism, still agree with each
other.
"""

from __future__ import annotations

import collections
import dataclasses
import json

import rrr_drake.description.mechanism as mechanism_module
import rrr_drake.verification.suite as suite
from rrr_drake.cli import main
from rrr_drake.errors import RRRError
from rrr_drake.verification import case_files, load_case, run_case, run_verification
from rrr_drake.verification.audit import described

#: Samples per case under a fault: the audit reads the plant once, the poses only place it.
FAULT_SAMPLES = 3

#: The cross-checks of the two formulations: under a loader fault both read the same wrong
#: mechanism, so these agree with each other (that is what the audit is for).
CROSS_CHECKS = ("J", "b", "tau", "loop-pos")


def _flip_gravity(mech):
    gx, gy = mech.gravity
    return dataclasses.replace(mech, gravity=(-gx, -gy))


def _rotate_attachments(mech):
    chains = tuple(dataclasses.replace(c, attach=(-c.attach[1], c.attach[0])) for c in mech.chains)
    return dataclasses.replace(mech, chains=chains)


def _swap_link_masses(mech):
    c = mech.chains[0]
    l1 = dataclasses.replace(c.link1, mass=c.link2.mass)
    l2 = dataclasses.replace(c.link2, mass=c.link1.mass)
    chains = (dataclasses.replace(c, link1=l1, link2=l2),) + mech.chains[1:]
    return dataclasses.replace(mech, chains=chains)


def _inject(monkeypatch, fault):
    real = mechanism_module.mechanism_from_dict

    def faulty(data, *, source="<dict>"):
        return fault(real(data, source=source))

    monkeypatch.setattr(mechanism_module, "mechanism_from_dict", faulty)


def _run_all():
    """Every case under the fault: {case name: rows by check}, and the cases refused."""
    results, refused = {}, []
    for path in case_files():
        try:
            case = load_case(path)
            res = run_case(case, max_samples=FAULT_SAMPLES)
        except RRRError:  # the fault made a pose unreachable: verify stops (exit 2)
            refused.append(path.stem)
            continue
        results[case.name] = {r.check: r for r in res.checks}
    return results, refused


def _case(name):
    return load_case(next(p for p in case_files() if load_case(p).name == name))


def _described_gravity_matters(name) -> bool:
    """The case's gravity comes from its mechanism file (no override) and is not zero."""
    case = _case(name)
    return case.gravity_override is None and any(case.mechanism.gravity)


def test_a_flipped_gravity_fails_the_audit(monkeypatch):
    _inject(monkeypatch, _flip_gravity)
    results, refused = _run_all()
    assert not refused
    exposed = [n for n in results if _described_gravity_matters(n)]
    assert len(exposed) >= 2  # the hand cases carry their gravity in the mechanism file
    for name in exposed:
        rows = results[name]
        assert not rows["audit-gravity"].passed, name
        assert all(rows[c].passed for c in CROSS_CHECKS), name  # both read the flipped g
    # Elsewhere the case file's gravity replaces the loader's, or the file's is zero: the
    # plant is what the files say and the audit passes.
    for name in set(results) - set(exposed):
        assert results[name]["audit-gravity"].passed, name


def test_the_case_files_gravity_and_wrench_are_read_from_the_case_file():
    """A case whose override or wrench was read wrongly (both formulations see the wrong value,
    the parsed override included) fails audit-gravity / audit-wrench: the audit reads the case
    file itself."""
    grav = _case("4rrr-gravity")
    g = tuple(-v for v in grav.gravity_override)
    bad = dataclasses.replace(
        grav, mechanism=dataclasses.replace(grav.mechanism, gravity=g), gravity_override=g
    )
    rows = {r.check: r for r in run_case(bad, max_samples=FAULT_SAMPLES).checks}
    assert not rows["audit-gravity"].passed
    assert all(rows[c].passed for c in CROSS_CHECKS)
    assert run_case(grav, max_samples=FAULT_SAMPLES).passed
    wr = _case("4rrr-wrench")
    bad = dataclasses.replace(wr, trajectory=wr.trajectory.with_wrench(-wr.trajectory.wrench[0]))
    rows = {r.check: r for r in run_case(bad, max_samples=FAULT_SAMPLES).checks}
    assert not rows["audit-wrench"].passed
    assert all(rows[c].passed for c in CROSS_CHECKS)
    good = {r.check: r for r in run_case(wr, max_samples=FAULT_SAMPLES).checks}
    assert good["audit-wrench"].passed and good["audit-wrench"].max_abs == 0.0


def test_verify_exits_1_on_the_audit_under_a_loader_fault(monkeypatch, capsys):
    _inject(monkeypatch, _flip_gravity)
    monkeypatch.setattr(suite, "sim_study_results", lambda quick: [])  # the case alone
    case = next(p for p in case_files() if p.stem == "hand4-translation")
    assert main(["verify", "--quick", "--cases", str(case)]) == 1
    failed = [ln.split()[1] for ln in capsys.readouterr().out.splitlines() if ln.endswith("FAIL")]
    assert "audit-gravity" in failed and not {"J", "b", "tau"} & set(failed)


def test_rotated_attachments_fail_the_audit(monkeypatch):
    _inject(monkeypatch, _rotate_attachments)
    results, refused = _run_all()
    assert len(results) >= 10
    for name, rows in results.items():
        assert all(rows[c].passed for c in CROSS_CHECKS), name
        if "audit-attach" in rows:  # the first case of each mechanism file reads the plant
            assert not rows["audit-attach"].passed, name
    audited = [n for n, rows in results.items() if "audit-attach" in rows]
    assert len(audited) >= 8
    # A fault that moves a pose out of reach stops verify instead (exit 2), never passes: the
    # rotated attachments of hand4 put C_i 0.256 m from O_i, beyond l1 + l2 = 0.24 m, at its
    # one pose; every other case's poses stay reachable.
    assert refused == ["hand4-translation"]


def test_swapped_link_masses_fail_the_audit(monkeypatch):
    _inject(monkeypatch, _swap_link_masses)
    results, refused = _run_all()
    assert not refused
    audited = [n for n, rows in results.items() if "audit-mass" in rows]
    assert len(audited) >= 8
    for name in audited:
        c = _case(name).mechanism.chains[0]
        if c.link1.mass != c.link2.mass:  # equal masses (the hand4, hand5 links): no change
            assert not results[name]["audit-mass"].passed, name
        assert all(results[name][k].passed for k in CROSS_CHECKS), name


def test_without_a_fault_every_audit_row_passes():
    results, refused = _run_all()
    assert not refused
    for name, rows in results.items():
        failed = [c for c, r in rows.items() if c.startswith("audit-") and not r.passed]
        assert not failed, (name, failed)
        assert "working-mode" in rows


def _audited_datum(check: str, case) -> tuple:
    """What an audit row of ``case`` reads in the files, from the TOML as written (the test's
    own view of it, not the audit's key).

    Gravity: the vector and whether the case file or the mechanism file writes it. The wrench:
    the case file's. The drive rows: the chains' drive tables. Every other audit row: the
    mechanism file without what describes no body (its name, gravity, the chains' elbow,
    torque limits and drives).
    """
    mech, own_case = described(case.mechanism_file), described(case.source)
    if check == "audit-gravity":
        if "gravity" in own_case:
            return ("case", tuple(own_case["gravity"]))
        return ("file", tuple(mech.get("gravity", (0.0, 0.0))))
    if check == "audit-wrench":
        return tuple(own_case["wrench"])
    if check in ("audit-gear-ratio", "audit-rotor-inertia"):
        return tuple(json.dumps(c.get("drive"), sort_keys=True) for c in mech["chains"])
    drop = {"elbow", "torque_limit", "motor_torque_limit", "drive"}
    chains = [{k: v for k, v in c.items() if k not in drop} for c in mech["chains"]]
    return (json.dumps(mech["platform"], sort_keys=True), json.dumps(chains, sort_keys=True))


def test_no_two_independent_rows_repeat_each_other():
    """In the verify JSON, no two cases hold the same independent row.

    A row repeats another when its check name and its values (max_abs, max_rel) are the same
    and it compares the same thing. For the audit rows that thing is the described datum they
    read back (:func:`_audited_datum`): two files that describe the same bodies (a geared
    preset and its base preset) or two cases that write the same gravity give the same read-back
    of the same build, whatever file the note names. For the other rows it is what the note
    says was compared on what (the case, the worst pose, the step). (Values alone do not tell:
    an exact read-back gives 0 in every mechanism, and errors of one ulp of the same link length
    coincide between different files.)
    """
    data = json.loads(run_verification(quick=True, progress=False).to_json())  # with sim rows
    cases = {c.name: c for c in map(load_case, case_files())}
    where = collections.defaultdict(list)
    for c in data["cases"]:
        for row in c["checks"]:
            if row["kind"] == "independent":
                if row["check"].startswith("audit-"):
                    what = _audited_datum(row["check"], cases[c["name"]])
                else:
                    what = row["note"]
                key = (row["check"], row["max_abs"], row["max_rel"], what)
                where[key].append(c["name"])
    twins = {k[0]: v for k, v in where.items() if len(v) > 1}
    assert not twins
    # The rows that are implied by another are gone, and every case audits its working mode.
    checks = {row["check"] for c in data["cases"] for row in c["checks"]}
    assert not checks & {"loop-vel-fd", "loop-acc-fd", "energy"}
    suite = [c for c in data["cases"] if c["mechanism"] is not None]  # not the study groups
    assert all(any(r["check"] == "working-mode" for r in c["checks"]) for c in suite)
    assert set(data["counts"]) == {"independent", "residual", "expectation"}
