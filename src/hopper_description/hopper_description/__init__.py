"""hopper_description."""
