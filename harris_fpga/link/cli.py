"""``python -m harris_fpga.link``: detect corners on a board over its UART, or on a simulated one.

    python -m harris_fpga.link --port /dev/ttyUSB1 IMAGE --out DIR
    python -m harris_fpga.link --sim IMAGE --out DIR

Writes ``corners.csv``, ``overlay.png`` and ``report.json`` into DIR, all or none. The corners
are checked against the golden model run with the board's own parameters, which every frame's
start record carries.

With a budget, the first frame is sent with the threshold the budget would pick after seeing
the image once (:func:`harris_fpga.model.primed_threshold`) and the budget off, so that its
corners are those of the second frame of a still scene; later frames (``--frames``) carry the
budget, and the board picks their thresholds itself.

The defaults are those of :data:`harris_fpga.config.FRONT_END`, as for ``python -m
harris_fpga.sim``; with ``--sim``, the simulated board has its units, as the ULX3S build does.
"""

import io
import json
import math
import sys
import time
from dataclasses import replace

import numpy as np
import serial
from tqdm import tqdm

from ..cli_signals import CUT_SHORT, cut_short
from ..cli_parser import OneLineParser
from ..config import FRONT_END, RUN_TIME
from ..config_args import add_config_arguments, from_args, given_options
from ..image import ImageError, load_gray
from ..model import harris_frames, primed_threshold
from ..outputs import OutputDir, OutputError, corners_csv, overlay_image, written_so_far
from .protocol import BoardFault, encode_frame, pixel_crc
from .serial_host import LinkTimeout, SerialLink

#: Files written into the output directory.
OUTPUT_FILES = ("corners.csv", "overlay.png", "report.json")

#: Most frames one run sends: at 3 Mbaud a 640×480 frame takes a second, so this many take 17
#: minutes, and the golden model checks each in turn.
MAX_FRAMES = 1000

#: UART rates a serial port is asked for: from the slowest standard rate to the fastest an FTDI
#: chip runs (the iCEBreaker's FT2232H; the ULX3S's FT231X stops at 3 Mbaud).
MIN_BAUD, MAX_BAUD = 300, 12_000_000

#: Amaranth's simulator on the whole board top (UART, parser, detector, serializer), in clock
#: cycles per second, for the estimate printed up front: a rough figure, not measured by the
#: benchmark, that errs on the slow side.
SIM_CYCLES_PER_S = 3000


#: The hardware options of the simulated board; a real board's hardware is its bitstream's.
SIM_HARDWARE = ("gaussian", "max_width", "cell", "per_cell")


