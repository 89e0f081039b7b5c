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


IDLE_SCRIPT = r"""
import resource, sys, threading, time
import rclpy
from rclpy.node import Node
from asv_common.node_main import run_node

LOCKSTEP = sys.argv[1] == "lockstep"


def cpu_s():
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


class Idle(Node):
    lockstep = LOCKSTEP

    def __init__(self):
        super().__init__("idle")
        threading.Thread(target=self.watch, daemon=True).start()

    def watch(self):
        time.sleep(0.5)                      # start-up done (wall clock: nothing else runs here)
        cpu0 = cpu_s()
        time.sleep(2.0)
        print(type(self.executor).__name__, round(cpu_s() - cpu0, 3), flush=True)
        rclpy.shutdown()                     # an external shutdown ends run_node cleanly


run_node(Idle)
"""


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode, executor", [
    ("lockstep", "EventsExecutor"),          # node_main.lockstep_executor
    ("real-time", "SingleThreadedExecutor"),
])
def test_a_lockstep_node_spins_in_the_events_executor_and_idles_without_cpu(mode, executor, domain_id):
    """rclpy 7.1's EventsExecutor.spin() takes a whole core with nothing to do; run_node spins it
    one bounded wait at a time, so an idle node takes next to no CPU (2 s idle: well under 0.5 s)."""
    proc = subprocess.run([sys.executable, "-c", IDLE_SCRIPT, mode], env=node_env(domain_id),
                          capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    name, cpu = proc.stdout.split()[-2:]
    assert name == executor
    assert float(cpu) < 0.5, f"{name} took {cpu} s of CPU in 2 s idle"


EXIT_SCRIPT = r"""
import atexit, sys
import rclpy
from rclpy.node import Node
from asv_common.node_main import run_node

atexit.register(lambda: print("ATEXIT", flush=True))


class Done(Node):
    def __init__(self):
        super().__init__("done")
        self.create_timer(0.05, self.finish)

    def finish(self):
        print("LAST LINE")            # stdout is a pipe: block-buffered, flushed only at the exit
        self.get_logger().info("LAST LOG")   # rcutils, into a buffered C stream (the test's env)
        rclpy.shutdown()              # an external shutdown: the node ends cleanly


run_node(Done, exit_when_done=sys.argv[1] == "fast")
print("AFTER RUN_NODE")
"""


@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode", ["fast", "normal"])
def test_exit_when_done_ends_the_process_at_once_with_its_output_flushed(mode, domain_id):
    env = dict(node_env(domain_id), RCUTILS_LOGGING_USE_STDOUT="1", RCUTILS_LOGGING_BUFFERED_STREAM="1")
    proc = subprocess.run([sys.executable, "-c", EXIT_SCRIPT, mode], env=env,
                          capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "LAST LINE" in proc.stdout and "LAST LOG" in proc.stdout and "Traceback" not in proc.stderr
    fast = mode == "fast"
    assert ("ATEXIT" in proc.stdout) is not fast             # no interpreter teardown after a fast exit
    assert ("AFTER RUN_NODE" in proc.stdout) is not fast


FAIL_SCRIPT = r"""
from rclpy.node import Node
from asv_common.node_main import run_node


class Broken(Node):
    def __init__(self):
        super().__init__("broken")
        raise ValueError("bad parameter x")


run_node(Broken, exit_when_done=True)
"""


@pytest.mark.timeout(120)
def test_exit_when_done_still_fails_a_node_that_fails(domain_id):
    proc = subprocess.run([sys.executable, "-c", FAIL_SCRIPT], env=node_env(domain_id),
                          capture_output=True, text=True, timeout=90)
    assert proc.returncode != 0 and "bad parameter x" in proc.stderr
