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


def from_ns(t_ns: int) -> Time:
    """integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    if t_ns < 0:
        raise ValueError(f"time must be >= 0, got {t_ns} ns")
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def now_sec(node) -> float:
    """The node's time in float seconds: in lockstep the sim time of the barrier it handles
    (asv_common.lockstep), else its clock (sim time when use_sim_time is set)."""
    lockstep_time = getattr(node, "lockstep_time", None)
    t = lockstep_time() if lockstep_time is not None else None
    if t is not None:
        return t
    return node.get_clock().now().nanoseconds * 1e-9
