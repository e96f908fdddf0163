"""The Meshcat replay of a run: one self-contained HTML page that plays offline."""

from __future__ import annotations

import html as _html
import logging
import math
import re
from contextlib import contextmanager

import numpy as np

from rrr_drake.description.mechanism import Mechanism
from rrr_drake.errors import SimulationError
from rrr_drake.simulation.log import SimulationResult

#: Playback of the HTML animation: at least this long (s), at this frame rate; a run shorter
#: than that plays slowed down (the paper's 0.04 s move plays 100 times slower).
HTML_MIN_PLAYBACK = 4.0
HTML_FPS = 30.0
#: Line colours of the planned and simulated platform paths (RGBA).
_PLAN_RGBA = (0.95, 0.45, 0.05, 1.0)
_SIM_RGBA = (0.1, 0.35, 0.9, 1.0)
#: Height of the drawn paths above the plane of motion, m: above every visual of the model
#: (bars and pivots are at most 12 mm thick, centred on z = 0), so the platform disc does not
#: hide them.
PATH_LIFT = 0.02


def replay_stride(steps: int, duration: float) -> int:
    """Keep every this-many-th state of a run of ``steps`` steps for a replay (the frames)."""
    slowdown = max(1.0, HTML_MIN_PLAYBACK / max(duration, 1e-12))
    frames = max(2, int(math.ceil(duration * slowdown * HTML_FPS)) + 1)
    return max(1, steps // frames)


class _DropMeshcatListening(logging.Filter):
    """Drops Drake's "Meshcat listening for connections at ..." record."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "Meshcat listening" not in record.getMessage()


@contextmanager
def quiet_meshcat():
    """Drake logs "Meshcat listening for connections at http://localhost:..." at INFO when a
    Meshcat starts; the replay is recorded offline and written as a file, so that line (and
    only that one) is dropped from the "drake" logger while the recorder starts."""
    log = logging.getLogger("drake")
    drop = _DropMeshcatListening()
    log.addFilter(drop)
    try:
        yield
    finally:
        log.removeFilter(drop)


def page_title(result: SimulationResult) -> str:
    """mechanism, trajectory and controller of the run."""
    return f"rrr_drake replay: {result.mechanism}, {result.trajectory}, {result.controller}"


def export_html(mech: Mechanism, result: SimulationResult) -> tuple[str, float]:
    """A Meshcat recording of the run as one self-contained HTML page, and its slow-down.

    The logged states (:attr:`SimulationResult.replay`) are replayed through a
    MeshcatVisualizer (Meshcat listens on localhost only, and only while the page is
    recorded) into an animation whose clock is ``slowdown * t``, with the planned path of O'
    in orange and the simulated path in blue drawn :data:`PATH_LIFT` above the plane, and
    exported with ``Meshcat.StaticHtml()``. The page's title names the mechanism, the
    trajectory and the controller.
    """
    from pydrake.geometry import (
        Meshcat,
        MeshcatParams,
        MeshcatVisualizer,
        MeshcatVisualizerParams,
        Rgba,
    )
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from rrr_drake.dynamics.drives import has_drives
    from rrr_drake.reference.drake_model import add_mechanism_to_plant
    from rrr_drake.simulation.drives import add_drive_bodies

    rp = result.replay
    if rp.t.shape[0] < 1:
        raise SimulationError("export_html: the run logged no rows")
    duration = max(float(rp.t[-1] - rp.t[0]), 1e-12)
    slowdown = max(1.0, HTML_MIN_PLAYBACK / duration)
    with quiet_meshcat():
        meshcat = Meshcat(MeshcatParams(host="localhost"))
    try:
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(
            MultibodyPlantConfig(time_step=result.time_step), builder
        )
        if has_drives(mech):  # the run's plant: rotors on their own joints
            add_drive_bodies(plant, mech)
        else:
            add_mechanism_to_plant(plant, mech)
        plant.Finalize()
        vis = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1.0 / HTML_FPS)
        )
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(context)
        vc = vis.GetMyContextFromRoot(context)
        # Look down on the mechanism from the front, close enough that it fills the view.
        reach = float(np.max(np.linalg.norm(mech.base, axis=1)) + np.max(mech.l1))
        meshcat.SetCameraPose(
            camera_in_world=[0.0, -1.1 * reach, 1.6 * reach], target_in_world=[0.0, 0.0, 0.0]
        )
        for name, x, rgba, width in (
            ("plan", rp.x_ref, _PLAN_RGBA, 4.0),
            ("simulated", rp.x, _SIM_RGBA, 3.0),
        ):
            pts = np.vstack((x[:, 0], x[:, 1], np.full(len(x), PATH_LIFT)))
            meshcat.SetLine(f"/paths/{name}", pts, width, Rgba(*rgba))
        n_frames = max(2, int(math.ceil(duration * slowdown * HTML_FPS)) + 1)
        t_play = np.linspace(0.0, duration, n_frames)
        rows = np.searchsorted(rp.t - rp.t[0], t_play - 1e-12).clip(0, rp.t.shape[0] - 1)
        vis.StartRecording(set_transforms_while_recording=False)
        for k, tk in zip(rows, t_play):
            context.SetTime(tk * slowdown)
            plant.SetPositions(pc, rp.q[k])
            vis.ForcedPublish(vc)
        vis.StopRecording()
        vis.PublishRecording()
        page = meshcat.StaticHtml()
    finally:
        del meshcat
    title = f"<title>{_html.escape(page_title(result))}</title>"
    page, count = re.subn(r"<title>.*?</title>", title, page, count=1, flags=re.S)
    if count == 0:
        page = page.replace("<head>", "<head>\n" + title, 1)
    return page, slowdown


def external_urls(html: str) -> list[str]:
    """http(s) URLs the page would load: script/link/img sources, ES imports and fetches.

    URLs inside the inlined JavaScript that are only documentation or VR-mode assets (never
    loaded by playback) are not sources and are not listed.
    """
    pats = (
        r"<script[^>]*\bsrc\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"<link[^>]*\bhref\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"<img[^>]*\bsrc\s*=\s*[\"']?(https?://[^\"'\s>]+)",
        r"\bimport\s*(?:\(|[^;]*?\bfrom\s*)[\"'](https?://[^\"']+)",
        r"\bfetch\(\s*[\"'](https?://[^\"']+)",
        r"url\(\s*[\"']?(https?://[^\"')]+)",
    )
    found: list[str] = []
    for p in pats:
        found += re.findall(p, html, flags=re.IGNORECASE)
    return sorted(set(found))
