"""Benchmarks: per-sample cost of every formulation, on one machine in one run.

Figures are measured, never asserted in tests. ``run_benchmarks`` returns a dict whose keys
include a contract read by other tools:
``screw_id_samples_per_s``, ``drake_reference_us_per_sample``, ``mp_allocation_us_per_sample``,
``closed_form_allocation_us_per_sample``, ``sim_realtime_factor_h1e-3``,
``sim_realtime_factor_h1e-4``, ``sim_realtime_factor_geared_h1e-4``, ``peak_memory_mb_n1e5``,
``sweep_designs_per_s``, ``machine``, ``versions``.
"""

from __future__ import annotations

import os
import platform
import time
import tracemalloc
from collections.abc import Callable

import numpy as np

from rrr_drake.description.mechanism import load_mechanism
from rrr_drake.description.trajectory import Trajectory
from rrr_drake.dynamics.screw import inverse_dynamics

#: The project's speed targets.
TARGETS = {
    "screw_id_samples_per_s": (">=", 1.0e6),
    "mp_allocation_us_per_sample": ("<=", 1000.0),
    "drake_reference_us_per_sample": ("<=", 200.0),
    "sim_realtime_factor_h1e-3": (">=", 1.0),  # computed-torque, every per-step measurement
    "sim_realtime_factor_geared_h1e-4": (">=", 0.2),  # the same with rotors and gear meshes
}


def _best_time(fn: Callable[[], object], *, repeats: int = 5, min_time: float = 0.2) -> float:
    """Best wall time of ``fn`` over ``repeats`` runs (at least ``min_time`` s in total)."""
    best = np.inf
    total = 0.0
    k = 0
    while k < repeats or total < min_time:
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best = min(best, dt)
        total += dt
        k += 1
        if k >= 50:
            break
    return best


def random_samples(n: int, *, seed: int = 0) -> Trajectory:
    """N well-inside-the-workspace samples of the 4-RRR (pose, twist, acceleration)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 3)) * [0.04, 0.04, 0.2]
    xi = rng.normal(size=(n, 3)) * [0.5, 0.5, 2.0]
    xi_dot = rng.normal(size=(n, 3)) * [50.0, 50.0, 200.0]
    return Trajectory(t=np.arange(n, dtype=float), x=x, xi=xi, xi_dot=xi_dot, name="random")


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform()}


def versions() -> dict:
    """Versions of rrr_drake and of what it stands on (the one source for JSON and report)."""
    from importlib.metadata import version

    import numpy
    import scipy

    import rrr_drake

    return {
        "rrr_drake": rrr_drake.__version__,
        "drake": version("drake"),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
    }


def bench_screw(sizes=(1_000, 10_000, 100_000)) -> dict:
    mech = load_mechanism("4rrr")
    out = {}
    for n in sizes:
        tr = random_samples(n)

        def fn(tr=tr):
            return inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, continuous=False, with_cond=False)

        dt = _best_time(fn)
        out[n] = n / dt
    tr = random_samples(100_000)
    tracemalloc.start()
    inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, continuous=False, with_cond=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"samples_per_s": out, "peak_memory_mb_n1e5": peak / 2**20}


def bench_drake_reference(n: int = 200) -> float:
    from rrr_drake.reference.drake_reference import DrakeReference

    mech = load_mechanism("4rrr")
    ref = DrakeReference(mech)
    tr = random_samples(n, seed=1)
    dt = _best_time(lambda: ref.solve_trajectory(tr), repeats=3)
    return 1e6 * dt / n


def bench_allocation(n_mp: int = 601, n_cf: int = 100_000) -> dict:
    """The paper's allocation (power, preload >= 0.2 N m, motor limits, 16 sign patterns per
    sample) on the ``preload`` trajectory of the 4-RRR: MathematicalProgram on its first
    ``n_mp`` samples, the closed form on the trajectory tiled to ``n_cf`` samples. Also the
    closed-form certificate of the timed MathematicalProgram run (``certificate``)."""
    from rrr_drake.allocation import allocate
    from rrr_drake.description.trajectory import preset

    mech = load_mechanism("4rrr")
    tr = preset("preload")
    dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, t=tr.t, with_cond=False)
    res = {}
    last = {}
    for key, n, backend in (("mp", n_mp, "mp"), ("closed_form", n_cf, "closed-form")):
        idx = np.arange(n) % tr.n_samples
        J, b, thd = dyn.J[idx], dyn.b[idx], dyn.theta_dot[idx]

        def fn(J=J, b=b, thd=thd, backend=backend):
            last[backend] = allocate(mech, J, b, thd, method="power", backend=backend)

        res[key] = 1e6 * _best_time(fn, repeats=3 if backend == "mp" else 5) / n
    res["certificate"] = last["mp"].certificate
    return res


#: The certificate cases quoted in docs/allocation.md: the 4-RRR's power allocation with the
#: paper's preload (mu >= 0.2 N m), per sample and with one held pattern.
CERTIFICATE_CASES = (
    ("paper", {"method": "power"}),
    ("paper", {"method": "power", "hold_pattern": True}),
    ("preload", {"method": "power"}),
    ("preload", {"method": "power", "hold_pattern": True}),
)


def allocation_certificates() -> dict:
    """The closed form's certificate of the MathematicalProgram on the full preset cases."""
    from rrr_drake.allocation import allocate
    from rrr_drake.description.trajectory import preset

    mech = load_mechanism("4rrr")
    out = {}
    for name, kw in CERTIFICATE_CASES:
        tr = preset(name)
        dyn = inverse_dynamics(mech, tr.x, tr.xi, tr.xi_dot, tr.wrench, t=tr.t)
        r = allocate(mech, dyn.J, dyn.b, dyn.theta_dot, t=tr.t, backend="mp", **kw)
        label = f"{name}, power" + (", held pattern" if kw.get("hold_pattern") else "")
        out[label] = r.certificate.as_dict(max_listed=20)
    return out


