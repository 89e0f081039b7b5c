import math

import pytest
from builtin_interfaces.msg import Time
from std_msgs.msg import Header

from asv_common.timeutil import from_sec, to_sec
from asv_common.validate import FUTURE_TOLERANCE_S, RejectCounter, age_fault, check_header, finite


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


@pytest.mark.parametrize("ahead", [-100.0, -2.0, 0.0, 0.5, 0.999, 1.001, 5.0, 1e9])
@pytest.mark.parametrize("max_age", [None, 0.0, 3.0])
def test_a_future_stamp_is_stale_not_fresh(ahead, max_age):
    """An input stamped `ahead` s after the receiver's clock: fresh only within the skew tolerance;
    beyond it stale whatever the age limit (it would otherwise stay fresh until the clock caught up)."""
    now = 100.0
    why = age_fault("odometry", now + ahead, now, max_age)
    too_old = max_age is not None and max_age > 0.0 and -ahead > max_age
    if ahead > FUTURE_TOLERANCE_S:
        assert why is not None and "future" in why and "stale" in why and "odometry" in why
    elif too_old:
        assert why is not None and "stale" in why and "future" not in why
    else:
        assert why is None
    if max_age != 0.0:                      # (check_header's max_age_s 0 means "now only")
        h = Header(frame_id="map", stamp=from_sec(now + ahead))
        assert (check_header(h, now, max_age_s=max_age) is None) == (why is None)


@pytest.mark.parametrize("stamp, expect", [(None, "no odometry yet"), (math.nan, "non-finite"), (math.inf, "non-finite")])
def test_a_missing_or_non_finite_stamp_is_never_fresh(stamp, expect):
    assert expect in age_fault("odometry", stamp, 10.0, 5.0)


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
