"""Runs the pytest suite inside the project environment (see bringup/bootstrap.py).

With no arguments, the whole suite in two phases: the tests without the ``integration`` mark
(cores, in-process harnesses) spread over one pytest-xdist worker per core (at most two), then
the integration tests (real node processes, some paced in real time) one at a time, as they
would run alone. With arguments, exactly ``pytest ARGS``."""
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bootstrap  # noqa: E402

bootstrap.enter()

BASE = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider"]
NO_TESTS = 5                            # pytest's exit code when a selection is empty
MAX_WORKERS = 2


def _phase(args: list[str]) -> int:
    rc = subprocess.call(BASE + args, cwd=bootstrap.REPO)
    return 0 if rc == NO_TESTS else rc


def main() -> int:
    if sys.argv[1:]:
        return subprocess.call(BASE + sys.argv[1:])
    workers = max(1, min(MAX_WORKERS, os.cpu_count() or 1))
    unit = _phase(["-n", str(workers), "-m", "not integration", "tests"])
    integration = _phase(["-m", "integration", "tests"])
    return unit or integration


if __name__ == "__main__":
    sys.exit(main())
