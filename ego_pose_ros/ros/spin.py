"""The one way every long-running node starts, spins and stops (the Jazzy idiom)."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def one_thread_each() -> None:
    """numpy's BLAS, OpenMP and OpenCV compute on one thread in this process. A node is one of
    six processes of the graph on a few cores: threads inside it only contend with the other
    nodes (and idle BLAS threads spin). A node that wants more (kinematic_node's ``threads``)
    sets its own after this."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if "cv2" in sys.modules:
        sys.modules["cv2"].setNumThreads(1)


def spin_node(make: Callable[[], Node], name: str, argv: list[str] | None = None) -> int:
    """Create the node, spin it on a single-threaded executor until SIGINT or SIGTERM, and
    shut down; 0 on a normal stop, 2 (with the reason on stderr) when it cannot start."""
    rclpy.init(args=argv)
    one_thread_each()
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
