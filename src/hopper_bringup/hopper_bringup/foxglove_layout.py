"""The Foxglove layout of the live view, built with the Foxglove SDK's layout classes:

    python -m hopper_bringup.foxglove_layout > docs/foxglove_layout.json

A 3D panel with the robot (``/hopper/scene``) seen from the side, plots of the heights and of
the forces, the domain over time, and the latest Poincaré report.
"""

from __future__ import annotations

import json
import sys

STATE = "/hopper/state"


def layout_json() -> str:
    """The layout as JSON text (what Foxglove's "Import layout" reads)."""
    from foxglove import layouts as L

    def series(field: str, label: str) -> L.PlotSeries:
        return L.PlotSeries(value=f"{STATE}.{field}", label=label, timestamp_method="receiveTime")

    scene = L.ThreeDeePanel(
        title="hopper",
        config=L.ThreeDeeConfig(
            topics={"/hopper/scene": L.BaseRendererSceneUpdateTopicSettings(visible=True)},
            fixed_frame="world",
            follow_tf="world",
            camera_state=L.ThreeDeeCameraState(
                distance=1.6, perspective=True, phi=80.0, theta_offset=90.0, target=(0, 0, 0.35)
            ),
        ),
    )
    heights = L.PlotPanel(
        title="heights [m]",
        config=L.PlotConfig(
            paths=[series("z_b", "body z_b"), series("foot_height", "foot"), series("y", "y")]
        ),
    )
    forces = L.PlotPanel(
        title="forces [N]",
        config=L.PlotConfig(
            paths=[series("actuator_force", "motor"), series("ground_force", "ground")]
        ),
    )
    domains = L.StateTransitionsPanel(
        title="domain",
        config=L.StateTransitionsConfig(
            paths=[L.StateTransitionsSeries(value=f"{STATE}.domain_label", label="domain")]
        ),
    )
    report = L.RawMessagesPanel(
        title="Poincare report", config=L.RawMessagesConfig(topic_path="/hopper/poincare")
    )
    right = L.SplitContainer(
        direction="column",
        items=[
            L.SplitItem(content=heights),
            L.SplitItem(content=forces),
            L.SplitItem(content=domains, proportion=0.5),
            L.SplitItem(content=report),
        ],
    )
    root = L.SplitContainer(
        direction="row", items=[L.SplitItem(content=scene), L.SplitItem(content=right)]
    )
    return json.dumps(json.loads(L.Layout(content=root).to_json()), indent=1)


if __name__ == "__main__":
    sys.stdout.write(layout_json() + "\n")
