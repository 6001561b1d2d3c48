"""ECP5 blocks with their own registers, for the core's multiplier and line-memory hooks.

Yosys maps an ECP5 ``*`` to a ``MULT18X18D`` with no register, and a memory to a ``DP16KD``
whose output register is off: it infers neither. At 150 MHz both are too slow that way (the
DP16KD's unregistered output alone takes most of the clock period), so the ULX3S build instantiates
them here, with the registers on, in the shapes the core's
:class:`~harris_fpga.gateware.multiplier.PipelinedMultiplier` and
:class:`~harris_fpga.gateware.line_memory.LineMemory` define, each with its latency: the
multiplier's two clocks, as the core's, the line memory's two, a clock more than the core's
block RAM read (:data:`harris_fpga.boards.fabrics.ECP5` holds them with the ECP5's other
choices).

Elaborated without a platform, in a simulation, each is the core's class it stands in for,
with the same latency: Amaranth's simulator cannot run an ``Instance`` (it leaves its outputs
at zero), and one elaboration serves both engines. The gate-level test
(``tests/bitstream/test_gatelevel.py``) simulates the ULX3S netlist, with these blocks and
:mod:`.ecp5_models`, and finds every corner in the same cycle as that simulation of the ECP5
fabric does, so a simulation with the fabric describes the build cycle for cycle.
"""

import operator
from functools import reduce

from amaranth.hdl import (Cat, ClockSignal, Const, Elaboratable, Instance, Module, Mux, Shape,
                          Signal, Value)
from amaranth.lib.fifo import FIFOInterface
from amaranth.lib.memory import Memory

from ..gateware.line_memory import LineMemory
from ..gateware.multiplier import PipelinedMultiplier

__all__ = ["ECP5Multiplier", "ECP5LineMemory", "ECP5DistributedFIFO", "dp16kd_width"]


class ECP5Multiplier(PipelinedMultiplier):
    """A ``MULT18X18D`` with its input and output registers on, held by ``en``; without a
    platform, :class:`~harris_fpga.gateware.multiplier.PipelinedMultiplier`.
    """

    def elaborate(self, platform):
        if platform is None:
            return super().elaborate(platform)
        m = Module()
        product = Signal(36)
        ports = {f"o_P{k}": product[k] for k in range(36)}
        ports |= {f"i_C{k}": 0 for k in range(18)}
        for name, operand in (("A", self.a), ("B", self.b)):
            signed = operand.shape().signed
            # Extended to the block's 18 bits as its SIGNED input says.
            wide = operand.as_signed() if signed else operand.as_unsigned()
            ports |= {f"i_{name}{k}": wide[min(k, len(wide) - 1)] if signed or k < len(wide)
                      else 0 for k in range(18)}
            ports[f"i_SIGNED{name}"] = int(signed)
        registers = {}
        for reg, clock in (("INPUTA", "CLK0"), ("INPUTB", "CLK0"), ("INPUTC", "NONE"),
                           ("PIPELINE", "NONE"), ("OUTPUT", "CLK0")):
            registers |= {f"p_REG_{reg}_CLK": clock, f"p_REG_{reg}_CE": "CE0",
                          f"p_REG_{reg}_RST": "RST0"}
        unused = {f"i_{pin}{k}": 0 for pin in ("CLK", "CE", "RST") for k in (1, 2, 3)}
        m.submodules.mult = Instance(
            "MULT18X18D", **registers, p_GSR="DISABLED", p_RESETMODE="SYNC",
            i_CLK0=ClockSignal(), i_CE0=self.en, i_RST0=0, i_SOURCEA=0, i_SOURCEB=0,
            **unused, **ports)
        m.d.comb += self.p.eq(product[:Shape.cast(self.p.shape()).width])
        return m


def dp16kd_width(depth):
    """The DP16KD port width that holds ``depth`` words: 18, 9, 4, 2 or 1 bits."""
    for width, words in ((18, 1024), (9, 2048), (4, 4096), (2, 8192), (1, 16384)):
        if depth <= words:
            return width
    raise ValueError(f"A DP16KD holds at most 16384 words, not {depth!r}")


