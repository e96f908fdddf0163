"""Report section: workspace conditioning, and capability maps 3-RRR against 4-RRR."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rrr_drake.document import Figure, Section, Table, figure_png
from rrr_drake.mechanism import Mechanism
from rrr_drake.report.common import fmt, pyplot

#: Half width of the conditioning map, m: the presets reach about 0.2 m from the centre.
CONDITIONING_HALF_WIDTH = 0.2


@dataclass(frozen=True)
class MapGrid:
    """One scalar map over a grid of platform positions (NaN where unreachable).

    Attributes:
        xs, ys: grid axes, m.
        values: shape (len(ys), len(xs)), in the unit the figure states.
    """

    xs: np.ndarray
    ys: np.ndarray
    values: np.ndarray


def draw_maps(axes: list, maps: Mapping[str, MapGrid]) -> list:
    """One map per axes, all on the colour scale of their common finite range; the meshes."""
    finite = [m.values[np.isfinite(m.values)] for m in maps.values()]
    finite = [v for v in finite if v.size]
    vmin = min(float(v.min()) for v in finite) if finite else 0.0
    vmax = max(float(v.max()) for v in finite) if finite else 1.0
    meshes = []
    for ax, (title, m) in zip(axes, maps.items()):
        meshes.append(ax.pcolormesh(m.xs * 1e3, m.ys * 1e3, m.values, vmin=vmin, vmax=vmax,
                                    cmap="viridis", shading="auto"))  # fmt: skip
        ax.set_title(title)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal")
    return meshes


def capability_figure(
    maps: Mapping[str, MapGrid], *, name: str, quantity: str, unit: str, caption: str
) -> Figure:
    """Maps side by side (e.g. 3-RRR and 4-RRR) on one colour scale, with a shared colour bar.

    Args:
        maps: panel title -> its map.
        name: the PNG's file name.
        quantity, unit: what the colour shows, for the colour bar's label.
        caption: the figure's caption.
    """
    fig, axes = pyplot().subplots(1, len(maps), figsize=(5.5 * len(maps), 4.8), squeeze=False)
    meshes = draw_maps(list(axes[0]), maps)
    fig.colorbar(meshes[0], ax=list(axes[0]), shrink=0.8, label=f"{quantity} ({unit})")
    return Figure(name, figure_png(fig), caption)


def section_conditioning(
    mechs: dict[str, Mechanism], *, resolution: int, capability: list[Figure] | None = None
) -> Section:
    """log10 cond(J) maps of both presets, with the 3-RRR's singular curve, and a table.

    Args:
        capability: figures made by :func:`capability_figure`, appended when given.
    """
    from rrr_drake.workspace import conditioning_map

    plt = pyplot()
    s = Section("conditioning", "Workspace conditioning")
    maps = {
        k: conditioning_map(m, half_width=CONDITIONING_HALF_WIDTH, resolution=resolution)
        for k, m in mechs.items()
    }
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    sing = maps["3rrr"]
    rows = []
    for ax, key in zip(axes, ("3rrr", "4rrr")):
        cm = maps[key]
        im = ax.pcolormesh(cm.xs * 1e3, cm.ys * 1e3, np.log10(cm.cond), vmin=1, vmax=4,
                           cmap="viridis", shading="auto")  # fmt: skip
        ax.contour(
            sing.xs * 1e3, sing.ys * 1e3, sing.det_Jx, levels=[0.0], colors="red", linewidths=1.2
        )
        ax.set_title(f"{key}: log10 cond(J), phi = 0 (red: 3-RRR det J_x = 0)", fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal")
        fig.colorbar(im, ax=ax, shrink=0.8, label="log10 cond(J) (1)")
        finite = np.isfinite(cm.cond)
        rows.append(
            [
                key,
                fmt(np.nanmin(cm.cond)),
                fmt(np.nanmedian(cm.cond)),
                fmt(np.nanmax(cm.cond)),
                fmt(np.nanmin(cm.sigma_min_Jx)),
                f"{100 * finite.mean():.1f} %",
            ]
        )
    s.blocks.append(
        Figure(
            "conditioning_map.png",
            figure_png(fig),
            "Condition number of J over the workspace at phi = 0 (same colour scale on both); "
            "the red curves are the parallel singularities of the 3-RRR (det J_x = 0).",
        )
    )
    s.blocks.append(
        Table(
            ["mechanism", "min cond(J)", "median", "max", "min sigma_min(J_x)", "reachable"],
            rows,
            caption="Over the map grid. The 4-RRR's J_x keeps full rank where the 3-RRR's drops: "
            "its smallest singular value stays away from zero.",
        )
    )
    s.blocks.extend(capability or [])
    return s
