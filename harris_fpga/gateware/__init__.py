"""The detector's core: one :class:`~amaranth.lib.wiring.Component` per pipeline stage, the
stream primitives joining them (:mod:`.stream`), and :class:`~.core.HarrisDetector`, the
pipeline; and the parts of a DVI output up to its symbols, :mod:`.video_timing` and
:mod:`.tmds`. Nothing here knows of boards, platforms or host software; the board link around
the core is :mod:`harris_fpga.serial`.
"""
