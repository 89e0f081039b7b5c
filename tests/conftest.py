"""Shared fixtures: a private ROS_DOMAIN_ID per test, an rclpy context on it, node processes."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bringup"))
sys.path.insert(0, str(REPO / "tests"))

from asv_bringup.domain import acquire_domain  # noqa: E402

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID no other run on this machine uses, held for the test."""
    lease = acquire_domain()
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros(domain_id):
    """An initialised rclpy context on the test's domain and a helper to make test nodes."""
    from rostest_helpers import RosHarness
    h = RosHarness(domain_id)
    try:
        yield h
    finally:
        h.close()
