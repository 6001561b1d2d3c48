"""The build flow shared by the board top-levels of :mod:`harris_fpga.boards`.

Each board file binds pins, a PLL and LEDs around
:class:`~harris_fpga.serial.top.SerialDetector` and hands the result to :func:`board_main`,
which parses the command line (:mod:`.options`), fits the configuration to the device
(:mod:`.estimate` counts what it needs, :mod:`.fit` chooses or refuses), runs Yosys and nextpnr
through amaranth-boards' platform one step at a time (:mod:`.toolchain` finds the tools,
:mod:`.steps` runs and times them, a seed sweep in parallel), writes ``report.json``
(:mod:`.report` reads nextpnr's results, :mod:`.netlist` checks the DSPs in Yosys's netlist),
prints a summary and optionally programs the board.
"""

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Sequence

from amaranth.build import Platform
from amaranth.hdl import Elaboratable, UnusedElaboratable

from ..config import HarrisConfig
from ..config_args import HARDWARE_OPTIONS, ConfigError, from_args, given_options
from ..outputs import temporary_sibling
from .estimate import Needs, platform_family, shortfall_text
from .fit import Fitter
from .netlist import read_netlist, unregistered_dsps
from .options import BoardDefaults, board_parser
from .report import DSP_TIMING, format_summary, parse_nextpnr, uart_figures
from .steps import run_plan
from .toolchain import use_yowasp_where_missing

__all__ = ["BoardDefaults", "BoardTop", "build_board", "board_main", "detector_config",
           "fit_options", "platform_family"]

#: What a board's ``make_top`` returns: the platform, the top-level, the detector's
#: configuration and the clock the PLL really makes, in Hz.
BoardTop = tuple[Platform, Elaboratable, HarrisConfig, float]

#: Name of the top-level design in the build directory.
NAME = "top"

#: Yosys warnings that are the toolchain talking to itself, shown as plain log lines. With
#: ``-dff`` (flip-flop-aware ABC9), ``abc9_ops`` wraps each flip-flop type in a boxed helper
#: module (``SB_DFF_$abc9_flop`` …) and a later pass that skips boxed modules warns about each
#: one; nothing of the design is dropped. Written without spaces, for the build script.
YOSYS_QUIET = ("-w", "Ignoring.boxed.module.*abc9_flop")


def _say(line):
    """Progress goes out at once, also when stdout is a file or a pipe."""
    print(line, flush=True)


def _write_json_atomic(path, obj):
    fd, temp = temporary_sibling(path)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")
        os.replace(temp, path)
    except BaseException:
        os.unlink(temp)
        raise


