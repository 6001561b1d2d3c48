"""Frame rates that a clock frequency gives, with and without standard video blanking.

Blanking totals are the standard timings of each mode at 60 Hz: CEA-861 / VESA DMT 640×480
(800×525 total), VESA DMT 800×600 (1056×628) and CEA-861 1080p (2200×1125).
"""

__all__ = ["VIDEO_MODES", "frame_rates"]

#: ``(width, height) -> (total width, total height, standard)``.
VIDEO_MODES = {
    (640, 480): (800, 525, "CEA-861 / VESA DMT 640×480@60"),
    (800, 600): (1056, 628, "VESA DMT 800×600@60"),
    (1920, 1080): (2200, 1125, "CEA-861 1080p60"),
}


def frame_rates(fmax_mhz, max_width, throughput):
    """Frames per second at ``fmax_mhz`` for every mode in :data:`VIDEO_MODES`.

    Zero blanking: the pixels arrive back to back, so one frame takes the cycles measured for
    that frame size (its pixels plus the core's latency, during which it does not accept the
    next frame). Standard blanking: one frame takes the mode's total pixels, and the core's
    latency must fit in the blanking after the last active pixel (the rest of the last line
    and the vertical blanking lines), which is checked against the measured latency.

    Parameters
    ----------
    fmax_mhz : float
        Clock frequency.
    max_width : int
        Longest line the build holds; wider modes are reported as not supported.
    throughput : list of dict
        Rows from :func:`harris_fpga.bench.throughput.measure_throughput`; the unstalled row
        of each mode's size is used.

    Returns
    -------
    list of dict
        One per mode: ``width``, ``height``, ``standard``, ``total``, ``fits`` (line within
        ``max_width``), the simulated ``cycles`` and ``latency_cycles``,
        ``fps_zero_blanking`` (None when the size was not simulated),
        ``fps_blanking`` and ``latency_fits_blanking`` (None when not simulated).
    """
    hz = fmax_mhz * 1e6
    measured = {(r["width"], r["height"]): r for r in throughput if r["stall"] == 0}
    rows = []
    for (width, height), (htotal, vtotal, standard) in VIDEO_MODES.items():
        row = dict(width=width, height=height, standard=standard, total=[htotal, vtotal],
                   fits=width <= max_width, cycles=None, latency_cycles=None,
                   fps_zero_blanking=None, fps_blanking=None, latency_fits_blanking=None)
        if row["fits"]:
            sim = measured.get((width, height))
            if sim is not None:
                row.update(cycles=sim["cycles"], latency_cycles=sim["latency_cycles"])
                row["fps_zero_blanking"] = hz / sim["cycles"]
                blanking = (htotal - width) + (vtotal - height) * htotal
                row["latency_fits_blanking"] = sim["latency_cycles"] <= blanking
            if row["latency_fits_blanking"] is not False:
                row["fps_blanking"] = hz / (htotal * vtotal)
        rows.append(row)
    return rows
