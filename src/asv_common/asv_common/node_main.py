"""The Jazzy main() shape, shared by every node module."""
from __future__ import annotations

from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(factory: Callable[[], "rclpy.node.Node"], args=None) -> None:
    """rclpy.init, build the node, spin; Ctrl-C and external shutdown end quietly; always clean up."""
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
