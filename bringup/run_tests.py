"""Runs the pytest suite inside the project environment (see bringup/bootstrap.py)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bootstrap  # noqa: E402

bootstrap.enter()

import pytest  # noqa: E402

args = sys.argv[1:] or ["tests"]
sys.exit(pytest.main(["-p", "no:cacheprovider", *args]))