class ECP5LineMemory(LineMemory):
    """DP16KD blocks side by side: port A writes, port B reads into the block's output
    register (``REGMODE_B = "OUTREG"``), enabled with the read; without a platform,
    :class:`~harris_fpga.gateware.line_memory.LineMemory` of the same latency, 2.
    """

    def __init__(self, shape, depth):
        super().__init__(shape, depth, latency=2)

    def elaborate(self, platform):
        if platform is None:
            return super().elaborate(platform)
        m = Module()
        width = Shape.cast(self._shape).width
        block_width = dp16kd_width(self._depth)
        low = {18: 4, 9: 3, 4: 2, 2: 1, 1: 0}[block_width]       # the word address's place

        def address(addr):
            bits = Cat(Const(0, low), addr)
            # At 18 bits wide the two lowest address bits are the write's byte enables.
            return Cat(Const(0b11, 2), bits[2:]) if block_width == 18 else bits

        w_addr, r_addr = address(self.w_addr), address(self.r_addr)
        data = Value.cast(self.w_data)
        words = []
        for index in range(-(-width // block_width)):
            chunk = data[index * block_width:(index + 1) * block_width]
            out = Signal(18, name=f"do_{index}")
            ports = {f"i_DIA{k}": chunk[k] if k < len(chunk) else 0 for k in range(18)}
            ports |= {f"i_ADA{k}": w_addr[k] if k < len(w_addr) else 0 for k in range(14)}
            ports |= {f"i_DIB{k}": 0 for k in range(18)}
            ports |= {f"i_ADB{k}": r_addr[k] if k < len(r_addr) else 0 for k in range(14)}
            ports |= {f"o_DOB{k}": out[k] for k in range(18)}
            m.submodules[f"ram{index}"] = Instance(
                "DP16KD",
                p_DATA_WIDTH_A=block_width, p_DATA_WIDTH_B=block_width,
                p_REGMODE_A="NOREG", p_REGMODE_B="OUTREG", p_WRITEMODE_A="NORMAL",
                p_WRITEMODE_B="NORMAL", p_RESETMODE="SYNC", p_ASYNC_RESET_RELEASE="SYNC",
                p_CSDECODE_A="0b000", p_CSDECODE_B="0b000", p_GSR="DISABLED",
                i_CLKA=ClockSignal(), i_CEA=self.we, i_OCEA=0, i_WEA=self.we, i_RSTA=0,
                i_CSA0=0, i_CSA1=0, i_CSA2=0,
                i_CLKB=ClockSignal(), i_CEB=self.en, i_OCEB=self.en, i_WEB=0, i_RSTB=0,
                i_CSB0=0, i_CSB1=0, i_CSB2=0,
                **ports)
            words.append(out[:len(chunk)])
        m.d.comb += self.r_data.eq(Cat(*words))
        return m


class ECP5DistributedFIFO(Elaboratable, FIFOInterface):
    """:class:`~amaranth.lib.fifo.SyncFIFOBuffered`, cycle for cycle, with its storage in
    distributed RAM and its flags in flip-flops.

    Left to itself, Yosys puts a 256-byte queue in a block RAM and merges the register that
    reads it into the block's read, whose slow unregistered output then feeds the logic
    behind it; the distributed RAM's read is a few LUT levels, and the register after it
    (flip-flops) keeps them off the logic that takes each byte, such as the frame parser's
    sync-word comparisons. Whether the storage is full or empty is kept in flip-flops, set
    from the next level, rather than the level compared when the flags are needed, so that no
    comparison runs into the enables of the RAM's sixteen blocks. The storage is a memory per
    16 words, one LUT RAM deep, and the read picks its word by a one-hot register of the block
    that holds the head, an AND-OR, not a multiplexer decoded from the read address four LUTs
    deep after the RAM. Each block's word at the next clock's head is read a clock ahead, into
    flip-flops, and the AND-OR picks among those (with a word written there in that clock
    taken from the write instead), so that the read address and the RAM are not in the same
    clock as the AND-OR and the output register.
    """

    #: Words in a LUT RAM (``DPR16X4``).
    BLOCK = 16

    def __init__(self, *, width, depth):
        if depth < 2:
            raise ValueError(f"Depth must be at least 2, not {depth!r}")
        super().__init__(width=width, depth=depth)
        self.level = Signal(range(depth + 1))

    def elaborate(self, platform):
        m = Module()
        inner_depth = self.depth - 1
        level = Signal(range(inner_depth + 1))
        not_full = Signal(init=1)                   # level != inner_depth
        not_empty = Signal()                        # level != 0
        do_write = self.w_en & not_full
        do_read = not_empty & (~self.r_rdy | self.r_en)
        m.d.comb += [self.w_rdy.eq(not_full), self.level.eq(level + self.r_rdy),
                     self.w_level.eq(self.level), self.r_level.eq(self.level)]

        def step(counter):
            return Mux(counter == inner_depth - 1, 0, counter + 1)

        produce = Signal(range(inner_depth))
        consume = Signal(range(inner_depth))
        after = Signal(range(inner_depth), init=1 % inner_depth)
        # The head's place next clock: where each block is read, a clock ahead.
        ahead = Signal(range(inner_depth))
        m.d.comb += ahead.eq(Mux(do_read, after, consume))
        blocks = -(-inner_depth // self.BLOCK)
        head = Signal(blocks, init=1)               # the block at `consume`, one-hot
        words = []
        for b in range(blocks):
            depth = min(self.BLOCK, inner_depth - b * self.BLOCK)
            m.submodules[f"storage{b}"] = storage = Memory(shape=self.width, depth=depth,
                                                           init=[])
            storage.attrs["ram_style"] = "distributed"
            w_port = storage.write_port()
            r_port = storage.read_port(domain="comb")
            word = Signal(self.width, name=f"word{b}", reset_less=True)
            m.d.comb += [w_port.addr.eq(produce), w_port.data.eq(self.w_data),
                         w_port.en.eq(do_write & (produce // self.BLOCK == b)),
                         r_port.addr.eq(ahead)]
            m.d.sync += word.eq(r_port.data)
            words.append(word & head[b].replicate(self.width))
        # A word written where the head will be was not in the read a clock ahead.
        fresh = Signal()
        fresh_data = Signal(self.width, reset_less=True)
        m.d.sync += [fresh.eq(do_write & (produce == ahead)), fresh_data.eq(self.w_data)]
        r_data = Signal(self.width, reset_less=True)
        m.d.comb += self.r_data.eq(r_data)
        with m.If(do_read):
            m.d.sync += r_data.eq(Mux(fresh, fresh_data, reduce(operator.or_, words)))

        with m.If(do_write):
            m.d.sync += produce.eq(step(produce))
        with m.If(do_read):
            m.d.sync += [consume.eq(after), after.eq(step(after))]
            with m.If((consume % self.BLOCK == self.BLOCK - 1) | (consume == inner_depth - 1)):
                m.d.sync += head.eq(head.rotate_left(1))
        # The flags follow the level's step, not the next level compared, so that the
        # parser's read does not run through the sum's carry chain into the comparisons. The
        # comparisons with the level are of the flip-flops, beside the read's logic.
        up = do_write & ~do_read
        down = do_read & ~do_write
        m.d.sync += [
            level.eq(level + Mux(up, 1, Mux(down, -1, 0))),
            not_full.eq(Mux(up, level != inner_depth - 1, not_full | down)),
            not_empty.eq(Mux(down, level != 1, not_empty | up)),
        ]
        with m.If(do_read):
            m.d.sync += self.r_rdy.eq(1)
        with m.Elif(self.r_en):
            m.d.sync += self.r_rdy.eq(0)
        return m
