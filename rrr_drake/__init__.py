"""rrr_drake: dynamics of redundantly actuated planar n-RRR parallel robots.

Implements Gao & Zhang (2014), "Optimum of driving force for 4-RRR redundant parallel robot",
and verifies it against a Drake MultibodyPlant with loop-closing constraints.

The public API, for scripts (``import rrr_drake as rd``)::

    mech = rd.load_mechanism("4rrr")            # a preset name or a TOML path
    traj = rd.load_trajectory("paper")          # a preset name or a CSV path
    prof = rd.torque_profile(mech, traj)        # screw formulation; formulation="drake"
    res = rd.allocate(mech, prof.J, prof.b, prof.theta_dot, method="power", preload_min=0.2)
    sim = rd.simulate(mech, traj)               # a Drake simulation of the closed chain
    ver = rd.run_verification()                 # the verification suite
    rd.build_report("report")                   # the compare-formulations report

Names are imported on first use, so ``import rrr_drake`` does not load Drake.
See docs/api.md for the full list.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Public name -> module that defines it.
_EXPORTS: dict[str, str] = {
    # descriptions
    "Mechanism": "rrr_drake.description.mechanism",
    "Chain": "rrr_drake.description.mechanism",
    "Link": "rrr_drake.description.mechanism",
    "Platform": "rrr_drake.description.mechanism",
    "load_mechanism": "rrr_drake.description.mechanism",
    "mechanism_from_dict": "rrr_drake.description.mechanism",
    "mechanism_to_toml": "rrr_drake.description.mechanism",
    "Trajectory": "rrr_drake.description.trajectory",
    "load_trajectory": "rrr_drake.description.trajectory",
    # kinematics and the two formulations
    "inverse_kinematics": "rrr_drake.dynamics.kinematics",
    "forward_kinematics": "rrr_drake.dynamics.kinematics",
    "screw_jacobian": "rrr_drake.dynamics.kinematics",
    "condition_number": "rrr_drake.dynamics.kinematics",
    "inverse_dynamics": "rrr_drake.dynamics.screw",
    "min_norm_torques": "rrr_drake.dynamics.screw",
    "TorqueProfile": "rrr_drake.reference.formulations",
    "torque_profile": "rrr_drake.reference.formulations",
    "DrakeReference": "rrr_drake.reference.drake_reference",
    "make_sdf": "rrr_drake.reference.drake_model",
    # allocation
    "allocate": "rrr_drake.allocation",
    "AllocationResult": "rrr_drake.allocation",
    "summarize": "rrr_drake.allocation",
    # simulation
    "simulate": "rrr_drake.simulation",
    "SimulationResult": "rrr_drake.simulation",
    "AllocationSettings": "rrr_drake.simulation",
    "Gains": "rrr_drake.simulation",
    "Disturbance": "rrr_drake.simulation",
    "export_html": "rrr_drake.simulation",
    # verification and report
    "run_verification": "rrr_drake.verification",
    "build_report": "rrr_drake.report",
    # errors
    "RRRError": "rrr_drake.errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rrr_drake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
