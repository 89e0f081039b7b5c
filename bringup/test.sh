#!/usr/bin/env bash
# The whole test suite. Sets up what it needs first (venv, pinned packages, message build), the
# same way bringup/run_all.py does. Extra arguments go to pytest (e.g. a test file or -k EXPR).
set -euo pipefail
cd "$(dirname "$0")/.."
exec python3 bringup/run_tests.py "$@"
