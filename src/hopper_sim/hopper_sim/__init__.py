"""hopper_sim."""
