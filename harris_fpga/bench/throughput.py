"""Cycles per pixel and latency of the RTL, counted by the Verilator backend."""

from ..config import HarrisConfig
from ..gateware.fabric import Fabric
from ..sim.verilator import run_verilator
from .frames import frame

__all__ = ["DESIGN_WIDTHS", "STALL_SEED", "design_for", "measure_throughput"]

#: Line-buffer lengths of the designs the benchmark elaborates: each frame runs on the
#: shortest one that holds its lines, so a handful of compiled models serves every size.
DESIGN_WIDTHS = (320, 640, 1920)

#: Seed of every stalled run's pattern (:mod:`harris_fpga.sim.stalls`), so that a stalled
#: row's cycles are as deterministic as an unstalled one's.
STALL_SEED = 1


def design_for(width, gaussian=HarrisConfig.gaussian):
    """The configuration a ``width``-pixel frame is simulated with."""
    for max_width in DESIGN_WIDTHS:
        if width <= max_width:
            return HarrisConfig(max_width=max_width, gaussian=gaussian)
    raise ValueError(f"frames up to {DESIGN_WIDTHS[-1]} pixels wide are benchmarked, "
                     f"not {width}")


def measure_throughput(sizes, stalls, *, cache_dirs, log, config=None, fabric=Fabric()):
    """Simulate one frame of each size at each stall probability.

    Cycle counts do not vary from run to run, so each case is simulated once.

    Parameters
    ----------
    sizes : list of (int, int)
        Frame (width, height) pairs.
    stalls : list of float
        Probabilities of an input bubble and of output back-pressure per cycle.
    cache_dirs : dict
        ``HarrisConfig -> cache dir`` of compiled models; the default cache for the others.
    log : callable(str)
        Progress messages.
    config : HarrisConfig, optional
        The design to simulate; by default :func:`design_for` each frame's width.
    fabric : Fabric
        How the design is built: a board's, for that board's cycles.

    Returns
    -------
    list of dict
        ``width``, ``height``, ``max_width``, ``gaussian``, ``stall``, ``pixels``, ``cycles``
        (first pixel in to last output out), ``cycles_per_pixel``, ``latency_cycles`` (cycle at
        which the first pixel's outputs came out, the first pixel going in at cycle 0) and
        ``latency_lines``.
    """
    rows = []
    for width, height in sizes:
        gray = frame(width, height)
        design = design_for(width) if config is None else config
        for stall in stalls:
            log(f"throughput: {width}×{height}, stall {stall:g} (Verilator, max width "
                f"{design.max_width}, {design.gaussian}×{design.gaussian} window)")
            result = run_verilator(gray, design, stall=stall, seed=STALL_SEED,
                                   cache_dir=cache_dirs.get(design), fabric=fabric)
            latency = int(result.pixel_cycles[0, 0])
            rows.append(dict(width=width, height=height, max_width=design.max_width,
                             gaussian=design.gaussian, stall=stall, pixels=result.pixels,
                             cycles=int(result.cycles),
                             cycles_per_pixel=result.cycles_per_pixel, latency_cycles=latency,
                             latency_lines=latency / width))
    return rows