def build_board(platform: Platform, top: Elaboratable, *, board: str, out_dir: str,
                config: HarrisConfig, clock_hz: float, baud: int,
                synth_opts: Sequence[str] = (), pnr_opts: Sequence[str] = (),
                seeds: Sequence[int] = (1,), jobs: int | None = None,
                estimate: Needs | None = None, program: bool = False,
                log: Callable[[str], None] = _say) -> dict:
    """Synthesise, place and route ``top``, write ``out_dir/report.json``, maybe program.

    Parameters
    ----------
    platform : amaranth.build.Platform
        An amaranth-boards platform.
    top : Elaboratable
        The board top-level.
    board : str
        Name written to the report.
    out_dir : str
        Gets ``build/`` (the toolchain's files), the bitstream and ``report.json``.
    config : HarrisConfig
        The detector's parameters, for the report.
    clock_hz : float
        The core clock the design was built for.
    baud : int
        The UART rate, for the report.
    synth_opts : sequence of str
        Extra ``synth_*`` options (``-dsp`` maps iCE40 multipliers to SB_MAC16).
    pnr_opts : sequence of str
        Extra nextpnr options (``--opt-timing``).
    seeds : sequence of int
        nextpnr's placement seeds, tried in turn until one meets timing; the best placement
        is kept.
    jobs : int or None
        Sweep: place every seed, this many nextpnr processes at a time, and keep the best.
    estimate : Needs or None
        What the design was estimated to need before synthesis, for the report.
    program : bool
        Program the board after building.
    log : callable
        Receives each line of progress.

    Returns
    -------
    dict
        The report.

    Raises
    ------
    subprocess.CalledProcessError
        If a tool fails.
    """
    family = platform_family(platform)
    use_yowasp_where_missing()
    build_dir = os.path.join(out_dir, "build")
    os.makedirs(build_dir, exist_ok=True)
    start = time.perf_counter()
    # Timing failure is a result to report, not an error: nextpnr is told to finish anyway.
    # The netlist carries no source locations, so that editing a comment or moving code
    # leaves the netlist, and so placement and timing, as they were.
    log(f"{board}: elaborating the design")
    plan = platform.prepare(top, NAME, emit_src=False, synth_opts=" ".join(synth_opts),
                            yosys_opts=" ".join(YOSYS_QUIET),
                            nextpnr_opts=" ".join([f"--report {NAME}.report.json",
                                                   "--timing-allow-fail", *pnr_opts]))
    report_path = os.path.join(build_dir, f"{NAME}.report.json")
    log_path = os.path.join(build_dir, f"{NAME}.tim")

    def assess(report, nextpnr_log):
        # Met as far as nextpnr's figure goes; the DSPs' registers are checked after.
        results = parse_nextpnr(report, nextpnr_log, family=family)
        fmax = results["fmax_mhz"]
        return dict(met=fmax is not None and fmax >= clock_hz / 1e6, fmax_mhz=fmax,
                    critical_path=results["critical_path"])

    products, steps_s, placements = run_plan(plan, build_dir, log=log, seeds=seeds,
                                             assess=assess, jobs=jobs)
    build_s = time.perf_counter() - start

    results = parse_nextpnr(report_path, log_path, family=family)
    unregistered = unregistered_dsps(read_netlist(os.path.join(build_dir, f"{NAME}.json")))
    suffix = ".bin" if family == "ice40" else ".bit"
    bitstream = os.path.join(out_dir, f"{board}{suffix}")
    shutil.copyfile(os.path.join(build_dir, NAME + suffix), bitstream)
    report = dict(
        board=board,
        device=f"{platform.device}-{platform.package}",
        clock_mhz=round(clock_hz / 1e6, 3),
        fmax_mhz=results["fmax_mhz"],
        # Met only where nextpnr's figure covers every path: with a multiplier used
        # combinationally, part of a path runs where nextpnr does not time it.
        timing_met=(results["fmax_mhz"] is not None and results["fmax_mhz"] >= clock_hz / 1e6
                    and not unregistered),
        config=config.to_json(),
        baud=baud,
        luts=results["luts"], ffs=results["ffs"], brams=results["brams"], dsps=results["dsps"],
        clocks=results["clocks"],
        critical_path=results["critical_path"],
        seed=max(placements, key=lambda p: p["fmax_mhz"] or 0)["seed"],
        placements=placements,
        sweep=jobs is not None,
        estimate=estimate._asdict() if estimate is not None else None,
        dsp_timing=DSP_TIMING[family],
        unregistered_dsps=unregistered,
        uart=uart_figures(baud, config.max_width),
        synth_opts=list(synth_opts),
        pnr_opts=list(pnr_opts),
        bitstream=os.path.abspath(bitstream),
        build_s=round(build_s, 1),
        steps_s=steps_s,
    )
    _write_json_atomic(os.path.join(out_dir, "report.json"), report)
    if program:
        platform.toolchain_program(products, NAME)
    return report


def detector_config(args: argparse.Namespace) -> HarrisConfig:
    """The detector configuration of a board command line, every option filled in."""
    return HarrisConfig(**{name: getattr(args, name) for name in HARDWARE_OPTIONS})


