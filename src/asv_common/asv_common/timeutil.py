"""Conversions between builtin_interfaces/Time and float seconds (sim time)."""
from builtin_interfaces.msg import Time


def to_sec(stamp) -> float:
    """builtin_interfaces/Time (or anything with sec/nanosec) -> float seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def from_sec(t: float) -> Time:
    """float seconds (>= 0) -> builtin_interfaces/Time."""
    if t < 0.0:
        raise ValueError(f"time must be >= 0, got {t}")
    sec = int(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def now_sec(node) -> float:
    """The node's clock (sim time when use_sim_time is set) in float seconds."""
    return node.get_clock().now().nanoseconds * 1e-9
