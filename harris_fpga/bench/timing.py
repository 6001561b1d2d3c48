"""Wall-clock measurement: medians of repeated runs, taken in turn."""

import statistics
import time

__all__ = ["Timing", "median_seconds"]


class Timing:
    """The runs of one timed call.

    Attributes
    ----------
    median : float
        Median seconds per run.
    samples : list of float
        Every run's seconds, in order.
    last : object
        What the last run returned.
    """

    def __init__(self):
        self.samples = []
        self.last = None

    @property
    def median(self):
        return statistics.median(self.samples)


def median_seconds(calls, repeats):
    """Time each of several calls ``repeats`` times, one round of all of them at a time.

    Taking the calls in turn, rather than all runs of one and then all of the next, means that
    a change in the machine's load during the measurement weighs on every call alike, so the
    ratios between them stay fair. The median, not the mean or the minimum, is reported: it is
    robust to the occasional run slowed by other work, and it is what a user running once
    should expect.

    Parameters
    ----------
    calls : dict[str, callable]
        Name -> function of no arguments.
    repeats : int

    Returns
    -------
    dict[str, Timing]
    """
    if not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, not {repeats!r}")
    timings = {name: Timing() for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            timings[name].last = call()
            timings[name].samples.append(time.perf_counter() - start)
    return timings
