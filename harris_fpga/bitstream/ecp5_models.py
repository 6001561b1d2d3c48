"""Simulation models of the two ECP5 blocks that Yosys ships only as black boxes.

Yosys's ``ecp5/cells_sim.v`` models every ECP5 cell a ``synth_ecp5`` netlist uses (LUT4,
PFUMX, L6MUX21, CCU2C, TRELLIS_FF, distributed RAM, I/O) except the block RAM ``DP16KD``, a black
box there, and the multiplier ``MULT18X18D``, absent. Their behaviour is written here from
Lattice's sysMEM and sysDSP usage guides (TN1264, TN1267), as Verilog that the gate-level
simulation compiles beside Yosys's models. The Verilog is generated, since both cells have a
port per bit.

``DP16KD``: 1024 words of 18 bits. A port of width 18 addresses words with ``AD[13:4]`` and
writes the two 9-bit halves under the byte enables ``AD[0]`` and ``AD[1]``; width 9 addresses
halves with ``AD[13:3]``; widths 4, 2 and 1 address the 16 data bits (the halves without their
ninth bits) with ``AD[13:2]``, ``AD[13:1]`` and ``AD[13:0]``. A port whose chip select matches
``CSDECODE`` and whose ``CE`` is high reads or writes on its clock edge; during a write its
output holds (``NORMAL``), shows the new data (``WRITETHROUGH``) or the old (``READBEFOREWRITE``).
``REGMODE = "OUTREG"`` adds the output register, enabled by ``OCE``. ``RST`` clears the output,
on the clock edge or at once (``RESETMODE``). A read of a word the other port writes in the same
cycle returns the old data. ``INITVAL_00`` … ``INITVAL_3F`` hold 16 words each, in 20-bit slots.
Width 36 is the pseudo-dual-port mode that Yosys maps a 36-bit write port to
(``$__PDPW16KD_``), port A writing and port B reading: port A writes ``{DIB, DIA}`` to the pair
of words ``AD[13:5]`` addresses, the even one low, its four 9-bit quarters under the byte
enables ``AD[3:0]``; port B at width 36 reads the pair onto ``{DOB, DOA}``, at a narrower width
onto ``DOB`` as usual. A read on port A or a write on port B in that mode stops the simulation.

``MULT18X18D``: ``P = A · B``, each operand signed when its ``SIGNED`` input is high, with
optional input, pipeline and output registers, each on the clock, enable and reset its
``REG_*_CLK``, ``REG_*_CE`` and ``REG_*_RST`` parameters name (``RESETMODE`` sync or async).
``SIGNEDA`` and ``SIGNEDB`` are registered with their operands. The shift chains
(``SOURCEA``/``SOURCEB``, ``SRI*``/``SRO*``) and ``MULT_BYPASS`` are not modelled: a netlist
that uses them stops the simulation at its start, as does any parameter value outside those
described here.
"""

__all__ = ["ecp5_models"]


def _bits(name, width):
    return ", ".join(f"{name}{i}" for i in reversed(range(width)))


def _either(name, values):
    return "(" + " || ".join(f"{name} == {v}" for v in values) + ")"


def _lane_function(name, data, condition, assign):
    """A DP16KD helper that loops over the bits k of a port of width w at address ad."""
    return f"""
    function [17:0] {name}(input integer w, input [13:0] ad{data});
        integer k;
        begin
            {name} = 18'd0;
            for (k = 0; k < 18; k = k + 1)
                if ({condition})
                    {assign};
        end
    endfunction
"""


#: The mask of the bits a write changes, a port's data spread to them, and a read gathered back.
_LANE_FUNCTIONS = "".join([
    _lane_function("lanes", "", "k < w && (w != 18 || ad[k >= 9])",
                   "lanes[position(w, ad, k)] = 1'b1"),
    _lane_function("spread", ", input [17:0] di", "k < w", "spread[position(w, ad, k)] = di[k]"),
    _lane_function("gather", ", input [17:0] word", "k < w",
                   "gather[k] = word[position(w, ad, k)]"),
])


