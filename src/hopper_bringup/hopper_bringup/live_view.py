"""Live view node: the hopping robot in a browser, over a Foxglove WebSocket server.

Open https://app.foxglove.dev (or Foxglove desktop), "Open connection", Foxglove WebSocket,
``ws://HOST:8765``, and import the layout ``docs/foxglove_layout.json`` (3D scene, force and
height plots, the domain over time, the Poincaré report).

Subscribes (relative names):
  robot_parameters  hopper_msgs/HopperParameters  the robot drawn (transient local).
  hop_state         hopper_msgs/HopState          the estimate (``source:=ground_truth`` for the
                    simulator's true state); best effort.
  poincare          hopper_msgs/PoincareReport    transient local.
Serves (Foxglove WebSocket, JSON encoding, at most ``rate`` Hz per channel):
  /hopper/scene     foxglove.SceneUpdate: body, mover and foot boxes, both springs, the
                    ground; the body's colour and a label give the domain.
  /hopper/state     hopper.HopState: heights, velocities, forces, energy, domain (plots).
  /hopper/poincare  hopper.PoincareReport: max |lambda|, eigenvalues, apex error.
Parameters: host (127.0.0.1; 0.0.0.0 to serve other machines), port (8765; 0: any free port,
  logged), rate [Hz] (30), source (hop_state | ground_truth).
"""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from hopper_description.model import HopperModel
from hopper_msgs.msg import HopperParameters, HopState, PoincareReport
from hopper_ros.node_util import (
    declare,
    qos_best_effort,
    qos_latched,
    run_node,
    stamp_to_float,
)
from hopper_ros.ros_conversions import params_from_msg

from .live_scene import POINCARE_SCHEMA, SCENE_SCHEMA, STATE_SCHEMA, scene_update, state_record

FORCES = ("foot_height", "ground_force", "hardstop_force", "actuator_force", "energy")


class LiveViewNode(Node):
    def __init__(self, **overrides):
        super().__init__(
            "hopper_live_view",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
        )
        import foxglove  # only this node needs the server

        host = declare(self, "host", "127.0.0.1", "bind address of the WebSocket server")
        port = declare(self, "port", 8765, "WebSocket port (0: any free port)", (0, 65535))
        rate = declare(self, "rate", 30.0, "largest update rate per channel [Hz]", (1.0, 200.0))
        source = declare(self, "source", "hop_state", "state drawn", ["hop_state", "ground_truth"])
        self.model: HopperModel | None = None
        self._latest: HopState | None = None
        self._sent: HopState | None = None
        self.server = foxglove.start_server(name="hopper", host=host, port=port)
        self.port = self.server.port
        self.scene = foxglove.Channel("/hopper/scene", schema=SCENE_SCHEMA)
        self.state = foxglove.Channel("/hopper/state", schema=STATE_SCHEMA)
        self.poincare = foxglove.Channel("/hopper/poincare", schema=POINCARE_SCHEMA)
        self.create_subscription(
            HopperParameters, "robot_parameters", self.on_parameters, qos_latched()
        )
        self.create_subscription(HopState, source, self.on_state, qos_best_effort(10))
        self.create_subscription(PoincareReport, "poincare", self.on_report, qos_latched())
        # Wall-clock ticks: a lockstep graph may run faster than real time, a browser may not.
        self.create_timer(1.0 / rate, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"live view: ws://{host}:{self.port} ({source}, {rate:g} Hz)")

    def on_parameters(self, msg: HopperParameters):
        self.model = HopperModel(params_from_msg(msg))

    def on_state(self, msg: HopState):
        self._latest = msg  # drawn at the next tick: the browser gets at most `rate` Hz

    def on_tick(self):
        msg = self._latest
        if msg is None or msg is self._sent or self.model is None:
            return
        self._sent = msg
        t = stamp_to_float(msg.header.stamp)
        now = time.time_ns()
        self.scene.log(scene_update(self.model, t, msg.q, msg.domain), log_time=now)
        forces = {k: getattr(msg, k) for k in FORCES}
        rec = state_record(t, msg.hop_index, msg.domain, msg.q, msg.qd, forces)
        self.state.log(rec, log_time=now)

    def on_report(self, m: PoincareReport):
        self.poincare.log(
            {
                "hop_index": int(m.hop_index),
                "max_modulus": float(m.max_modulus),
                "estimate_valid": bool(m.estimate_valid),
                "standard_error": float(m.standard_error),
                "eigenvalues_real": list(m.eigenvalues_real),
                "eigenvalues_imag": list(m.eigenvalues_imag),
                "apex_clearance": float(m.apex_clearance),
                "target_clearance": float(m.target_clearance),
                "apex_error": float(m.apex_error),
                "peak_force": float(m.peak_force),
            },
            log_time=time.time_ns(),
        )

    def leave_safe(self):
        """Close the server (its clients see the connection end)."""
        self.server.stop()


def main(args=None):
    run_node(LiveViewNode, args)


if __name__ == "__main__":
    main()