#: The screw-only design sweep of the benchmarks (``rrr-drake bench`` and
#: benchmarks/bench_sweep.py): Sobol designs of the 4-RRR (link lengths, platform mass, base
#: and platform radii) x the ``paper`` trajectory, screw metrics and workspace maps.
SWEEP_SPEC = """
base = "4rrr"
trajectories = ["paper"]
samples = {samples}
seed = 0
simulate = {simulate}

[[parameters]]
name = "l1"
path = "chains.*.link1.length"
range = [0.17, 0.23]

[[parameters]]
name = "l2"
path = "chains.*.link2.length"
range = [0.17, 0.23]

[[parameters]]
name = "mp"
path = "platform.mass"
range = [0.3, 0.8]

[[parameters]]
name = "rb"
path = "base_radius"
range = [0.23, 0.28]

[[parameters]]
name = "rp"
path = "platform_radius"
range = [0.04, 0.06]
"""


def sweep_spec(samples: int, *, simulate: bool = False):
    """:data:`SWEEP_SPEC` with ``samples`` designs, parsed."""
    from rrr_drake.sweep import parse_spec

    text = SWEEP_SPEC.format(samples=samples, simulate=str(simulate).lower())
    return parse_spec(text, source="bench sweep")


def bench_sweep(samples: int = 64) -> float:
    """Designs per second of the screw-only :func:`sweep_spec` computed in this process
    (:func:`rrr_drake.sweep.sweep_rows`, no Dask cluster: one core's rate, no cluster start)."""
    from rrr_drake.sweep import sweep_rows

    spec = sweep_spec(samples)
    return samples / _best_time(lambda: sweep_rows(spec), repeats=3)


def bench_simulation(time_step: float, duration: float) -> float:
    """Real-time factor of computed-torque (the inverse dynamics at the measured state every
    step) on the circle, with the per-step measurements and the CSV row of ``simulate``."""
    from rrr_drake.simulation import realtime_factor

    mech = load_mechanism("4rrr")
    return realtime_factor(
        mech, time_step=time_step, duration=duration, controller="computed-torque"
    )


