"""The only place that knows ROS message types: message <-> numpy conversion, recordings."""
