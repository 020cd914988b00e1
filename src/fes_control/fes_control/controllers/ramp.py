"""A linear ramp between two pulse widths over a set time, the open-loop primitive of 002."""


def ramp(start: float, end: float, elapsed_s: float, duration_s: float) -> float:
    """
    Return the level ``elapsed_s`` into a linear ramp from ``start`` to ``end``.

    Before the ramp (negative elapsed time) the level is ``start``; after ``duration_s`` it is
    ``end``. A zero duration is a step at time zero.
    """
    if elapsed_s <= 0.0:
        return start if duration_s > 0.0 else end
    if elapsed_s >= duration_s:
        return end
    return start + (end - start) * elapsed_s / duration_s
