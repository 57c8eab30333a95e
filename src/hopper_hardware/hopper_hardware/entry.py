"""The console scripts of hopper_hardware (bridge_node, hardware_emulator): each its module's
``main`` under the Ctrl-C guard of :mod:`hopper_description.console` (the heavy imports happen
inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "bridge_node": "hopper_hardware.bridge_node:main",
            "hardware_emulator": "hopper_hardware.hardware_emulator:main",
        }
    )
)
