"""Report section: workspace conditioning, and capability maps 3-RRR against 4-RRR."""

from __future__ import annotations

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.document import Figure, Section, Table, figure_png
from rrr_drake.report.common import fmt
from rrr_drake.studies.figures import pyplot

#: Half width of the conditioning map, m: the presets reach about 0.2 m from the centre.
CONDITIONING_HALF_WIDTH = 0.2


def capability_figures(mechs: dict[str, Mechanism], *, resolution: int) -> list[Figure]:
    """Acceleration-capability maps of the 3-RRR and the 4-RRR on one colour scale.

    From :func:`rrr_drake.studies.capability.capability_map` over the conditioning map's grid, drawn
    by :func:`rrr_drake.studies.capability_plots.compare_figure`.
    """
    from rrr_drake.studies.capability import capability_map
    from rrr_drake.studies.capability_plots import compare_figure

    maps = [
        capability_map(mechs[k], half_width=CONDITIONING_HALF_WIDTH, resolution=resolution)
        for k in ("3rrr", "4rrr")
    ]
    mu_min = maps[-1].mu_min
    return [
        Figure(
            "capability_3rrr_vs_4rrr.png",
            figure_png(compare_figure(maps)),
            "Acceleration capability at rest, phi = 0: the largest a such that every platform "
            "acceleration of magnitude a in the plane can be produced within the motors' torque "
            f"limits (left column), and with the preload mu >= {mu_min:g} N m required as well "
            "(right column; the 3-RRR has no actuation redundancy), both mechanisms on one colour "
            "scale "
            f"(m/s^2). Blank where unreachable or cond(J) > {maps[0].cond_limit:g}.",
        )
    ]


def section_conditioning(mechs: dict[str, Mechanism], *, resolution: int) -> Section:
    """log10 cond(J) maps of both presets, with the 3-RRR's singular curve, a table, and the
    capability maps (:func:`capability_figures`)."""
    from rrr_drake.studies.workspace import conditioning_map

    plt = pyplot()
    s = Section("conditioning", "Workspace conditioning")
    maps = {
        k: conditioning_map(m, half_width=CONDITIONING_HALF_WIDTH, resolution=resolution)
        for k, m in mechs.items()
    }
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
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
    fig.tight_layout()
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
    s.blocks.extend(capability_figures(mechs, resolution=resolution))
    return s
