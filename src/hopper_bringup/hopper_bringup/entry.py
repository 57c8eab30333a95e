"""The console scripts of hopper_bringup (bringup, composed, record, analyze_bag, drop_test,
identify, live_view, replanner): each its module's ``main`` under the Ctrl-C guard of
:mod:`hopper_description.console` (the heavy imports happen inside it)."""

from hopper_description.console import entry_points

globals().update(
    entry_points(
        {
            "bringup": "hopper_bringup.bringup:main",
            "composed": "hopper_bringup.composed:main",
            "record": "hopper_bringup.record:main",
            "analyze_bag": "hopper_bringup.analyze_bag:main",
            "drop_test": "hopper_bringup.drop_test:main",
            "identify": "hopper_bringup.identify:main",
            "live_view": "hopper_bringup.live_view:main",
            "replanner": "hopper_bringup.replanner:main",
        }
    )
)
