"""Pick a ROS_DOMAIN_ID that no other run on this machine is using.

A domain is taken by holding an exclusive lock file (/tmp/asv_uav_domains/<id>.lock) for the
run's lifetime; a domain whose Fast DDS unicast discovery port (7410 + 250 * id) is already
bound on 127.0.0.1 is skipped as well, since some other participant lives there.
"""
from __future__ import annotations

import fcntl
import os
import random
import socket
from pathlib import Path

LOCK_DIR = Path("/tmp/asv_uav_domains")
DOMAIN_MIN, DOMAIN_MAX = 1, 100   # Fast DDS default port mapping is valid up to 232


def _port_free(domain: int) -> bool:
    port = 7410 + 250 * domain
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class DomainLease:
    """Holds a domain id until release() (or process exit)."""

    def __init__(self, domain_id: int, fh) -> None:
        self.domain_id = domain_id
        self._fh = fh

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "DomainLease":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def acquire_domain(preferred: int | None = None) -> DomainLease:
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    if preferred is not None:
        candidates = [preferred]
    else:
        candidates = list(range(DOMAIN_MIN, DOMAIN_MAX + 1))
        random.Random(os.getpid()).shuffle(candidates)
    for d in candidates:
        fh = open(LOCK_DIR / f"{d}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        if preferred is None and not _port_free(d):
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
            continue
        return DomainLease(d, fh)
    raise RuntimeError(f"no free ROS_DOMAIN_ID among {candidates[:5]}... (all locked or in use)")
