"""The console scripts of hopper_control (estimator_node, controller_node, monitor_node): each its
module's ``main`` under the Ctrl-C guard of :mod:`hopper_description.console` (the heavy imports
happen inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "estimator_node": "hopper_control.estimator_node:main",
            "controller_node": "hopper_control.controller_node:main",
            "monitor_node": "hopper_control.monitor_node:main",
        }
    )
)
