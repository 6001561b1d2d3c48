"""Video timing generator: where in the frame each pixel clock falls, and the sync levels a
display expects there.
"""

from amaranth.hdl import Module, Mux, Signal
from amaranth.lib import data, wiring
from amaranth.lib.wiring import Out

from ..video_modes import VideoMode

__all__ = ["timing_layout", "hsync_start", "timing_levels", "VideoTimingGenerator"]


def timing_layout(mode):
    """The timing of one pixel clock in ``mode``: the names a video PHY expects.

    - ``de``: an active pixel (data enable).
    - ``hsync``, ``vsync``: the sync levels, with the mode's polarities.
    - ``x``, ``y``: the position in the line and in the frame. Active pixels have
      ``x < width`` and ``y < height``; through blanking the count goes on, up to
      ``h_total − 1`` and ``v_total − 1``.
    - ``line_start``: the first active pixel of a line (``de`` and ``x == 0``).
    - ``frame_start``: the first active pixel of a frame (``x == y == 0``).
    """
    return data.StructLayout({
        "de": 1, "hsync": 1, "vsync": 1, "line_start": 1, "frame_start": 1,
        "x": range(mode.h_total), "y": range(mode.v_total),
    })


def hsync_start(mode):
    """The ``x`` of the horizontal sync's leading edge, where the vertical sync counts its
    lines from.
    """
    return (mode.width + mode.h_front) % mode.h_total


def timing_levels(mode, x, y, sync_line):
    """The fields of :func:`timing_layout` at the position ``(x, y)``, as integers or as values
    alike; ``sync_line`` is the line as the vertical sync counts it: ``y`` from
    :func:`hsync_start` on, the line before until then.
    """
    hs_start, vs_start = hsync_start(mode), mode.height + mode.v_front
    h_active = (x >= hs_start) & (x < hs_start + mode.h_sync)
    v_active = (sync_line >= vs_start) & (sync_line < vs_start + mode.v_sync)
    return {
        "de": (x < mode.width) & (y < mode.height),
        "hsync": h_active ^ (not mode.h_positive),
        "vsync": v_active ^ (not mode.v_positive),
        "line_start": (x == 0) & (y < mode.height),
        "frame_start": (x == 0) & (y == 0),
        "x": x, "y": y,
    }


class VideoTimingGenerator(wiring.Component):
    """The timing of ``mode``, one pixel per clock of the ``sync`` domain, from the frame's
    first active pixel on, starting there after reset.

    A line is the active pixels, the front porch, the sync pulse and the back porch, in that
    order, and a frame the active lines, the front porch, the sync lines and the back porch.
    The vertical sync's edges fall on the horizontal sync's leading edge, as CEA-861 places
    them for progressive modes: its lines are counted from one hsync pulse to the next.

    The display sets the pace and nothing may stall it, so the output is a plain signal, not a
    stream. Every output is a flip-flop, decoded a clock ahead from counters that run one
    pixel in front, so that no adder or comparison lies between it and the PHY.

    Parameters
    ----------
    mode : VideoMode

    Attributes
    ----------
    o : Out(timing_layout(mode))

    Raises
    ------
    TypeError
        If ``mode`` is not a :class:`~harris_fpga.video_modes.VideoMode`.
    """

    def __init__(self, mode):
        if not isinstance(mode, VideoMode):
            raise TypeError(f"Mode must be a VideoMode, not {mode!r}")
        self._mode = mode
        super().__init__({
            "o": Out(timing_layout(mode), init=timing_levels(mode, *self._position(0))),
        })

    @property
    def mode(self):
        """The video mode generated."""
        return self._mode

    def _position(self, index):
        """``(x, y, sync line)`` of the pixel ``index`` clocks after the frame's first, where
        the sync line is the line as the vertical sync counts it (from hsync's leading edge).
        """
        mode = self._mode
        y, x = divmod(index % mode.frame_cycles, mode.h_total)
        return x, y, (y if x >= hsync_start(mode) else y - 1) % mode.v_total

    def elaborate(self, platform):
        m = Module()
        mode = self._mode

        # The position of the pixel one clock ahead, the pixel after the first at reset, while
        # the outputs start with the first.
        x0, y0, s0 = self._position(1)
        x = Signal(range(mode.h_total), init=x0)
        y = Signal(range(mode.v_total), init=y0)
        sync_line = Signal(range(mode.v_total), init=s0)

        with m.If(x == mode.h_total - 1):
            m.d.sync += [x.eq(0), y.eq(_wrap(y, mode.v_total))]
        with m.Else():
            m.d.sync += x.eq(x + 1)
        with m.If(x == (hsync_start(mode) - 1) % mode.h_total):
            m.d.sync += sync_line.eq(_wrap(sync_line, mode.v_total))

        m.d.sync += [getattr(self.o, name).eq(level)
                     for name, level in timing_levels(mode, x, y, sync_line).items()]
        return m


def _wrap(counter, total):
    """``counter + 1``, back to 0 after ``total − 1``."""
    return Mux(counter == total - 1, 0, counter + 1)
