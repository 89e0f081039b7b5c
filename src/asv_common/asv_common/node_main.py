"""The Jazzy main() shape, shared by every node module."""
from __future__ import annotations

from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(factory: Callable[[], "rclpy.node.Node"], args=None, *,
             executor_factory: Callable[[], "rclpy.executors.Executor"] | None = None) -> None:
    """rclpy.init, build the node, spin; Ctrl-C and external shutdown end quietly; always clean up.

    ``executor_factory`` (e.g. ``lambda: MultiThreadedExecutor(num_threads=4)``) spins the node in
    that executor instead of the default single-threaded one (for service callbacks that wait)."""
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        node = factory()
        if executor_factory is None:
            rclpy.spin(node)
        else:
            executor = executor_factory()
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
        # a take racing Ctrl-C's context shutdown ("Unable to convert call argument"): the node
        # was being stopped anyway, so it ends as cleanly as after KeyboardInterrupt
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            try:
                node.destroy_node()
            except RuntimeError:
                if rclpy.ok():
                    raise
                # the same race in the teardown after Ctrl-C's context shutdown (the recorder's bag
                # is closed before its entities go): nothing is left to clean up
        rclpy.try_shutdown()
