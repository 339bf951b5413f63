"""The only place that knows ROS message types (layer 7): message <-> numpy conversion, QoS,
parameters, the nodes' base class, spinning, time sync, diagnostics, the graph observer."""
