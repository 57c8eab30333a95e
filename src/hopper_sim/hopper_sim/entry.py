"""The console scripts of hopper_sim (sim_node, simulate): each its module's ``main`` under the
Ctrl-C guard of :mod:`hopper_description.console` (the heavy imports happen inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "sim_node": "hopper_sim.sim_node:main",
            "simulate": "hopper_sim.simulate:main",
        }
    )
)
