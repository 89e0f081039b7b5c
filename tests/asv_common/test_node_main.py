"""asv_common.node_main.run_node in a real node process: Ctrl-C that lands inside a take, where
pybind11 turns the KeyboardInterrupt into a RuntimeError before rclpy has shut the context down,
ends the node cleanly; a RuntimeError with no Ctrl-C still fails the process."""
from __future__ import annotations

import subprocess
import sys

import pytest

from rostest_helpers import node_env

SCRIPT = r"""
import signal, sys
from rclpy.node import Node
from asv_common.node_main import run_node

INTERRUPTED = sys.argv[1] == "interrupted"


class Taking(Node):
    def __init__(self):
        super().__init__("taking")
        self.create_timer(0.05, self.take)

    def take(self):
        try:
            if INTERRUPTED:
                # the Python-level SIGINT handler, run where rclpy's C handler would chain to it,
                # before rclpy's deferred thread shuts the context down
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
        except KeyboardInterrupt as interrupt:
            raise RuntimeError("Unable to convert call argument '0' to Python object") from interrupt
        raise RuntimeError("a fault of the node's own")


run_node(Taking)
"""


@pytest.mark.timeout(120)
@pytest.mark.parametrize("case, clean", [
    ("interrupted", True),      # Ctrl-C inside a take: the node was being stopped, it ends cleanly
    ("fault", False),           # the same error with no Ctrl-C is a real fault and fails the process
])
def test_a_runtime_error_ends_the_node_cleanly_only_after_ctrl_c(case, clean, domain_id):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, case], env=node_env(domain_id),
                          capture_output=True, text=True, timeout=90)
    if clean:
        assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    else:
        assert proc.returncode != 0 and "a fault of the node's own" in proc.stderr, proc.stderr[-3000:]
