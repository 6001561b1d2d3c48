"""The line buffers' memory, and the hook for a board's own.

:class:`LineMemory` is a simple dual-port memory in plain Amaranth: a write port, and a read
port whose word comes out ``latency`` enabled clocks after its address. Every synthesis tool
maps it to block RAM. Where a block RAM's own output register is needed for speed (an ECP5
DP16KD takes 5.8 ns from its clock to an unregistered output, almost a whole 150 MHz cycle,
and Yosys cannot infer that register), a fabric makes its own class with the same ports and a
longer latency (:attr:`~harris_fpga.gateware.fabric.Fabric.line_memory`); the line buffer
follows the latency it declares. The core never imports board code.

A memory wide enough to take dozens of block RAMs spans the device; :class:`RegisteredInputs`
puts a register on each of its inputs, so that the logic that picks them need not reach every
block in the same clock (the grid selection's banks, where the fabric asks for it).

What the read returns when it meets a write to the same word in the same clock differs from
one block RAM to the next; the line buffer never relies on it.
"""

from amaranth.hdl import Module, Shape, Signal
from amaranth.lib import wiring
from amaranth.lib.memory import Memory
from amaranth.lib.wiring import In, Out

from .layouts import check_shape

__all__ = ["LineMemory", "RegisteredInputs"]


class LineMemory(wiring.Component):
    """``depth`` words of ``shape``, written at ``w_addr`` when ``we``, read at ``r_addr`` on
    every enabled clock; the word read comes out on ``r_data`` :attr:`latency` enabled
    clocks later and holds between enabled clocks.

    Parameters
    ----------
    shape : ShapeLike
    depth : int
    latency : int
        1 (the block RAM's read) or more (registers after it, enabled with it).

    Attributes
    ----------
    w_addr : In(range(depth))
    w_data : In(shape)
    we : In(1)
    r_addr : In(range(depth))
    en : In(1)
        The read's enable (the write has its own, ``we``).
    r_data : Out(shape)
    """

    def __init__(self, shape, depth, *, latency=1):
        check_shape(shape)
        for name, value in (("Depth", depth), ("Latency", latency)):
            if not isinstance(value, int):
                raise TypeError(f"{name} must be an integer, not {value!r}")
            if value < 1:
                raise ValueError(f"{name} must be a positive integer, not {value!r}")
        self._shape = shape
        self._depth = depth
        self._latency = latency
        super().__init__({"w_addr": In(range(depth)), "w_data": In(shape), "we": In(1),
                          "r_addr": In(range(depth)), "en": In(1), "r_data": Out(shape)})

    @property
    def latency(self):
        """Enabled clocks from ``r_addr`` to the word on ``r_data``."""
        return self._latency

    def elaborate(self, platform):
        m = Module()
        m.submodules.mem = mem = Memory(shape=self._shape, depth=self._depth, init=[])
        wr = mem.write_port()
        rd = mem.read_port()
        m.d.comb += [
            wr.addr.eq(self.w_addr), wr.data.eq(self.w_data), wr.en.eq(self.we),
            rd.addr.eq(self.r_addr), rd.en.eq(self.en),
        ]
        word = rd.data
        for k in range(self._latency - 1):
            delayed = Signal(Shape.cast(self._shape), name=f"r_data_{k + 1}", reset_less=True)
            with m.If(self.en):
                m.d.sync += delayed.eq(word)
            word = delayed
        m.d.comb += self.r_data.eq(word)
        return m


class RegisteredInputs(LineMemory):
    """``inner``, a line memory, with its write and its read's address in flip-flops: the
    write lands a clock after it is given, and the read is made at the next enabled clock, so
    its word comes one enabled clock later than ``inner``'s.

    The word read holds every write given before its address; a write given from then until
    the read is made may be in it or not (or, to the same word in the clock before, leave it
    undefined), as a write in the clock of the address may with ``inner``.
    """

    def __init__(self, inner):
        if not isinstance(inner, LineMemory):
            raise TypeError(f"Inner memory must be a LineMemory, not {inner!r}")
        super().__init__(inner._shape, inner._depth, latency=inner.latency + 1)
        self._inner = inner

    def elaborate(self, platform):
        m = Module()
        m.submodules.inner = inner = self._inner
        w_addr = Signal.like(self.w_addr, reset_less=True)
        w_data = Signal(Shape.cast(self._shape), reset_less=True)
        r_addr = Signal.like(self.r_addr, reset_less=True)
        we = Signal()
        m.d.sync += [w_addr.eq(self.w_addr), w_data.eq(self.w_data), we.eq(self.we)]
        with m.If(self.en):
            m.d.sync += r_addr.eq(self.r_addr)
        m.d.comb += [
            inner.w_addr.eq(w_addr), inner.w_data.eq(w_data), inner.we.eq(we),
            inner.r_addr.eq(r_addr), inner.en.eq(self.en), self.r_data.eq(inner.r_data),
        ]
        return m
