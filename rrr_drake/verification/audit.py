"""The model audit: the Drake plant as built against the mechanism file as written.

Both formulations read the mechanism through the same loader
(:mod:`rrr_drake.description.mechanism`), so a wrong number there (a flipped gravity, a rotated
attachment, two masses swapped) makes both wrong alike and every cross-check passes. The audit
closes that gap: it reads the mechanism file itself with ``tomllib`` (never through the loader, only
the format's documented defaults are applied) and compares it with what Drake's ``MultibodyPlant``
holds:

* ``audit-gravity``: the plant's gravity vector against the file's ``gravity`` (or the case
  file's override, read from the case file itself);
* ``audit-wrench`` (cases whose file gives a ``wrench``): the external wrench the Drake reference
  is given at every sample against the case file's;
* ``audit-mass``, ``audit-inertia``, ``audit-com``: every body's mass, rotational inertia about
  its centroid and centroid position in its body frame, from the plant's spatial inertias;
* ``audit-base``: O_i, the pose of joint i1's frame in the world;
* ``audit-gear-ratio``, ``audit-rotor-inertia`` (mechanisms with drives): each actuator's gear
  ratio and rotor inertia read back from Drake;
* ``audit-links``: |B_i - O_i| and |C_i - B_i| measured on Drake's frames at the case's IK
  poses, against the file's link lengths;
* ``audit-attach``: the tip of link i2 expressed in Drake's platform frame at those poses,
  against the file's ``attach``;
* the working mode: ``working-mode`` (:func:`~rrr_drake.verification.frame_checks.
  working_mode_row`, every case, every sample) against the file's ``elbow``.

All are ``independent``: the two sides share only the file's bytes. Each row is reported once
per distinct described datum it audits, not once per file: the body rows (mass, inertia, com,
base, links, attach) once per distinct described bodies (platform and every chain's base,
attach and links, :func:`body_key`), the drive rows once per distinct set of drive tables,
gravity once per described gravity and where it is written (mechanism file or case file). Two
cases, or two files, that describe the same data would repeat the same read-back of the same
build (a geared preset keeps its base preset's bodies and adds drives), so the first of them
reports it (:func:`audit_rows` with the keys already read).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rrr_drake.checks import CheckResult, scaled_error
from rrr_drake.verification.cases import REPO_ROOT
from rrr_drake.verification.tolerances import AUDIT_TOL

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The mechanism format's meaning of a chain without a ``drive`` table: a direct drive.
_DIRECT_DRIVE = {"gear_ratio": 1.0, "rotor_inertia": 0.0}


def described(path: str | Path) -> dict:
    """The mechanism file as written (``tomllib`` only, no validation beyond TOML)."""
    return tomllib.loads(Path(path).read_text())


def _case_file(case) -> dict:
    """The case file as written (``tomllib``), or {} for a case built in code (no file)."""
    p = Path(case.source)
    return described(p) if p.is_file() else {}


def _label(path: str | Path) -> str:
    """The file's path in the repository (a preset's: in the package), else its name."""
    p = Path(path).resolve()
    return p.relative_to(REPO_ROOT).as_posix() if p.is_relative_to(REPO_ROOT) else p.name


def body_key(data: dict) -> tuple:
    """The described bodies of a mechanism file: what the body rows audit, hashable.

    The platform's mass, inertia and centroid, and every chain's base, attach and links, with
    the format's defaults; not the name, gravity, elbow, torque limits or drives.
    """
    p = data["platform"]
    platform = (p["mass"], p["inertia"], tuple(p.get("com", (0.0, 0.0))))
    chains = tuple(
        (
            tuple(c["base"]),
            tuple(c["attach"]),
            *(tuple(sorted(c[f"link{j}"].items())) for j in (1, 2)),
        )
        for c in data["chains"]
    )
    return platform, chains


def _relative_row(name: str, check: str, built, wanted, *, unit: str, note: str) -> CheckResult:
    """|built - wanted| against the largest |wanted| (per quantity, over the bodies / chains)."""
    built, wanted = np.asarray(built, dtype=float), np.asarray(wanted, dtype=float)
    scale = float(np.max(np.abs(wanted))) if wanted.size else 0.0
    return scaled_error(
        name, check, np.abs(built - wanted), scale=scale, tol=AUDIT_TOL, unit=unit, note=note
    )


def _bodies(ref, data: dict):
    """(label, Drake body, described mass, inertia about the centroid, centroid in the body
    frame) of the platform and every link."""
    plant, names, model = ref.plant, ref.names, ref.model
    p = data["platform"]
    out = [
        (
            "platform",
            plant.GetBodyByName(names.platform, model),
            p["mass"],
            p["inertia"],
            tuple(p.get("com", (0.0, 0.0))),
        )
    ]
    for i, c in enumerate(data["chains"], start=1):
        for j in (1, 2):
            ln = c[f"link{j}"]
            # A link's frame is at its proximal joint with x along the link (drake_model).
            body = plant.GetBodyByName(names.link(i, j), model)
            out.append((names.link(i, j), body, ln["mass"], ln["inertia"], (ln["com"], 0.0)))
    return out


def audit_rows(
    name: str,
    ref,
    case,
    q: np.ndarray,
    points,
    *,
    wrench: np.ndarray | None = None,
    seen: set | None = None,
) -> list[CheckResult]:
    """The plant against the files: gravity, bodies, O_i, the drives, links and attachments, and
    the case's external wrench.

    Args:
        ref: the case's :class:`~rrr_drake.reference.drake_reference.DrakeReference`.
        case: the :class:`~rrr_drake.verification.cases.Case` (its ``mechanism_file`` and its
            case file, ``source``, read again here for the gravity override and the wrench).
        q: the tree positions of the case's samples (N, nq); points: Drake's
            :class:`~rrr_drake.reference.drake_reference.ChainPoints` at them.
        wrench: the external wrench the Drake reference was given at those samples (N, 3), or
            None.
        seen: keys of rows already reported by an earlier case (updated); a row whose key is
            in it is not repeated. None: report every row.
    """
    seen = set() if seen is None else seen
    path = case.mechanism_file
    data = described(path)
    file = _label(path)
    plant, ctx = ref.plant, ref.context
    rows: list[CheckResult] = []

    def want(key) -> bool:
        if key in seen:
            return False
        seen.add(key)
        return True

    own = _case_file(case)
    overridden = "gravity" in own
    g_file = tuple(own["gravity"] if overridden else data.get("gravity", (0.0, 0.0)))
    g_src = f"the case file's gravity (it replaces {file}'s)" if overridden else f"{file}'s gravity"
    if want(("audit-gravity", overridden, g_file)):
        g = plant.gravity_field().gravity_vector()
        wanted = np.array([g_file[0], g_file[1], 0.0])
        rows.append(
            scaled_error(
                name,
                "audit-gravity",
                np.abs(g - wanted),
                scale=max(float(np.max(np.abs(wanted))), 1.0),
                tol=AUDIT_TOL,
                unit="m/s^2",
                note=f"Drake's gravity vector {np.round(g, 12).tolist()} m/s^2 against {g_src} "
                f"{list(g_file)} (rel. to its magnitude, at least 1 m/s^2)",
            )
        )
    if "wrench" in own:
        w_case = np.asarray(own["wrench"], dtype=float)
        err = np.full(len(q), np.inf) if wrench is None else np.abs(wrench - w_case).max(axis=1)
        rows.append(
            scaled_error(
                name,
                "audit-wrench",
                err,
                scale=max(float(np.max(np.abs(w_case))), 1.0),
                tol=AUDIT_TOL,
                unit="N, N m",
                note=f"the external wrench at O' the Drake reference is given at each of the "
                f"{len(q)} samples against the case file's wrench {w_case.tolist()} (N, N, N m; "
                "rel. to its largest component, at least 1)",
            )
        )
    if want(("audit-bodies", body_key(data))):
        bodies = _bodies(ref, data)
        M = [b.CalcSpatialInertiaInBodyFrame(ctx) for _, b, *_ in bodies]
        com = np.array([m.get_com()[:2] for m in M])
        I_cm = np.array([m.Shift(m.get_com()).CalcRotationalInertia().CopyToFullMatrix3()[2, 2]
                         for m in M])  # fmt: skip
        mass = np.array([m.get_mass() for m in M])
        n_b = len(bodies)
        lengths = [c[f"link{j}"]["length"] for c in data["chains"] for j in (1, 2)]
        rows += [
            _relative_row(
                name,
                "audit-mass",
                mass,
                [b[2] for b in bodies],
                unit="kg",
                note=f"mass of each of the {n_b} bodies from Drake's spatial inertias against "
                f"{file} (rel. to the largest mass)",
            ),
            _relative_row(
                name,
                "audit-inertia",
                I_cm,
                [b[3] for b in bodies],
                unit="kg m^2",
                note=f"each body's inertia about its centroid (Drake's spatial inertia shifted "
                f"to its centre of mass) against {file} (rel. to the largest; the model floors "
                "an inertia at 1e-12 kg m^2)",
            ),
            scaled_error(
                name,
                "audit-com",
                np.linalg.norm(com - np.array([b[4] for b in bodies], dtype=float), axis=1),
                scale=float(max(lengths)),
                tol=AUDIT_TOL,
                unit="m",
                note=f"each body's centre of mass in its body frame from Drake against {file} "
                "(a link's com along the link from its proximal joint; rel. to the longest link)",
            ),
        ]
        names, model = ref.names, ref.model
        O = np.array(
            [
                plant.GetJointByName(names.joint(i, 1), model)
                .frame_on_parent()
                .CalcPoseInWorld(ctx)
                .translation()[:2]
                for i in range(1, len(data["chains"]) + 1)
            ]
        )
        rows.append(
            scaled_error(
                name,
                "audit-base",
                np.linalg.norm(O - np.array([c["base"] for c in data["chains"]]), axis=1),
                scale=float(max(lengths)),
                tol=AUDIT_TOL,
                unit="m",
                note=f"O_i, the pose of joint i1's frame in the world from Drake, against {file}'s "
                "base (rel. to the longest link)",
            )
        )
        rows += _pose_rows(name, ref, data, file, q, points)
    drives = [{**_DIRECT_DRIVE, **c.get("drive", {})} for c in data["chains"]]
    drives_key = tuple((d["gear_ratio"], d["rotor_inertia"]) for d in drives)
    if any("drive" in c for c in data["chains"]) and want(("audit-drives", drives_key)):
        names, model = ref.names, ref.model
        actuators = [
            plant.GetJointActuatorByName(names.joint(i, 1), model)
            for i in range(1, len(data["chains"]) + 1)
        ]
        rows += [
            _relative_row(
                name,
                "audit-gear-ratio",
                [a.gear_ratio(ctx) for a in actuators],
                [d["gear_ratio"] for d in drives],
                unit="",
                note=f"each actuator's gear ratio read back from Drake against {file} "
                "(a chain without a drive table: 1)",
            ),
            _relative_row(
                name,
                "audit-rotor-inertia",
                [a.rotor_inertia(ctx) for a in actuators],
                [d["rotor_inertia"] for d in drives],
                unit="kg m^2",
                note=f"each actuator's rotor inertia read back from Drake against {file} (a "
                "chain without a drive table: 0; rel. to the largest)",
            ),
        ]
    return rows


def _pose_rows(name: str, ref, data: dict, file: str, q: np.ndarray, points) -> list[CheckResult]:
    """Link lengths and attachments measured on Drake's frames at IK poses."""
    chains = data["chains"]
    l1 = np.array([c["link1"]["length"] for c in chains], dtype=float)
    l2 = np.array([c["link2"]["length"] for c in chains], dtype=float)
    attach = np.array([c["attach"] for c in chains], dtype=float)
    L = float(max(np.max(l1), np.max(l2)))
    d1 = np.linalg.norm(points.p_WB[..., :2] - points.p_WO[..., :2], axis=-1)
    d2 = np.linalg.norm(points.p_WC[..., :2] - points.p_WB[..., :2], axis=-1)
    plant, ctx = ref.plant, ref.context
    platform = plant.GetBodyByName(ref.names.platform, ref.model)
    tip_P = np.empty_like(points.p_Wtip)
    for k in range(q.shape[0]):
        plant.SetPositions(ctx, q[k])
        X_WP = platform.EvalPoseInWorld(ctx)
        R = X_WP.rotation().matrix()
        tip_P[k] = (points.p_Wtip[k] - X_WP.translation()) @ R  # R^T (p_W - p_WP), per chain
    N = q.shape[0]
    return [
        scaled_error(
            name,
            "audit-links",
            np.maximum(np.abs(d1 - l1), np.abs(d2 - l2)),
            scale=L,
            tol=AUDIT_TOL,
            unit="m",
            note=f"|B_i - O_i| and |C_i - B_i| measured on Drake's frames at the {N} IK poses "
            f"against {file}'s link lengths (rel. to the longest link, {L:g} m)",
        ),
        scaled_error(
            name,
            "audit-attach",
            np.linalg.norm(tip_P[..., :2] - attach, axis=-1),
            scale=L,
            tol=AUDIT_TOL,
            unit="m",
            note=f"the tip of link i2 expressed in Drake's platform frame at the {N} IK poses "
            f"against {file}'s attach (rel. to the longest link)",
        ),
    ]


def described_elbow(case) -> np.ndarray:
    """The working mode of every chain as the mechanism file writes it, (n,) of +-1."""
    return np.array([c["elbow"] for c in described(case.mechanism_file)["chains"]], dtype=float)
