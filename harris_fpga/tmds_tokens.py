"""The symbols DVI 1.0 fixes outright: the four control tokens and the clock lane's word.

Plain Python, so that the encoder's gateware (:mod:`harris_fpga.gateware.tmds`) and the host's
decoder (:mod:`harris_fpga.dvi`) take them from one place. Symbols are 10-bit integers whose
bit 0 is the first on the wire.
"""

__all__ = ["CONTROL_TOKENS", "CLOCK_SYMBOL", "SYMBOL_BITS"]

#: Bits of one TMDS symbol, sent in one pixel clock.
SYMBOL_BITS = 10

#: The control token sent in blanking for ``(c1, c0)``, indexed by ``c1 << 1 | c0``.
CONTROL_TOKENS = (0b1101010100, 0b0010101011, 0b0101010100, 0b1010101011)

#: The clock lane's word, sent once per pixel: five ones first, then five zeros.
CLOCK_SYMBOL = 0b0000011111
