"""Scene generator: a moving checkerboard or texture, one pixel per pixel clock, as a camera
would deliver it.

It follows :mod:`harris_fpga.scene_model` step for step (that module defines the scene, its
motion and every constant); the widths here are that module's:

========  ============================================  ==============  ======================
register  what                                          shape           why it cannot overflow
========  ============================================  ==============  ======================
p, q      the turn's cosine and sine, times the scale   s18, 16 frac.   the orbit stays within
                                                                        ±P_MAX, ±Q_MAX < 2**17
a, b      ``p >> 4``, ``q >> 4``: the steps             s14, 12 frac.   ±4 116 < 2**13
pan_u/v   the texel the scene turns about               u24, 12 frac.   modulo 2**24
h_u/v     ``pan_u − (a << sx)``, ``pan_v + (b << sx)``  u24             modulo 2**24
u0, v0    ``h_u − (b << sy)``, ``h_v − (a << sy)``      u24             modulo 2**24
u, v      the pixel's texel                             u24             modulo 2**24
lu, lv    the next line's first texel                   u24             modulo 2**24
h         the cell's 16 scrambled bits                  u16             modulo 2**16
du, dv    distance from the cell's edge                 u5              0 to 31
total     ``du + dv``                                   u6              0 to 62
========  ============================================  ==============  ======================

Every coordinate is taken modulo 2**24 on purpose: both patterns repeat every 2**12 texels, so
a wrapped sum draws what the exact one would. ``p`` and ``q`` are the only values that must
not wrap; the orbit's extremes are measured by walking it (``tests/test_scene_model.py``) and
the gateware is run from the frames that reach them (``tests/gateware/test_scene.py``).
"""

from amaranth.hdl import Cat, Module, Mux, Signal, signed, unsigned
from amaranth.lib import data, stream, wiring
from amaranth.lib.wiring import In, Out

from .. import scene_model as sm
from ..video_modes import VideoMode
from .layouts import Pixel
from .video_timing import timing_layout

__all__ = ["SYNC_LAYOUT", "SceneGenerator"]

#: The levels a video PHY needs beside each pixel.
SYNC_LAYOUT = data.StructLayout({"de": 1, "hsync": 1, "vsync": 1})

# Clocks from a frame's last active pixel to the load of the next frame's first texel: the
# motion (p, then q), the two subtractions of u0, the load.
_SETUP = 4