#: The geared bench's servo loop: computed-torque every 1 ms (10 plant steps at h = 1e-4 s),
#: the rate of a gearmotor's position loop; the meshes need the 1e-4 s step, the control not.
GEARED_CONTROL_PERIOD = 1.0e-3


def bench_simulation_geared(time_step: float, duration: float) -> float:
    """Real-time factor of computed-torque on ``4rrr-geared`` (rotors, gear meshes, the drive
    columns of the log and the joint-reaction check) on the circle, allocation power with a
    held pattern, the controller at :data:`GEARED_CONTROL_PERIOD`."""
    from rrr_drake.simulation import AllocationSettings, realtime_factor

    settings = AllocationSettings(method="power", preload_min=0.2, tau_min=0.1, hold_pattern=True)
    return realtime_factor(
        load_mechanism("4rrr-geared"), time_step=time_step, duration=duration,
        controller="computed-torque", allocation=settings,
        control_period=max(GEARED_CONTROL_PERIOD, time_step),
    )  # fmt: skip


def run_benchmarks(*, quick: bool = False, progress=None) -> dict:
    """Run every benchmark; ``quick`` shrinks sizes (for tests of the plumbing only)."""
    from rrr_drake.progress import Progress

    sizes = (1_000, 100_000) if quick else (1_000, 10_000, 100_000)  # the key is N = 1e5
    steps = 7
    with Progress(steps, "bench", enabled=progress) as bar:
        screw = bench_screw(sizes)
        bar.update()
        drake_us = bench_drake_reference(20 if quick else 200)
        bar.update()
        alloc = bench_allocation(n_mp=20 if quick else 601, n_cf=1_000 if quick else 100_000)
        bar.update()
        certificates = allocation_certificates()
        bar.update()
        rtf3 = bench_simulation(1e-3, 0.04 if quick else 0.2)
        bar.update()
        rtf4 = bench_simulation(1e-4, 0.004 if quick else 0.04)
        bar.update()
        sweep_rate = bench_sweep(8 if quick else 64)
        rtf4g = bench_simulation_geared(1e-4, 0.004 if quick else 0.04)
        bar.update()
    sps = screw["samples_per_s"]
    top = max(sps)
    return {
        "screw_id_samples_per_s": sps[top],
        "screw_id_samples_per_s_by_n": {str(k): v for k, v in sps.items()},
        "screw_id_us_per_sample": 1e6 / sps[top],
        "drake_reference_us_per_sample": drake_us,
        "screw_over_drake_speedup": drake_us / (1e6 / sps[top]),
        "mp_allocation_us_per_sample": alloc["mp"],
        "closed_form_allocation_us_per_sample": alloc["closed_form"],
        "closed_form_over_mp_speedup": alloc["mp"] / alloc["closed_form"],
        "mp_closed_form_max_tau_gap_N_m": alloc["certificate"].max_tau_gap,
        "mp_closed_form_max_cost_gap": alloc["certificate"].max_cost_gap,
        "mp_closed_form_cost_unit": alloc["certificate"].cost_unit,
        "mp_closed_form_feasibility_disagreements": alloc["certificate"].n_disagreements,
        "mp_closed_form_subproblems": alloc["certificate"].n_subproblems,
        "allocation_certificates": certificates,
        "sim_realtime_factor_h1e-3": rtf3,
        "sim_realtime_factor_h1e-4": rtf4,
        "sim_realtime_factor_geared_h1e-4": rtf4g,
        "peak_memory_mb_n1e5": screw["peak_memory_mb_n1e5"],
        "sweep_designs_per_s": sweep_rate,
        "machine": machine_info(),
        "versions": versions(),
        "quick": quick,
    }


