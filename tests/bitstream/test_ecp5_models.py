"""The DP16KD model in the 36-bit pseudo-dual-port mode, configured as Yosys's ECP5 memory
mapping (``$__PDPW16KD_``) configures it, compiled by Verilator and checked word by word.

Port A writes: ``WEA`` high, ``ADA[13:5]`` the word, ``ADA[3:0]`` the byte enables of
``{DIB, DIA}``. Port B reads, ``NOREG``, ``OCEB`` high: all 36 bits onto ``{DOB, DOA}`` at
``ADB[13:5]``, or one 18-bit half (the low one at the even address) onto ``DOB`` at
``ADB[13:4]``. Both chip selects at ``0b000``, ``WRITEMODE`` and ``RESETMODE`` left as Yosys
leaves them. The contents start from ``INITVAL_*`` as Yosys fills them from a memory's initial
words.
"""

import shutil
import subprocess

import numpy as np
import pytest

from harris_fpga.bitstream.ecp5_models import ecp5_models
from harris_fpga.sim.toolchain import find_verilator

WORDS = 512
#: The pins of one cycle, from the top: ADA, DIA, DIB, then ADB of the 36- and 18-bit readers.
_FIELDS = (("ada", 14), ("dia", 18), ("dib", 18), ("adb36", 14), ("adb18", 14))

_MAIN = """#include "Vbench.h"
#include "verilated.h"
int main(int argc, char **argv) {
    VerilatedContext context;
    context.commandArgs(argc, argv);
    Vbench bench{&context};
    while (!context.gotFinish()) {
        bench.clk = 0; bench.eval();
        bench.clk = 1; bench.eval();
    }
    bench.final();
}
"""


def _initvals(init):
    """The ``INITVAL_*`` parameters Yosys gives a DP16KD for 18-bit words ``init``: 16 words
    in each, in 20-bit slots.
    """
    values = []
    for row in range(64):
        value = sum(int(word) << (20 * i) for i, word in enumerate(init[16 * row:16 * row + 16]))
        values.append(f".INITVAL_{row:02X}(320'h{value:080x})")
    return ", ".join(values)


def _bench(init, cycles):
    """A bench that applies one line of ``ops.hex`` per cycle to two DP16KDs in the 36-bit mode,
    reading at 36 and at 18 bits, and prints both read ports each cycle.
    """
    width = sum(w for _, w in _FIELDS)
    unpack, low = [], width
    for name, w in _FIELDS:
        unpack.append(f"{name} <= op[{low - 1}:{low - w}];")
        low -= w
    declare = " ".join(f"reg [{w - 1}:0] {name} = 0;" for name, w in _FIELDS)

    def ram(name, read_width, adb, do_a, do_b):
        pins = [f".ADA{i}(ada[{i}])" for i in range(14)]
        pins += [f".DIA{i}(dia[{i}])" for i in range(18)]
        pins += [f".DIB{i}(dib[{i}])" for i in range(18)]
        pins += [f".ADB{i}({adb}[{i}])" for i in range(14)]
        pins += [f".DOA{i}({do_a}[{i}])" for i in range(18)] if do_a else []
        pins += [f".DOB{i}({do_b}[{i}])" for i in range(18)]
        pins += [".CLKA(clk)", ".CEA(1'b1)", ".WEA(1'b1)", ".OCEA(1'b0)", ".RSTA(1'b0)",
                 ".CLKB(clk)", ".CEB(1'b1)", ".WEB(1'b0)", ".OCEB(1'b1)", ".RSTB(1'b0)"]
        pins += [f".CS{p}{i}(1'b0)" for p in "AB" for i in range(3)]
        return (f"DP16KD #(.DATA_WIDTH_A(36), .DATA_WIDTH_B({read_width}), "
                f'.REGMODE_A("NOREG"), .REGMODE_B("NOREG"), .RESETMODE("SYNC"), '
                f'.ASYNC_RESET_RELEASE("SYNC"), .CSDECODE_A("0b000"), .CSDECODE_B("0b000"), '
                f'.CLKAMUX("CLKA"), .CLKBMUX("CLKB"), .GSR("AUTO"), {_initvals(init)}) '
                f"{name} ({', '.join(pins)});")

    return f"""
module bench(input clk);
    reg [{width - 1}:0] ops [0:{cycles - 1}];
    reg [{width - 1}:0] op;
    integer n = 0;
    {declare}
    wire [17:0] low, high, half;
    {ram("wide", 36, "adb36", "low", "high")}
    {ram("narrow", 18, "adb18", None, "half")}
    initial $readmemh("ops.hex", ops);
    // Each cycle's reads, then the next cycle's pins, between the rising edges.
    always @(negedge clk) begin
        $display("read %h %h", {{high, low}}, half);
        if (n == {cycles})
            $finish;
        else begin
            op = ops[n];
            {" ".join(unpack)}
            n <= n + 1;
        end
    end
endmodule
"""