class SceneGenerator(wiring.Component):
    """The moving scene of :mod:`harris_fpga.scene_model`, drawn at the timing of ``mode``.

    Driven by a :class:`~.video_timing.VideoTimingGenerator` (its ``o`` on ``timing``, both
    reset together: the timing's first clock is a frame's first pixel), it gives each active
    pixel on ``o`` in the detector's :class:`~.layouts.Pixel` stream, framed by ``eol`` and
    ``eof``, with the pixel's sync levels on ``video``: what a camera gives, and what a camera
    can later give in its place. The texel of each pixel is found by adding: a line's first
    texel is the line before's plus ``(b, a)``, each pixel's the pixel before's plus
    ``(a, −b)``; a frame's first comes from its motion by two shifts and two subtractions in
    the blanking after the frame before.

    Like a camera it cannot wait: ``o.valid`` is high for one clock per pixel, and
    ``o.ready`` is not looked at. The consumer must take every pixel as it comes.

    Parameters
    ----------
    mode : VideoMode
        The timing; between the last active pixel of a frame and the next frame's first it
        needs at least four clocks of blanking.
    first_frame : int
        The motion after reset, numbered as :func:`harris_fpga.scene_model.motion` numbers it.

    Attributes
    ----------
    timing : In(timing_layout(mode))
        The timing generator's output.
    pattern : In(1)
        Which of :data:`~harris_fpga.scene_model.PATTERNS` to draw (0: checkerboard,
        1: texture), sampled on each frame's first pixel.
    freeze : In(1)
        Sampled on each frame's first pixel: set, the next frame keeps this one's motion.
    o : Out(stream.Signature(Pixel))
        The pixels of the active area, :attr:`latency` clocks after their timing.
    video : Out(SYNC_LAYOUT)
        ``de``, ``hsync`` and ``vsync`` of the pixel on ``o`` (``o.valid`` is ``de``).

    Raises
    ------
    TypeError
        If ``mode`` is not a VideoMode or ``first_frame`` not an integer.
    ValueError
        If ``first_frame`` is negative or the mode's blanking too short.
    """

    def __init__(self, mode, *, first_frame=0):
        if not isinstance(mode, VideoMode):
            raise TypeError(f"Mode must be a VideoMode, not {mode!r}")
        if not isinstance(first_frame, int) or isinstance(first_frame, bool):
            raise TypeError(f"First frame must be an integer, not {first_frame!r}")
        if first_frame < 0:
            raise ValueError(f"First frame must be at least 0, not {first_frame!r}")
        # From the last active pixel to the next frame's first: the rest of the last line
        # and the vertical blanking.
        gap = (mode.v_total - mode.height + 1) * mode.h_total - mode.width + 1
        if gap <= _SETUP:
            raise ValueError(f"Mode {mode.name!r} has {gap - 1} clocks of blanking after a "
                             f"frame; the scene needs at least {_SETUP}")
        self._mode = mode
        self._first_frame = first_frame
        super().__init__({
            "timing": In(timing_layout(mode)),
            "pattern": In(1),
            "freeze": In(1),
            "o": Out(stream.Signature(Pixel)),
            "video": Out(SYNC_LAYOUT),
        })

    @property
    def mode(self):
        """The video mode drawn at."""
        return self._mode

    @property
    def first_frame(self):
        """The motion after reset."""
        return self._first_frame

    @property
    def latency(self):
        """Clocks from a pixel's timing to the pixel on ``o``: the texel, the hash's first
        half, its second, the level.
        """
        return 4

    def elaborate(self, platform):
        m = Module()
        mode, t = self._mode, self.timing
        state = sm.motion(self._first_frame)
        start = sm.affine(state, mode.width, mode.height)
        sx, sy = sm.centre_shifts(mode.width, mode.height)
        drop = sm.MOTION_FRAC_BITS - sm.FRAC_BITS
        coord = unsigned(sm.COORD_BITS)

        # The controls, as they were on the frame's first pixel.
        pattern = Signal()
        freeze = Signal()
        with m.If(t.frame_start):
            m.d.sync += [pattern.eq(self.pattern), freeze.eq(self.freeze)]

        last = t.de & (t.x == mode.width - 1)
        eof = last & (t.y == mode.height - 1)

        # The motion, stepped after the frame's last pixel has taken its texel: p on that
        # clock, q on the next from the new p (the model's order), the pan with p.
        p = Signal(signed(sm.MOTION_BITS), init=state.p)
        q = Signal(signed(sm.MOTION_BITS), init=state.q)
        pan_u = Signal(coord, init=state.pan_u)
        pan_v = Signal(coord, init=state.pan_v)
        step = Signal()
        s1, s2 = sm.SHEAR_SHIFTS
        m.d.sync += step.eq(eof & ~freeze)
        with m.If(eof & ~freeze):
            m.d.sync += [p.eq(p - (q >> s1)), pan_u.eq(pan_u + sm.PAN_STEP[0]),
                         pan_v.eq(pan_v + sm.PAN_STEP[1])]
        with m.If(step):
            m.d.sync += q.eq(q + (p >> s2))
        a = Signal(signed(sm.STEP_BITS))
        b = Signal(signed(sm.STEP_BITS))
        m.d.comb += [a.eq(p >> drop), b.eq(q >> drop)]

        # The frame's first texel, one subtraction a clock, always following the motion; it
        # has settled two clocks after q (and two after a reset, long before it is loaded,
        # so like the other datapath registers it needs no reset).
        h_u = Signal(coord, init=(state.pan_u - (start.a << sx)) % (1 << sm.COORD_BITS),
                     reset_less=True)
        h_v = Signal(coord, init=(state.pan_v + (start.b << sx)) % (1 << sm.COORD_BITS),
                     reset_less=True)
        u0 = Signal(coord, init=start.u0, reset_less=True)
        v0 = Signal(coord, init=start.v0, reset_less=True)
        m.d.sync += [h_u.eq(pan_u - (a << sx)), h_v.eq(pan_v + (b << sx)),
                     u0.eq(h_u - (b << sy)), v0.eq(h_v - (a << sy))]
        load = Signal()
        delays = [eof]
        for _ in range(_SETUP):
            delays.append(Signal())
            m.d.sync += delays[-1].eq(delays[-2])
        m.d.comb += load.eq(delays[-1])

        # The texel of each pixel by adding; the line's first from lu, loaded for the frame in
        # its blanking (at reset, with the first frame's).
        u, v = Signal(coord, reset_less=True), Signal(coord, reset_less=True)
        lu = Signal(coord, init=start.u0)
        lv = Signal(coord, init=start.v0)
        with m.If(t.line_start):
            m.d.sync += [u.eq(lu), v.eq(lv), lu.eq(lu + b), lv.eq(lv + a)]
        with m.Else():
            m.d.sync += [u.eq(u + a), v.eq(v - b)]
        with m.If(load):
            m.d.sync += [lu.eq(u0), lv.eq(v0)]

        # The hash's XOR-shifts, the distances from the cell's edges, the checkerboard's bit.
        f, c, e = sm.FRAC_BITS, sm.CELL_BITS, sm.EDGE_FRAC_BITS
        cells = Cat(u[f + c:], v[f + c:])
        shifted = Signal(16)
        m.d.comb += shifted.eq(cells ^ (cells << 7))
        mixed = Signal(16, reset_less=True)
        du = Signal(c + e - 1, reset_less=True)
        dv = Signal(c + e - 1, reset_less=True)
        light = Signal(reset_less=True)
        m.d.sync += [mixed.eq(shifted ^ (shifted >> 9)),
                     du.eq(_edge_distance(u[f - e:f + c])),
                     dv.eq(_edge_distance(v[f - e:f + c])),
                     light.eq(u[f + sm.SQUARE_BITS] ^ v[f + sm.SQUARE_BITS])]

        # The hash's carry (×33) and last XOR-shift; the diamond's sum.
        carried = Signal(16)
        m.d.comb += carried.eq(mixed + (mixed << 5))
        h = Signal(16, reset_less=True)
        du2, dv2 = Signal.like(du), Signal.like(dv)
        total = Signal(c + e, reset_less=True)
        light2 = Signal(reset_less=True)
        m.d.sync += [h.eq(carried ^ (carried >> 7)), du2.eq(du), dv2.eq(dv), total.eq(du + dv),
                     light2.eq(light)]

        # The level.
        threshold = 8 + h[4:8]
        half = (1 << (c + e - 1)) - 1
        inside = Mux(h[3], (du2 >= threshold) & (dv2 >= threshold), total >= threshold + half)
        level = Mux(inside, h[8:16], h[0:8])
        checker = Mux(light2, sm.LEVELS[1], sm.LEVELS[0])

        # The framing and the sync levels, delayed to the level's clock.
        framing = Cat(t.de, last, eof, t.hsync, t.vsync)
        for _ in range(self.latency - 1):
            delayed = Signal.like(framing)
            m.d.sync += delayed.eq(framing)
            framing = delayed
        gray = Signal(8, reset_less=True)
        m.d.comb += self.o.payload.data.eq(gray)
        m.d.sync += [
            gray.eq(Mux(pattern, level, checker)),
            Cat(self.o.valid, self.o.payload.eol, self.o.payload.eof,
                self.video.hsync, self.video.vsync).eq(framing),
            self.video.de.eq(framing[0]),
        ]
        return m


def _edge_distance(local):
    """How far inside its cell a position lies: its low bits, folded by XOR with its top bit
    (:func:`harris_fpga.scene_model._edge_distance`).
    """
    top = len(local) - 1
    return local[:top] ^ local[top].replicate(top)
