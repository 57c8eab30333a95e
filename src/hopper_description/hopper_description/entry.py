"""The console scripts of hopper_description (params): each its module's ``main`` under the
Ctrl-C guard of :mod:`hopper_description.console` (the heavy imports happen inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "params": "hopper_description.cli:main",
        }
    )
)
