"""One file per rclpy node, each a thin adapter over the layers."""
