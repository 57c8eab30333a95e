"""hopper_control."""
