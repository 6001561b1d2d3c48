"""Wall-clock measurement: the median of repeated runs."""

import statistics
import time

__all__ = ["median_seconds"]


def median_seconds(fn, repeats):
    """Call ``fn()`` ``repeats`` times and time each call.

    The median, not the mean or the minimum, is reported: it is robust to the occasional run
    slowed by other work on the machine, and it is what a user running once should expect.

    Returns
    -------
    median : float
        Seconds.
    samples : list of float
        Every run's seconds, in order.
    last : object
        What the last call returned.
    """
    if not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, not {repeats!r}")
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        last = fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples), samples, last