def _cycles(rng, init):
    """The pins of each cycle and the two reads each should return, from a model of the words.

    Every word is read as it starts, written with distinct data, rewritten under each pattern
    of byte enables in turn while another word is read (and the same word, which reads its old
    data), then read back whole and by halves. The address bits the 36-bit mode ignores are
    random.
    """
    words = [int(init[2 * a]) | int(init[2 * a + 1]) << 18 for a in range(WORDS)]
    first = rng.integers(0, 1 << 27, WORDS) << 9 | np.arange(WORDS)   # distinct by the low bits
    second = rng.integers(0, 1 << 36, WORDS)
    pins, want = [], []

    def cycle(write=None, enables=0, data=0, read=0, half=0):
        ignored = int(rng.integers(0, 32))
        ada = (write or 0) << 5 | (ignored & 16) | (enables if write is not None else 0)
        pins.append(dict(ada=ada, dia=data & 0x3FFFF, dib=data >> 18,
                         adb36=read << 5 | ignored, adb18=half << 4 | (ignored & 15)))
        want.append((words[read], words[half >> 1] >> (18 * (half & 1)) & 0x3FFFF))
        if write is not None:
            mask = sum(0x1FF << (9 * lane) for lane in range(4) if enables >> lane & 1)
            words[write] = (words[write] & ~mask) | (int(data) & mask)

    for a in range(WORDS):
        cycle(read=a, half=2 * a + 1)
    for a in range(WORDS):
        cycle(write=a, enables=0b1111, data=int(first[a]), read=(a * 7) % WORDS, half=2 * a)
    for a in range(WORDS):
        cycle(write=a, enables=a % 16, data=int(second[a]), read=a if a % 3 == 0 else WORDS - 1 - a,
              half=2 * ((a * 5) % WORDS))
    for a in range(WORDS):
        cycle(read=a, half=2 * a)
        cycle(read=(a + 1) % WORDS, half=2 * a + 1)
    return pins, want


@pytest.mark.slow(minutes=2)
def test_dp16kd_36_bit_pseudo_dual_port(tmp_path):
    rng = np.random.default_rng(36)
    init = rng.integers(0, 1 << 18, 2 * WORDS)
    pins, want = _cycles(rng, init)
    assert len({p["dia"] | p["dib"] << 18 for p in pins[WORDS:2 * WORDS]}) == WORDS

    (tmp_path / "models.v").write_text(ecp5_models())
    (tmp_path / "bench.v").write_text(_bench(init, len(pins)))
    (tmp_path / "main.cpp").write_text(_MAIN)
    lines = []
    for p in pins:
        value = 0
        for name, width in _FIELDS:
            value = value << width | p[name]
        lines.append(f"{value:x}")
    (tmp_path / "ops.hex").write_text("\n".join(lines) + "\n")

    exe, env, _ = find_verilator()
    subprocess.run([exe, "--cc", "--exe", "--build", "-Wno-fatal", "-Wno-lint", "-Wno-style",
                    "--top-module", "bench", "-o", "bench", "-j", "2",
                    "bench.v", "models.v", "main.cpp"],
                   cwd=tmp_path, env=env, check=True, capture_output=True)
    done = subprocess.run([str(tmp_path / "obj_dir" / "bench")], cwd=tmp_path,
                          capture_output=True, text=True, check=True)
    shutil.rmtree(tmp_path / "obj_dir")
    # The first reads are before the first cycle; each next ones are those of a cycle.
    got = [tuple(int(x, 16) for x in line.split()[1:]) for line in done.stdout.splitlines()
           if line.startswith("read ")][1:]
    assert len(got) == len(want)
    for index, (g, w) in enumerate(zip(got, want)):
        assert g == w, f"cycle {index}: pins {pins[index]}, read {g[0]:09x} {g[1]:05x}, " \
                       f"want {w[0]:09x} {w[1]:05x}"
