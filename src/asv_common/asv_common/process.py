"""Process-level helpers with no ROS in them (a script can use them before or without rclpy)."""
from __future__ import annotations

import logging
import os
import sys
from typing import NoReturn


def exit_now(code: int = 0) -> NoReturn:
    """End the process with ``code`` without the interpreter's finalization.

    Python's teardown of a process with numpy, scipy and shapely loaded (every module's objects
    collected, the libraries' finalizers) costs 0.2-0.3 CPU-s, about a quarter of a node's start-up;
    a mission bench pays it eight times per run. Only for a process that has nothing left to
    write: logging handlers and stdio are flushed here, atexit handlers do not run, open files are
    closed by the kernel without a flush (rclpy's shutdown has flushed and closed its own logging,
    also a buffered RCUTILS_LOGGING_BUFFERED_STREAM)."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
