"""Running backlash figures of a run with drives: crossings, time in the gap, impact torques.

Per motor, from the per-step flank (+1, -1, 0 inside the gap) and mesh torque:

* a **crossing** is a change of the loaded flank, +1 to -1 or back (steps inside the gap in
  between do not count; leaving the gap onto the flank it left is not a crossing);
* the **time in the gap** is h times the number of steps with flank 0;
* the **impact torque** is the largest |tau_mesh| within one period 2 pi / omega of the mesh
  mode (omega = sqrt(k / J_eff), :func:`rrr_drake.simulation.gear_mesh.mesh_frequency`) after a
  contact that starts from inside the gap: the undamped collision's spring peaks a quarter period
  after contact, so a period holds the impact and its first rebound, and the steady load of a
  contact that never opened is not counted. 0 when the gap never closes onto a flank.

With motor torque limits the summary also counts, per motor, the steps at which the command
exceeded the limit and the amplifier saturated it (:meth:`BacklashSummary.add_saturation`).

Only running counters are kept (memory independent of the run's length). A direct-drive chain
(no play) has no figures: it is marked NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class BacklashSummary:
    """Per-motor running figures (arrays of n; NaN for a direct-drive chain).

    Args:
        geared: (n,) bool, which chains carry a drive.
        impact_steps: (n,) int, the impact window per chain (one mesh period in steps).
        h: the time step, s.
    """

    geared: np.ndarray
    impact_steps: np.ndarray
    h: float
    crossings: np.ndarray = field(init=False)
    gap_steps: np.ndarray = field(init=False)
    max_impact: np.ndarray = field(init=False)
    max_abs_mesh: np.ndarray = field(init=False)
    saturated_steps: np.ndarray = field(init=False)
    _last: np.ndarray = field(init=False, repr=False)
    _window: np.ndarray = field(init=False, repr=False)
    _prev: np.ndarray | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        n = self.geared.shape[0]
        self.crossings = np.zeros(n, dtype=int)
        self.gap_steps = np.zeros(n, dtype=int)
        self.max_impact = np.zeros(n)
        self.max_abs_mesh = np.zeros(n)
        self.saturated_steps = np.zeros(n, dtype=int)
        self._last = np.zeros(n)
        self._window = np.zeros(n, dtype=int)

    def add(self, flank: np.ndarray, tau_mesh: np.ndarray) -> None:
        """One step's flank and mesh torque, (n,) each."""
        g = self.geared
        loaded = flank != 0
        self.crossings += g & loaded & (self._last != 0) & (flank != self._last)
        if self._prev is not None:
            contact = g & loaded & (self._prev == 0)
            self._window[contact] = self.impact_steps[contact]
        in_window = self._window > 0
        a = np.abs(tau_mesh)
        self.max_impact[in_window] = np.maximum(self.max_impact[in_window], a[in_window])
        self._window[in_window] -= 1
        self.max_abs_mesh = np.maximum(self.max_abs_mesh, a)
        self.gap_steps += g & ~loaded
        self._last = np.where(loaded, flank, self._last)
        self._prev = np.array(flank, dtype=float)

    def add_saturation(self, saturated: np.ndarray) -> None:
        """One step's per-motor flags, True where the command exceeded its limit, (n,)."""
        self.saturated_steps += np.asarray(saturated, dtype=bool)

    def _masked(self, v) -> np.ndarray:
        return np.where(self.geared, np.asarray(v, dtype=float), math.nan)

    @property
    def crossings_per_motor(self) -> np.ndarray:
        """Flank changes per motor, (n,) (NaN for a direct drive)."""
        return self._masked(self.crossings)

    @property
    def time_in_gap(self) -> np.ndarray:
        """Seconds inside the gap per motor, (n,) (NaN for a direct drive)."""
        return self._masked(self.gap_steps * self.h)

    @property
    def impact_torque(self) -> np.ndarray:
        """Largest impact torque per motor, N m, (n,) (NaN for a direct drive)."""
        return self._masked(self.max_impact)

    @property
    def total_crossings(self) -> int:
        return int(self.crossings[self.geared].sum())