def _dp16kd():
    ports = []
    for p in "AB":
        ports += [f"input {_bits('DI' + p, 18)}", f"input {_bits('AD' + p, 14)}",
                  f"input CE{p}, OCE{p}, CLK{p}, WE{p}, RST{p}, CS{p}2, CS{p}1, CS{p}0",
                  f"output {_bits('DO' + p, 18)}"]
    initvals = "\n".join(f"    parameter [319:0] INITVAL_{i:02X} = 320'h0;" for i in range(64))
    init_all = ", ".join(f"INITVAL_{i:02X}" for i in reversed(range(64)))
    widths = ("1", "2", "4", "9", "18", "36")
    checks = " && ".join([_either(f"DATA_WIDTH_{p}", widths) for p in "AB"]
                         + ["(DATA_WIDTH_B != 36 || DATA_WIDTH_A == 36)"]
                         + [_either(f"REGMODE_{p}", ('"NOREG"', '"OUTREG"')) for p in "AB"]
                         + [_either("RESETMODE", ('"SYNC"', '"ASYNC"'))])
    body = []
    for p in "AB":
        # Only port A writes the 36-bit mode: {DIB, DIA} to a pair of words, under ADA[3:0].
        write = (f"mem[word{p}] <= (old{p} & ~mask{p}) | (put{p} & mask{p});" if p == "B" else
                 f"""if (DATA_WIDTH_A != 36)
                mem[wordA] <= (oldA & ~maskA) | (putA & maskA);
            else begin
                mem[{{pairA, 1'b0}}] <= merge(mem[{{pairA, 1'b0}}], diA, adA[1:0]);
                mem[{{pairA, 1'b1}}] <= merge(mem[{{pairA, 1'b1}}],
                                               {{{_bits('DIB', 18)}}}, adA[3:2]);
            end""")
        update = f"""begin
                if (CE{p} && sel{p}) begin
                    if (!WE{p})
                        latch{p} <= got{p};
                    else if (WRITEMODE_{p} == "WRITETHROUGH")
                        latch{p} <= {{18'd0, di{p} & ((18'd1 << DATA_WIDTH_{p}) - 18'd1)}};
                    else if (WRITEMODE_{p} == "READBEFOREWRITE")
                        latch{p} <= got{p};
                end
                if (OCE{p})
                    out{p} <= latch{p};
            end"""
        body.append(f"""
    wire [17:0] di{p} = {{{_bits('DI' + p, 18)}}};
    wire [13:0] ad{p} = {{{_bits('AD' + p, 14)}}};
    wire clk{p} = CLK{p}MUX == "INV" ? ~CLK{p} : CLK{p};
    wire sel{p} = {{CS{p}2, CS{p}1, CS{p}0}} == decode(CSDECODE_{p});
    wire [9:0] word{p} = ad{p}[13:4];
    wire [17:0] old{p} = mem[word{p}];
    wire [17:0] mask{p} = lanes(DATA_WIDTH_{p}, ad{p});
    wire [17:0] put{p} = spread(DATA_WIDTH_{p}, ad{p}, di{p});
    wire [8:0] pair{p} = ad{p}[13:5];
    wire [35:0] got{p} = DATA_WIDTH_{p} == 36 ? {{mem[{{pair{p}, 1'b1}}], mem[{{pair{p}, 1'b0}}]}}
                                         : {{18'd0, gather(DATA_WIDTH_{p}, ad{p}, old{p})}};
    reg [35:0] latch{p} = 36'd0, out{p} = 36'd0;
    always @(posedge clk{p})
        if (CE{p} && sel{p} && WE{p})
            {write}
    generate
        if (RESETMODE == "ASYNC") begin : output_{p.lower()}
            always @(posedge clk{p} or posedge RST{p})
                if (RST{p}) begin latch{p} <= 36'd0; out{p} <= 36'd0; end
                else {update}
        end else begin : output_{p.lower()}
            always @(posedge clk{p})
                if (RST{p}) begin latch{p} <= 36'd0; out{p} <= 36'd0; end
                else {update}
        end
    endgenerate
    wire [35:0] do{p} = REGMODE_{p} == "OUTREG" ? out{p} : latch{p};""")
    return f"""
module DP16KD ({", ".join(x.split(" ", 1)[1] for x in ports)});
    {"; ".join(ports)};
    parameter integer DATA_WIDTH_A = 18, DATA_WIDTH_B = 18;
    parameter REGMODE_A = "NOREG", REGMODE_B = "NOREG";
    parameter RESETMODE = "SYNC", ASYNC_RESET_RELEASE = "SYNC";
    parameter CSDECODE_A = "0b000", CSDECODE_B = "0b000";
    parameter WRITEMODE_A = "NORMAL", WRITEMODE_B = "NORMAL";
    parameter CLKAMUX = "CLKA", CLKBMUX = "CLKB";
    parameter GSR = "ENABLED", INIT_DATA = "STATIC";
    parameter integer WID = 0;
{initvals}

    localparam [64 * 320 - 1:0] INIT_ALL = {{{init_all}}};
    reg [17:0] mem [0:1023];
    integer i;
    initial begin
        if (!({checks}))
            $fatal(1, "DP16KD %m: a configuration this model does not describe");
        for (i = 0; i < 1024; i = i + 1)
            mem[i] = INIT_ALL[(i / 16) * 320 + (i % 16) * 20 +: 18];
    end

    // "0b101" -> 3'b101
    function [2:0] decode(input [39:0] text);
        decode = {{text[16], text[8], text[0]}};
    endfunction

    // Position in the 18-bit word of data bit k of a port of width w at address ad.
    function integer position(input integer w, input [13:0] ad, input integer k);
        integer d;
        begin
            if (w >= 18)
                position = k;
            else if (w == 9)
                position = ad[3] * 9 + k;
            else begin
                d = (w == 4 ? ad[3:2] * 4 : w == 2 ? ad[3:1] * 2 : ad[3:0]) + k;
                position = d < 8 ? d : d + 1;   // past the first half's ninth bit
            end
        end
    endfunction

    // A word with the 9-bit halves that the byte enables be select replaced by di's.
    function [17:0] merge(input [17:0] word, input [17:0] di, input [1:0] be);
        reg [17:0] mask;
        begin
            mask = {{{{9{{be[1]}}}}, {{9{{be[0]}}}}}};
            merge = (word & ~mask) | (di & mask);
        end
    endfunction
{_LANE_FUNCTIONS}{"".join(body)}

    // The 36-bit mode is pseudo-dual-port: port A writes, port B reads onto {{DOB, DOA}}.
    assign {{{_bits('DOA', 18)}}} = DATA_WIDTH_B == 36 ? doB[17:0] : doA[17:0];
    assign {{{_bits('DOB', 18)}}} = DATA_WIDTH_B == 36 ? doB[35:18] : doB[17:0];
    always @(posedge clkA)
        if (DATA_WIDTH_A == 36 && CEA && selA && !WEA)
            $fatal(1, "DP16KD %m: a read on port A in the 36-bit mode is not modelled");
    always @(posedge clkB)
        if (DATA_WIDTH_A == 36 && CEB && selB && WEB)
            $fatal(1, "DP16KD %m: a write on port B in the 36-bit mode is not modelled");
endmodule
"""


