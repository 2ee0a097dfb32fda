"""ROS time and duration messages from and to numbers: the suite's one conversion.

Stamps are integer nanoseconds (a float of seconds since 1970 resolves only ~0.2 us);
durations are seconds (s) rounded to the nanosecond.
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration, Time

NANOSECONDS_PER_SECOND = 1_000_000_000


def time_from_nanoseconds(nanoseconds: int) -> Time:
    """builtin_interfaces/Time of an integer ns count (ROS time)."""
    sec, nanosec = divmod(int(nanoseconds), NANOSECONDS_PER_SECOND)
    return Time(sec=sec, nanosec=nanosec)


def duration_from_seconds(seconds: float) -> Duration:
    """builtin_interfaces/Duration of ``seconds`` (s) rounded to the nanosecond."""
    sec, nanosec = divmod(round(seconds * NANOSECONDS_PER_SECOND), NANOSECONDS_PER_SECOND)
    return Duration(sec=sec, nanosec=nanosec)


def seconds_from_duration(duration: Duration) -> float:
    """A builtin_interfaces/Duration in s."""
    return float(duration.sec + duration.nanosec / NANOSECONDS_PER_SECOND)