def _arguments():
    parser = OneLineParser(prog="python -m harris_fpga.link",
                           description="Send an image to the Harris detector over a UART (a "
                                       "board's, or a simulated one) and save the corners it "
                                       "returns.")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial port of the board, e.g. /dev/ttyUSB1")
    where.add_argument("--sim", action="store_true",
                       help="simulate the board top, UART included, in Amaranth's simulator")
    parser.add_argument("image", metavar="IMAGE", help="image file (any format Pillow reads)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    add_config_arguments(parser, FRONT_END, RUN_TIME)
    parser.add_argument("--frames", type=int, default=1,
                        help=f"send the image this many times, 1..{MAX_FRAMES}, to measure the "
                             f"frame rate (default 1)")
    parser.add_argument("--baud", type=int, default=3_000_000,
                        help=f"UART rate of the bitstream, {MIN_BAUD}..{MAX_BAUD} (default "
                             f"%(default)s)")
    parser.add_argument("--timeout", type=float, default=5.0,
                        help="seconds of silence from the board before giving up (default 5)")
    add_config_arguments(parser, FRONT_END, SIM_HARDWARE,
                         shown={"max_width": "the image's width"}, prefix="with --sim: ")
    return parser


def _fail(parser, message, code=2):
    print(f"{parser.prog}: error: {message}", file=sys.stderr)
    return code


def _frames(args, asked, gray, design):
    """The run-time parameters of every frame sent (see the module's docstring): those
    ``asked`` on the hardware ``design``, the budget only where it has the unit.
    """
    budget = asked.budget if design.budget_unit else 0
    first = design.at(threshold=asked.threshold, budget=budget, all_maxima=asked.all_maxima)
    primed = first.at(threshold=primed_threshold(gray, first), budget=0)
    return [primed] + [first] * (args.frames - 1)


def _unused_on(board, asked):
    """What the board's hardware makes of run-time options it has no unit for, a line each."""
    if asked.budget and not board.budget_unit:
        yield (f"the board has no budget unit: --budget {asked.budget} is not used, the "
               f"threshold stays {asked.threshold}")
    if asked.all_maxima and board.cell is None:
        yield "the board has no grid: every local maximum is emitted, as --all-maxima asks"


def _encode(gray, config):
    return encode_frame(gray, config.threshold, config.budget, config.all_maxima)


def _run_sim(args, asked, gray):
    from .simlink import SIM_BAUD, SIM_CLK_FREQ, SimulatedLink   # Amaranth only for --sim
    cycles_per_byte = 10 * SIM_CLK_FREQ // SIM_BAUD              # 8N1 at two cycles per bit
    _height, width = gray.shape
    design = asked.hardware
    if width > design.max_width:
        raise ValueError(f"the image is {width} pixels wide; the design holds {design.max_width}")
    configs = _frames(args, asked, gray, design)
    link = SimulatedLink(design)
    frame_bytes = [_encode(gray, c) for c in configs]
    total = sum(map(len, frame_bytes))
    estimate = total * cycles_per_byte / SIM_CYCLES_PER_S
    print(f"simulating the board bit by bit: about {_duration(estimate)} for {total:,} bytes "
          f"(a 100×100 frame takes about a minute)", file=sys.stderr, flush=True)
    progress = _progress(total)
    try:
        frames, cycles, received = link.run(frame_bytes, frames=args.frames,
                                            progress=progress)
    finally:
        progress.close()
    if len(frames) < args.frames:
        raise LinkTimeout(f"the simulated board returned {len(frames)} of {args.frames} frames")
    seconds = cycles / SIM_CLK_FREQ
    details = dict(mode="sim", clock_hz=SIM_CLK_FREQ, baud=SIM_BAUD, cycles=cycles,
                   bytes_received=len(received), wall_s=round(link.wall_s, 3))
    return frames, configs, seconds, details


def _duration(seconds):
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"


class _progress:
    """Bytes sent: a bar on a terminal, a line per quarter in a log."""

    def __init__(self, total):
        self._total, self._next, self._started = total, 0.25, time.perf_counter()
        self._bar = (tqdm(total=total, unit="B", unit_scale=True, desc="simulating",
                          file=sys.stderr) if sys.stderr.isatty() else None)

    def __call__(self, sent):
        if self._bar is not None:
            self._bar.update(sent - self._bar.n)
            return
        while sent >= self._next * self._total:
            print(f"simulating: {self._next:.0%} of the bytes sent after "
                  f"{time.perf_counter() - self._started:.0f} s", file=sys.stderr, flush=True)
            self._next += 0.25

    def close(self):
        if self._bar is not None:
            self._bar.close()


def _run_serial(args, asked, gray):
    _height, width = gray.shape
    with SerialLink(args.port, baud=args.baud, timeout=args.timeout) as link:
        # A 2×2 frame first: its start record says what the bitstream holds.
        probe, _, _ = link.exchange(encode_frame(np.zeros((2, 2), np.uint8), 0))
        if probe.start is None:
            raise LinkTimeout("the board's first reply was damaged; try again")
        board = probe.start.config()
        if width > board.max_width:
            raise ValueError(f"the image is {width} pixels wide; the board holds "
                             f"{board.max_width}")
        for unused in _unused_on(board, asked):
            print(f"note: {unused}", file=sys.stderr)
        configs = _frames(args, asked, gray, board)
        frames, seconds, received = [], 0.0, 0
        for config in configs:
            frame, elapsed, count = link.exchange(_encode(gray, config))
            frames.append(frame)
            seconds += elapsed
            received += count
    details = dict(mode="serial", port=args.port, baud=args.baud, bytes_received=received)
    return frames, configs, seconds, details


def main(argv=None):
    """Run the command line; returns the exit status: 0 when the corners are the golden
    model's, 1 when not or when the board fails, 2 for bad input or outputs that cannot be
    written, 130 when interrupted and 143 when terminated (nothing written unless the outputs
    were in place by then, which the line says).
    """
    parser = _arguments()
    out = None
    try:
        args = parser.parse_args(argv)
        out = OutputDir(args.out, names=OUTPUT_FILES)
        return _main(parser, args, out)
    except CUT_SHORT as stop:
        return cut_short(parser.prog, stop, written_so_far(out))


def _main(parser, args, out):
    if not 1 <= args.frames <= MAX_FRAMES:
        return _fail(parser, f"--frames must be in 1..{MAX_FRAMES}, not {args.frames}")
    if not MIN_BAUD <= args.baud <= MAX_BAUD:
        return _fail(parser, f"--baud must be in {MIN_BAUD}..{MAX_BAUD}, not {args.baud}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        return _fail(parser, f"--timeout must be a positive number of seconds, not {args.timeout}")
    hardware = sorted(given_options(args) & set(SIM_HARDWARE))
    if hardware and not args.sim:
        flags = ", ".join(f"--{name.replace('_', '-')}" for name in hardware)
        return _fail(parser, f"{flags}: only with --sim; a board's hardware is its bitstream's, "
                             f"which the board reports")
    try:
        out.check()
    except OutputError as e:
        return _fail(parser, f"--out {e}")
    try:
        gray = load_gray(args.image)
    except ImageError as e:
        return _fail(parser, str(e))
    height, width = gray.shape
    if width > 0xFFFF or height > 0xFFFF:
        return _fail(parser, f"{args.image}: {width}×{height} is larger than a frame can be")
    try:
        asked = from_args(args, replace(FRONT_END, max_width=width))
        if args.sim:
            frames, configs, seconds, details = _run_sim(args, asked, gray)
        else:
            frames, configs, seconds, details = _run_serial(args, asked, gray)
    except ValueError as e:
        return _fail(parser, str(e))
    except serial.SerialException as e:
        return _fail(parser, f"cannot use {args.port}: {e}")
    except (LinkTimeout, BoardFault) as e:
        return _fail(parser, str(e), code=1)

    expected_crc = pixel_crc(gray)
    for n, frame in enumerate(frames):
        problems = frame.problems(expected_crc, (width, height))
        if problems:
            return _fail(parser, f"frame {n + 1} came back bad: {'; '.join(problems)}", code=1)

    # The model runs the board's own design on the frames as sent; the first frame the board
    # took after the probe (or reset) used its header's threshold, as the model's first does.
    try:
        design = frames[-1].start.config()
    except BoardFault as e:
        return _fail(parser, str(e), code=1)
    sent = [design.at(threshold=c.threshold, budget=c.budget, all_maxima=c.all_maxima)
            for c in configs]
    model = harris_frames((gray, c) for c in sent)
    corners = frames[-1].corners
    bit_exact = all(np.array_equal(f.corners, m["corners"]) and f.threshold == m["threshold"]
                    for f, m in zip(frames, model))
    report = dict(
        width=width, height=height,
        config=sent[-1].to_json(),
        corners=int(len(corners)),
        thresholds=[int(f.threshold) for f in frames],
        frames=len(frames),
        seconds=round(seconds, 6),
        frame_rate_fps=round(len(frames) / seconds, 3),
        bit_exact=bool(bit_exact),
        link=details,
        files=list(out.files),
    )
    buffer = io.BytesIO()
    overlay_image(gray, corners).save(buffer, format="PNG")
    try:
        with out:
            for name, data in (("corners.csv", corners_csv(corners)),
                               ("overlay.png", buffer.getvalue()),
                               ("report.json", (json.dumps(report, indent=2) + "\n").encode())):
                out.write(name, data)
    except OutputError as e:
        return _fail(parser, f"--out {e}")
    print(f"{len(corners)} corners in a {width}×{height} frame, "
          f"{report['frame_rate_fps']:g} frames/s over the link"
          f"{' (simulated time)' if args.sim else ''}; "
          f"{'identical to' if report['bit_exact'] else 'DIFFERENT from'} the golden model; "
          f"written to {args.out}")
    return 0 if report["bit_exact"] else 1
