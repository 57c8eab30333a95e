"""The control chain of one period, ROS-free: sample -> phase estimator -> controller ->
command, with direct data passing between the two (as ros2_control chains its controllers).

The robot interface's process calls :meth:`ControlChain.update` once per sample: no DDS hop
inside the period. The estimator and controller nodes that own the two cores still publish
their outputs (hop_state, hop_events, actuator/command) for introspection and recording.
"""

from __future__ import annotations

from .controller import Command, PlaybackController
from .estimator import EstimatorOutput, SampleEstimator


class ControlChain:
    def __init__(self, estimator: SampleEstimator, controller: PlaybackController):
        self.estimator = estimator
        self.controller = controller

    def update(
        self, t: float, pos, vel, u: float, now: float | None = None
    ) -> tuple[EstimatorOutput, Command, bool]:
        """One period: the sample at ``t`` [s] (positions [m], velocities [m/s], NaN where not
        measured; ``u`` the motor force [N] that acted), ``now`` the wall time [s]. Returns
        (estimate, command, repeated); ``repeated`` when the sample was the previous one."""
        out, repeated = self.estimator.update(t, pos, vel, u)
        if not repeated:
            for kind, _a, _b in out.events:
                if kind == "apex":  # the regulator's hop, then a pending target
                    self.controller.on_apex(out.foot_height)
        cmd = self.controller.command(
            out.time_since_touchdown,
            out.x[1],
            out.x[4],
            now,
            out.time_to_touchdown,
            stance=out.domain.stance,
        )
        return out, cmd, repeated
