"""The one way every long-running node starts, spins and stops (the Jazzy idiom)."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def spin_node(make: Callable[[], Node], name: str, argv: list[str] | None = None) -> int:
    """Create the node, spin it on a single-threaded executor until SIGINT or SIGTERM, and
    shut down; 0 on a normal stop, 2 (with the reason on stderr) when it cannot start."""
    rclpy.init(args=argv)
    node = None
    try:
        node = make()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
