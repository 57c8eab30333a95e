"""The console scripts of hopper_planning (optimize, reproduce, playback, study): each its module's
``main`` under the Ctrl-C guard of :mod:`hopper_description.console` (the heavy imports happen
inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "optimize": "hopper_planning.optimize:main",
            "reproduce": "hopper_planning.reproduce:main",
            "playback": "hopper_planning.playback:main",
            "study": "hopper_planning.study:main",
        }
    )
)