def format_table(res: dict) -> str:
    """The benchmark table, with the targets beside the measured figures."""

    def target(key):
        if key not in TARGETS:
            return ""
        op, v = TARGETS[key]
        ok = res[key] >= v if op == ">=" else res[key] <= v
        return f"{op} {v:g}  {'met' if ok else 'MISSED'}"

    rows = [
        ("screw ID, 4-RRR, samples/s, N = " + k, v, "")
        for k, v in res["screw_id_samples_per_s_by_n"].items()
    ]
    n_key = max(int(k) for k in res["screw_id_samples_per_s_by_n"])  # the key's own N
    rows += [
        (
            f"screw_id_samples_per_s (N = {_power_of_ten(n_key)})",
            res["screw_id_samples_per_s"],
            target("screw_id_samples_per_s"),
        ),
        (
            "drake_reference_us_per_sample",
            res["drake_reference_us_per_sample"],
            target("drake_reference_us_per_sample"),
        ),
        ("screw / Drake speed-up (per sample)", res["screw_over_drake_speedup"], ""),
        (
            "mp_allocation_us_per_sample (16 patterns)",
            res["mp_allocation_us_per_sample"],
            target("mp_allocation_us_per_sample"),
        ),
        ("closed_form_allocation_us_per_sample", res["closed_form_allocation_us_per_sample"], ""),
        ("closed form / MP speed-up", res["closed_form_over_mp_speedup"], ""),
        (
            "MP vs closed form (preload move): max torque gap, N m",
            res["mp_closed_form_max_tau_gap_N_m"],
            "",
        ),
        (
            f"MP vs closed form (preload move): max cost gap, {res['mp_closed_form_cost_unit']}",
            res["mp_closed_form_max_cost_gap"],
            "",
        ),
        (
            f"MP vs closed form (preload move): feasibility disagreements "
            f"(of {res['mp_closed_form_subproblems']})",
            res["mp_closed_form_feasibility_disagreements"],
            "",
        ),
        (
            "sim_realtime_factor_h1e-3 (computed-torque)",
            res["sim_realtime_factor_h1e-3"],
            target("sim_realtime_factor_h1e-3"),
        ),
        ("sim_realtime_factor_h1e-4 (computed-torque)", res["sim_realtime_factor_h1e-4"], ""),
        (
            "sim_realtime_factor_geared_h1e-4 (computed-torque at 1 kHz, 4rrr-geared)",
            res["sim_realtime_factor_geared_h1e-4"],
            target("sim_realtime_factor_geared_h1e-4"),
        ),
        ("peak_memory_mb_n1e5 (screw ID)", res["peak_memory_mb_n1e5"], ""),
        ("sweep_designs_per_s (screw metrics, one process)", res["sweep_designs_per_s"], ""),
    ]
    w = max(len(r[0]) for r in rows)
    lines = [f"{'benchmark':<{w}}  {'measured':>12}  target"]
    lines += [f"{name:<{w}}  {val:12.4g}  {tgt}" for name, val, tgt in rows]
    for label, c in res.get("allocation_certificates", {}).items():
        lines.append(
            f"certificate {label}: torque gap {c['max_tau_gap_N_m']:.3g} N m, cost gap "
            f"{c['max_cost_gap']:.3g} {c['cost_unit']}, {c['n_disagreements']} of "
            f"{c['n_subproblems']} feasibility verdicts differ"
        )
    lines.append(TARGETS_NOTE)
    m = res["machine"]
    lines.append(
        f"machine: {m['cpu']}, {m['cores']} cores; drake {res['versions']['drake']}, "
        f"numpy {res['versions']['numpy']}"
    )
    return "\n".join(lines)


#: Printed under the table: what a target's verdict means for the exit status.
TARGETS_NOTE = (
    "targets: the figures depend on the machine and its load at the time; a MISSED target is "
    "reported, never a failure (bench exits 0 unless it cannot run)"
)


def _power_of_ten(n: int) -> str:
    """``100000`` -> ``1e5``; any other number as it is."""
    e = len(str(n)) - 1
    return f"1e{e}" if n == 10**e else str(n)
