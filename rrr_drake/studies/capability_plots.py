"""Workspace maps as figures: cond(J), sigma_min(J_x) and the acceleration capability.

The functions take :class:`~rrr_drake.studies.capability.CapabilityMap` objects and return a
matplotlib Figure (Agg backend, no display needed), so that the report can embed them;
:func:`write_workspace_figures` writes the PNGs of ``rrr-drake workspace``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rrr_drake.io import atomic_write_bytes
from rrr_drake.studies.capability import CapabilityMap


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _extent(m: CapabilityMap) -> list[float]:
    return [1e3 * m.xs[0], 1e3 * m.xs[-1], 1e3 * m.ys[0], 1e3 * m.ys[-1]]


def _panel(
    fig, ax, m: CapabilityMap, data, title, label, *, vmin=None, vmax=None, norm=None,
    colorbar=True,
):  # fmt: skip
    im = ax.imshow(
        data, origin="lower", extent=_extent(m), vmin=vmin, vmax=vmax, norm=norm, cmap="viridis"
    )
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if colorbar:
        fig.colorbar(im, ax=ax, label=label)
    return im


def _finite_max(arrays) -> float:
    vals = [np.nanmax(a) for a in arrays if np.any(np.isfinite(a))]
    return float(max(vals)) if vals else 1.0


def maps_figure(m: CapabilityMap):
    """One mechanism: cond(J), sigma_min(J_x), capability without and with preload (2 x 2)."""
    plt = _pyplot()
    from matplotlib.colors import LogNorm

    fig, axes = plt.subplots(2, 2, figsize=(10, 8.4), constrained_layout=True)
    phi = f"phi = {m.phi:g} rad"
    cond = np.where(np.isfinite(m.cond), m.cond, np.nan)
    hi = float(np.nanmax(cond)) if np.any(np.isfinite(cond)) else 10.0
    _panel(fig, axes[0, 0], m, cond, f"{m.mechanism}: cond(J), {phi}", "cond(J) (1)",
           norm=LogNorm(vmin=1.0, vmax=max(hi, 10.0)))  # fmt: skip
    _panel(fig, axes[0, 1], m, m.sigma_min_Jx, f"{m.mechanism}: smallest singular value of J_x",
           "sigma_min(J_x) (1, unit wrench rows)")  # fmt: skip
    vmax = _finite_max([m.capability])
    _panel(fig, axes[1, 0], m, m.capability, f"{m.mechanism}: acceleration capability (at rest)",
           "a_max (m/s^2)", vmin=0.0, vmax=vmax)  # fmt: skip
    if np.any(np.isfinite(m.capability_preload)):
        _panel(fig, axes[1, 1], m, m.capability_preload,
               f"{m.mechanism}: capability with preload mu >= {m.mu_min:g} N m",
               "a_max (m/s^2)", vmin=0.0, vmax=vmax)  # fmt: skip
    else:
        axes[1, 1].set_axis_off()
        axes[1, 1].text(0.5, 0.5, "no preload: 3 chains,\nno actuation redundancy",
                        ha="center", va="center", transform=axes[1, 1].transAxes)  # fmt: skip
    return fig


def compare_figure(maps: Sequence[CapabilityMap]):
    """Capability of several mechanisms (e.g. 3-RRR against 4-RRR) on one colour scale.

    One row per mechanism, columns: without preload, with preload (blank for 3 chains).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(
        len(maps), 2, figsize=(10, 4.2 * len(maps)), constrained_layout=True, squeeze=False
    )
    vmax = _finite_max([m.capability for m in maps] + [m.capability_preload for m in maps])
    # One colour scale, so one colour bar right of all panels (a bar beside each left panel
    # would crowd the y label of the panel to its right).
    for row, m in zip(axes, maps):
        im = _panel(fig, row[0], m, m.capability,
                    f"{m.mechanism}: acceleration capability, phi = {m.phi:g} rad",
                    "", vmin=0.0, vmax=vmax, colorbar=False)  # fmt: skip
        if np.any(np.isfinite(m.capability_preload)):
            _panel(fig, row[1], m, m.capability_preload,
                   f"{m.mechanism}: with preload mu >= {m.mu_min:g} N m",
                   "", vmin=0.0, vmax=vmax, colorbar=False)  # fmt: skip
        else:
            row[1].set_axis_off()
            row[1].text(0.5, 0.5, f"{m.mechanism}: no preload (3 chains)",
                        ha="center", va="center", transform=row[1].transAxes)  # fmt: skip
    fig.colorbar(im, ax=axes, shrink=0.9, label="acceleration capability a_max (m/s^2)")
    return fig


def save_png(fig, path: str | Path) -> Path:
    """Write a figure as PNG atomically and close it."""
    from rrr_drake.document import figure_png

    atomic_write_bytes(path, figure_png(fig))
    return Path(path)


def write_workspace_figures(maps: Sequence[CapabilityMap], out: str | Path) -> list[Path]:
    """``<name>_maps.png`` per mechanism, and ``capability_compare.png`` for several."""
    out = Path(out)
    paths = [save_png(maps_figure(m), out / f"{m.mechanism}_maps.png") for m in maps]
    if len(maps) > 1:
        paths.append(save_png(compare_figure(maps), out / "capability_compare.png"))
    return paths


def capability_comparison(
    mechs: Sequence, *, half_width: float = 0.15, resolution: int = 61, phi: float = 0.0,
    mu_min: float = 0.2,
):  # fmt: skip
    """One call for a report: the capability maps of ``mechs`` (e.g. the 3-RRR and the 4-RRR
    presets) and their :func:`compare_figure` on one colour scale.

    Returns:
        (figure, maps).
    """
    from rrr_drake.studies.capability import capability_map

    maps = [
        capability_map(m, half_width=half_width, resolution=resolution, phi=phi, mu_min=mu_min)
        for m in mechs
    ]
    return compare_figure(maps), maps