def _mult18x18d():
    ins = [_bits("A", 18), _bits("B", 18), _bits("C", 18), "SIGNEDA, SIGNEDB, SOURCEA, SOURCEB",
           "CLK3, CLK2, CLK1, CLK0, CE3, CE2, CE1, CE0, RST3, RST2, RST1, RST0",
           _bits("SRIA", 18), _bits("SRIB", 18)]
    outs = [_bits("SROA", 18), _bits("SROB", 18), _bits("ROA", 18), _bits("ROB", 18),
            _bits("ROC", 18), _bits("P", 36), "SIGNEDP"]
    regs = (("INPUTA", 19, "{SIGNEDA, a}"), ("INPUTB", 19, "{SIGNEDB, b}"), ("INPUTC", 18, "c"),
            ("PIPELINE", 37, "product"), ("OUTPUT", 37, "pipeline_d"))
    params = "\n".join(f'    parameter REG_{r}_CLK = "NONE", REG_{r}_CE = "CE0", '
                       f'REG_{r}_RST = "RST0";' for r, _, _ in regs)
    stages = {}
    for r, width, source in regs:
        name = r.lower()
        stages[r] = f"""
    reg [{width - 1}:0] {name}_q = {width}'d0;
    wire {name}_clk = pick(REG_{r}_CLK, {{CLK3, CLK2, CLK1, CLK0}});
    wire {name}_ce = pick(REG_{r}_CE, {{CE3, CE2, CE1, CE0}});
    wire {name}_rst = pick(REG_{r}_RST, {{RST3, RST2, RST1, RST0}});
    generate
        if (RESETMODE == "ASYNC") begin : {name}_register
            always @(posedge {name}_clk or posedge {name}_rst)
                if ({name}_rst) {name}_q <= {width}'d0;
                else if ({name}_ce) {name}_q <= {source};
        end else begin : {name}_register
            always @(posedge {name}_clk)
                if ({name}_rst) {name}_q <= {width}'d0;
                else if ({name}_ce) {name}_q <= {source};
        end
    endgenerate
    wire [{width - 1}:0] {name}_d = REG_{r}_CLK == "NONE" ? {source} : {name}_q;"""
    return f"""
module MULT18X18D ({", ".join(ins + outs)});
    input {", ".join(ins)};
    output {", ".join(outs)};
{params}
    parameter CLK0_DIV = "ENABLED", CLK1_DIV = "ENABLED", CLK2_DIV = "ENABLED",
              CLK3_DIV = "ENABLED";
    parameter HIGHSPEED_CLK = "NONE", GSR = "ENABLED", CAS_MATCH_REG = "FALSE";
    parameter SOURCEB_MODE = "B_SHIFT", MULT_BYPASS = "DISABLED", RESETMODE = "SYNC";

    wire [17:0] a = {{{_bits('A', 18)}}};
    wire [17:0] b = {{{_bits('B', 18)}}};
    wire [17:0] c = {{{_bits('C', 18)}}};

    // The clock, enable or reset input that a parameter names ("CLK2", "CE0" ...), or none.
    function pick(input [63:0] name, input [3:0] pins);
        pick = name[7:0] >= "0" && name[7:0] <= "3" ? pins[name[7:0] - "0"] : 1'b0;
    endfunction

    initial
        if (MULT_BYPASS != "DISABLED" || !{_either("RESETMODE", ('"SYNC"', '"ASYNC"'))})
            $fatal(1, "MULT18X18D %m: a configuration this model does not describe");
    always @(SOURCEA or SOURCEB)
        if (SOURCEA !== 1'b0 || SOURCEB !== 1'b0)
            $fatal(1, "MULT18X18D %m: the shift chains are not modelled");
{stages["INPUTA"]}{stages["INPUTB"]}{stages["INPUTC"]}
    // Operands sign-extended by their registered SIGNED inputs; the sign of P is their OR.
    wire signed [37:0] full = $signed({{inputa_d[18] & inputa_d[17], inputa_d[17:0]}})
                            * $signed({{inputb_d[18] & inputb_d[17], inputb_d[17:0]}});
    wire [36:0] product = {{inputa_d[18] | inputb_d[18], full[35:0]}};
{stages["PIPELINE"]}{stages["OUTPUT"]}
    assign {{{_bits('P', 36)}}} = output_d[35:0];
    assign SIGNEDP = output_d[36];
    assign {{{_bits('ROA', 18)}}} = inputa_d[17:0];
    assign {{{_bits('ROB', 18)}}} = inputb_d[17:0];
    assign {{{_bits('ROC', 18)}}} = inputc_d;
    assign {{{_bits('SROA', 18)}}} = inputa_d[17:0];
    assign {{{_bits('SROB', 18)}}} = inputb_d[17:0];
endmodule
"""


def ecp5_models():
    """Verilog of ``DP16KD`` and ``MULT18X18D``, to compile beside Yosys's ``ecp5/cells_sim.v``
    (whose ``DP16KD`` black box must be left out).
    """
    return (f"// Generated by harris_fpga.bitstream.ecp5_models; see its docstring.\n"
            f"{_dp16kd()}{_mult18x18d()}")
