"""The host side of the serial link to a board running the detector.

:mod:`.protocol` encodes frames and decodes the board's records, :mod:`.simlink` runs the
board top in Amaranth's simulator with the UART at bit level, :mod:`.serial_host` talks to a
real board through pyserial, and :mod:`.cli` is the command line, ``python -m harris_fpga.link``.
"""
