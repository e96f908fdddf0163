"""Design sweeps: many mechanisms x trajectories, their metrics, on Dask.

* :mod:`~rrr_drake.sweep.spec`: the TOML spec, its validation and its designs;
* :mod:`~rrr_drake.sweep.metrics`: one design's result rows (screw metrics, workspace, Drake);
* :mod:`~rrr_drake.sweep.store`: Parquet parts, merge and resume;
* :mod:`~rrr_drake.sweep.run`: the Dask execution (local cluster or a scheduler address);
* :mod:`~rrr_drake.sweep.summary`: the best designs by each metric and the Pareto plot.
"""

from rrr_drake.sweep.run import SweepOutcome, run_sweep, sweep_rows
from rrr_drake.sweep.spec import Design, SweepSpec, designs, load_spec, parse_spec
from rrr_drake.sweep.store import UNITS, read_results

__all__ = [
    "UNITS",
    "Design",
    "SweepOutcome",
    "SweepSpec",
    "designs",
    "load_spec",
    "parse_spec",
    "read_results",
    "run_sweep",
    "sweep_rows",
]
