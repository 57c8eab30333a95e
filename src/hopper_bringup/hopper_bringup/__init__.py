"""hopper_bringup."""