def _collect_unused():
    """Collect the parts built for a configuration not built, without warning of them."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnusedElaboratable)
        gc.collect()


def _needs_line(device, need, capacity):
    """What the design needs of the device, in one line."""
    return (f"{device}: needs {need.brams} of {capacity.brams} block RAMs, {need.dsps} of "
            f"{capacity.dsps} DSP blocks, about {need.luts} of {capacity.luts} LUTs and "
            f"{need.ffs} of {capacity.ffs} flip-flops (±{need.rough:.0%})")


def fit_options(fitter: Fitter, given: set, base: str, log: Callable[[str], None] = _say):
    """The detector options to build: :attr:`Fitter.options` where they fit, else the largest
    configuration that fits with the options ``given`` kept (said in one line, ``base``'s
    defaults named as those that do not fit).

    Returns
    -------
    dict
        The options.

    Raises
    ------
    ValueError
        With the line that refuses the configuration, when nothing fits with ``given``.
    """
    if fitter.fits({}):
        return fitter.options
    chosen = fitter.largest(fixed=frozenset(given))
    if chosen is not None:
        log(fitter.note(chosen, base, given))
        return chosen
    refusal = fitter.refusal()
    if refusal is not None:
        raise ValueError(refusal)
    doubt = shortfall_text(fitter.device, fitter.needs({}), fitter.short({}, surely=False))
    log(f"{doubt[0].upper()}{doubt[1:]}, within the estimate's error: placement may fail")
    return fitter.options


def board_main(*, board: str, make_top: Callable[[argparse.Namespace], BoardTop],
               defaults: BoardDefaults, synth_opts: Sequence[str] = (),
               pnr_opts: Sequence[str] = (), variants: Iterable[str] | None = None,
               argv: list[str] | None = None) -> int:
    """The command line of a board file.

    Before anything is synthesised, the configuration is fitted to the device
    (:func:`fit_options`): options left out become the largest configuration that fits, a
    configuration the options given make too large is refused.

    Parameters
    ----------
    board : str
        Board name, for the report and the bitstream file.
    make_top : callable
        ``make_top(args) -> (platform, top, config, clock_hz)`` from the parsed arguments;
        ``clock_hz`` is the clock the PLL really makes.
    defaults : BoardDefaults
        The detector, clock, UART rate, seeds and variant built without options: the
        default variant's, the detector where it fits.
    synth_opts : sequence of str
        Default extra synthesis options.
    pnr_opts : sequence of str
        Default extra nextpnr options.
    variants : iterable of str or None
        Variant names; adds ``--variant`` (default ``defaults.variant``).
    argv : list[str] or None

    Returns
    -------
    int
        Exit code: 0 built (even if timing failed: the summary says so) or, with
        ``--estimate``, fitted; 1 a tool failed; 2 bad arguments, or a configuration that
        cannot fit the device.
    """
    parser = board_parser(board=board, defaults=defaults, synth_opts=synth_opts,
                          pnr_opts=pnr_opts, variants=variants)
    args = parser.parse_args(argv)
    if args.out is None and not args.estimate:
        parser.error("the following arguments are required: --out")
    given = given_options(args)
    try:
        config = from_args(args, defaults.config)
    except ConfigError as e:
        parser.error(str(e))
    args = argparse.Namespace(**vars(args)
                              | {name: getattr(config, name) for name in HARDWARE_OPTIONS})
    try:
        fitter = Fitter(make_top, args, synth_opts=args.synth_opts.split())
        options = fit_options(fitter, given, defaults.variant if variants else "board")
        estimate = fitter.needs(options)
    except ValueError as e:
        _collect_unused()
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    _say(_needs_line(fitter.device, estimate, fitter.capacity))
    if args.estimate:
        return 0
    # The fitter built this configuration already: it raises nothing now.
    args = argparse.Namespace(**vars(args) | options)
    platform, top, config, clock_hz = make_top(args)
    try:
        os.makedirs(os.path.join(args.out, "build"), exist_ok=True)
    except OSError as e:
        parser.exit(2, f"{parser.prog}: error: cannot create {args.out}: {e.strerror}\n")
    try:
        report = build_board(platform, top, board=board, out_dir=args.out, config=config,
                             clock_hz=clock_hz, baud=args.baud,
                             synth_opts=args.synth_opts.split(),
                             pnr_opts=args.pnr_opts.split(),
                             seeds=args.sweep or args.seeds,
                             jobs=args.jobs if args.sweep else None, estimate=estimate,
                             program=args.program)
    except subprocess.CalledProcessError as e:
        print(f"{parser.prog}: error: the toolchain failed ({e.cmd!r} returned {e.returncode}); "
              f"see {os.path.join(args.out, 'build')}", file=sys.stderr)
        return 1
    except FileNotFoundError as e:
        # A tool that is not installed (for --program: iceprog or openFPGALoader).
        print(f"{parser.prog}: error: {e.strerror}: {e.filename}", file=sys.stderr)
        return 1
    print(format_summary(report))
    return 0
