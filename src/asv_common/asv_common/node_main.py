"""The Jazzy main() shape, shared by every node module."""
from __future__ import annotations

import signal
import threading
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException

from .process import exit_now

_STOPPING = threading.Event()
"""Set by the first SIGINT (Ctrl-C, or ``ros2 launch`` stopping the node)."""


def _note_sigint() -> None:
    """Make SIGINT set ``_STOPPING`` before it raises KeyboardInterrupt as before.

    Installed before ``rclpy.init``: rclpy's own handler chains to it. The KeyboardInterrupt can
    land inside rclpy's C++ take, in the message's Python conversion; pybind11 then reports it as
    ``RuntimeError: Unable to convert call argument '0' ...`` while rclpy's deferred thread has not
    yet shut the context down, so ``rclpy.ok()`` alone cannot tell that race from a real error."""
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):
        return      # SIGINT ignored or default: no KeyboardInterrupt can land in a take

    def handler(signum, frame):
        _STOPPING.set()
        previous(signum, frame)

    signal.signal(signal.SIGINT, handler)


def _stopping() -> bool:
    return _STOPPING.is_set() or not rclpy.ok()


EVENTS_SPIN_S = 0.5
"""How long one ``spin_once`` of the EventsExecutor waits for work (an idle node wakes this often)."""


def lockstep_executor(context=None) -> "rclpy.executors.Executor":
    """rclpy's EventsExecutor (``rclpy.experimental``): callbacks are dispatched from C++ instead of
    a wait set rebuilt in Python for every callback. For a lockstep mission it cuts the nodes' CPU
    by about a fifth, with the same mission to the last bit (every message a lockstep node sees is
    fixed by the barriers, not by the executor). Lockstep only: there the node's periodic work runs
    from barriers, not from rclpy timers on a simulated clock. Spin it with :func:`spin`."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def is_events_executor(executor) -> bool:
    return type(executor).__name__ == "EventsExecutor"


def spin(executor, stop: Callable[[], bool] = lambda: not rclpy.ok()) -> None:
    """``executor.spin()``, except for the EventsExecutor, which rclpy 7.1 spins at 100 % of a core
    even with nothing to do: it is spun one callback at a time, each wait bounded by EVENTS_SPIN_S."""
    if not is_events_executor(executor):
        executor.spin()
        return
    while not stop():
        executor.spin_once(timeout_sec=EVENTS_SPIN_S)


def run_node(factory: Callable[[], "rclpy.node.Node"], args=None, *,
             executor_factory: Callable[[], "rclpy.executors.Executor"] | None = None,
             exit_when_done: bool = False) -> None:
    """rclpy.init, build the node, spin; Ctrl-C and external shutdown end quietly; always clean up.

    ``executor_factory`` (e.g. ``lambda: MultiThreadedExecutor(num_threads=4)``) spins the node in
    that executor instead of the default one: rclpy's single-threaded executor, or for a node in
    lockstep time (its ``lockstep`` attribute true) :func:`lockstep_executor`.

    ``exit_when_done``: after a clean end (the node destroyed, rclpy shut down) the process exits
    with 0 at once (:func:`exit_now`), for nodes whose destroy_node leaves nothing to write (not the
    recorder's bag, not the rerun viewer's stream). A failure still raises as before."""
    if threading.current_thread() is threading.main_thread():
        _note_sigint()
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        node = factory()
        if executor_factory is None and getattr(node, "lockstep", False):
            executor_factory = lockstep_executor
        if executor_factory is None:
            rclpy.spin(node)
        else:
            executor = executor_factory()
            executor.add_node(node)
            spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if not _stopping():
            raise
        # Ctrl-C landing in a take ("Unable to convert call argument", see _note_sigint): the
        # node was being stopped anyway, so it ends as cleanly as after KeyboardInterrupt
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            try:
                node.destroy_node()
            except RuntimeError:
                if not _stopping():
                    raise
                # the same race in the teardown after Ctrl-C's context shutdown (the recorder's bag
                # is closed before its entities go): nothing is left to clean up
        rclpy.try_shutdown()
    if exit_when_done:
        exit_now(0)
