"""Navigation and maps: occupancy grids, FMM distance fields, the human-route graph, ROS maps."""
