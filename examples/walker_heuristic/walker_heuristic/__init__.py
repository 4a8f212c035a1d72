"""A hand-written controller for walker_ros."""
