"""The detector in Amaranth's own simulator, one Python step per clock cycle."""

import time

import numpy as np
from amaranth.hdl import Value
from amaranth.sim import Simulator

from ..config import RUN_TIME, HarrisConfig
from ..gateware.core import HarrisDetector
from ..gateware.fabric import Fabric
from ..gateware.layouts import Pixel
from .capture import FrameCapture, payload_words
from .stalls import Stalls

__all__ = ["run_pysim", "run_pysim_frames"]


def _pixel_payloads(gray):
    """The input stream of a frame as raw ``Pixel`` payloads, built from the layout."""
    h, w = gray.shape
    table = np.array([[Pixel.const({"data": v, "eol": eol, "eof": eof}).as_bits()
                       for eol, eof in ((0, 0), (1, 0), (1, 1))] for v in range(256)])
    kind = np.zeros((h, w), np.intp)
    kind[:, -1] = 1
    kind[-1, -1] = 2
    return table[gray, kind].ravel().tolist()


def run_pysim_frames(frames, config=HarrisConfig(), *, stall=0.0, seed=0, progress=None,
                     vcd=None, wrap=None, fabric=Fabric()):
    """Stream several frames back to back through the detector.

    The stimulus is that of the Verilator harness, decision for decision (see
    :mod:`.stalls`), so both engines give the same cycles at any stall.

    Parameters
    ----------
    frames : list of (numpy.ndarray, HarrisConfig)
        Each a 2-D uint8 image and the run-time parameters to present with it (``threshold``,
        ``budget``, ``all_maxima``), as :func:`harris_fpga.model.harris_sequence` takes them.
    config : HarrisConfig
        The design; its elaboration parameters must be those of every frame's.
    stall : float
        Per-cycle probability of an input bubble and, independently for each output, of
        back-pressure.
    seed : int
        Seed of the stall pattern.
    progress : callable(frame_index, rows_done, partial SimResult), optional
    vcd : str, optional
        Path of a VCD waveform to write.
    wrap : callable, optional
        ``wrap(detector)`` gives what to simulate in the detector's place, e.g. the detector
        with protocol monitors on its streams (the tests do this).
    fabric : Fabric
        How the detector is built (:class:`~harris_fpga.gateware.fabric.Fabric`): a board's
        fabric simulates the design as that board builds it, cycle for cycle.

    Returns
    -------
    list of SimResult

    Raises
    ------
    RuntimeError
        If the design breaks the framing of its output streams.
    """
    dut = HarrisDetector(config, fabric=fabric, taps=True)
    stalls = Stalls(stall, seed) if stall else (lambda: False)
    for _, given in frames:
        if given.hardware != config.hardware:
            raise ValueError(f"a frame's design {given!r} is not the simulated {config!r}")
    inputs = [(_pixel_payloads(g), _port_values(dut, given)) for g, given in frames]

    def report(index):
        return None if progress is None else (lambda rows, partial: progress(index, rows, partial))

    captures = [FrameCapture(g.shape[1], g.shape[0], backend="pysim", raster=not given.selects,
                             progress=report(i))
                for i, (g, given) in enumerate(frames)]
    start = time.perf_counter()

    async def testbench(ctx):
        cycle = 0
        fin = fout_p = fout_c = 0          # frame being fed, and being collected per output
        pos = 0
        offered = False
        valid = ready = None
        row, row_cycles = [], []
        i_payload = Value.cast(dut.i.payload)
        p_payload = Value.cast(dut.pixels.payload)
        c_payload = Value.cast(dut.corners.payload)
        while fout_p < len(captures) or fout_c < len(captures):
            if not offered and fin < len(inputs):
                offered = not stalls()
                if offered:
                    words, ports = inputs[fin]
                    ctx.set(i_payload, words[pos])
                    if pos == 0:
                        for port, value in ports:
                            ctx.set(port, value)
            take = (not stalls(), not stalls())
            if valid != offered:
                ctx.set(dut.i.valid, offered)
                valid = offered
            if ready != take:
                ctx.set(dut.pixels.ready, take[0])
                ctx.set(dut.corners.ready, take[1])
                ready = take
            _, _, iv, ir, pv, pr, pw, cv, cr, cw = await ctx.tick().sample(
                dut.i.valid, dut.i.ready, dut.pixels.valid, dut.pixels.ready, p_payload,
                dut.corners.valid, dut.corners.ready, c_payload)
            if iv and ir:
                if pos == 0:
                    captures[fin].start(cycle)
                pos += 1
                offered = False
                if pos == len(inputs[fin][0]):
                    fin, pos = fin + 1, 0
            if pv and pr:
                capture = captures[fout_p]
                row.append(pw)
                row_cycles.append(cycle)
                if len(row) == capture.width:
                    capture.taps(payload_words(row, capture.tap_words), row_cycles)
                    row, row_cycles = [], []
                    if capture.n_taps == capture.width * capture.height:
                        fout_p += 1
            if cv and cr:
                capture = captures[fout_c]
                capture.corners(payload_words([cw], capture.corner_words), [cycle])
                if capture.closed:
                    fout_c += 1
            cycle += 1

    sim = Simulator(dut if wrap is None else wrap(dut))
    sim.add_clock(1e-8)
    sim.add_testbench(testbench)
    if vcd:
        with sim.write_vcd(vcd):
            sim.run()
    else:
        sim.run()
    wall = time.perf_counter() - start
    results = [capture.result(wall_s=wall) for capture in captures]
    for result, capture in zip(results, captures):
        result.timings = dict(run_s=wall, decode_s=capture.decode_s)
    return results


def _port_values(dut, config):
    """The detector's run-time ports, each with the frame's value (the ports the build has)."""
    return [(getattr(dut, name), int(getattr(config, name))) for name in RUN_TIME
            if hasattr(dut, name)]


def run_pysim(gray, config=HarrisConfig(), *, stall=0.0, seed=0, progress=None, vcd=None,
              wrap=None, fabric=Fabric()):
    """One frame through Amaranth's simulator, with ``config``'s run-time parameters;
    ``progress(rows_done, partial)``.
    """
    hook = None if progress is None else (lambda _, rows, partial: progress(rows, partial))
    return run_pysim_frames([(gray, config)], config, stall=stall, seed=seed,
                            progress=hook, vcd=vcd, wrap=wrap, fabric=fabric)[0]
