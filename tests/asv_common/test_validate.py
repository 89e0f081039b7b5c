import math

import pytest
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from asv_common.timeutil import from_sec, to_sec
from asv_common.validate import RejectCounter, check_header, finite


@pytest.mark.parametrize("t", [0.0, 0.05, 1.999999999, 12345.678])
def test_time_round_trip(t):
    assert to_sec(from_sec(t)) == pytest.approx(t, abs=1e-9)


def test_from_sec_rejects_negative():
    with pytest.raises(ValueError):
        from_sec(-1.0)


@pytest.mark.parametrize("frame,stamp,now,max_age,expect", [
    ("map", 10.0, 10.0, 5.0, None),
    ("", 10.0, 10.0, 5.0, "empty frame_id"),
    ("odom", 10.0, 10.0, 5.0, "is not 'map'"),
    ("map", 20.0, 10.0, 5.0, "future"),
    ("map", 1.0, 10.0, 5.0, "stale"),
])
def test_check_header(frame, stamp, now, max_age, expect):
    h = Header(frame_id=frame, stamp=from_sec(stamp))
    reason = check_header(h, now, max_age_s=max_age)
    if expect is None:
        assert reason is None
    else:
        assert expect in reason


def test_finite():
    assert finite(1.0, 2, -3.5)
    assert not finite(1.0, math.nan)
    assert not finite(math.inf)


class _Log:
    def __init__(self):
        self.lines = []

    def warning(self, msg, **kw):
        self.lines.append((msg, kw))


def test_reject_counter_counts_and_throttles():
    log = _Log()
    rc = RejectCounter(log, "node", throttle_s=2.0)
    rc.reject("/a", "NaN position")
    rc.reject("/a", "NaN position")
    rc.reject("/b", "empty frame_id")
    assert rc.total == 3
    assert rc.counts[("/a", "NaN position")] == 2
    assert all(kw.get("throttle_duration_sec") == 2.0 for _, kw in log.lines)
