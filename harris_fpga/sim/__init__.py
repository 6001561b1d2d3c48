"""Cycle-accurate simulation of the detector, in Amaranth's simulator or in Verilator."""

import numpy as np

from ..config import HarrisConfig
from .result import SimResult

__all__ = ["simulate", "SimResult", "BACKENDS"]

BACKENDS = ("pysim", "verilator")


def simulate(gray, config=HarrisConfig(), backend="pysim", stall=0.0, seed=0, progress=None,
             vcd=None):
    """Stream one frame through the RTL and capture every stage and the corner stream.

    Parameters
    ----------
    gray : numpy.ndarray
        2-D uint8 image, at most ``config.max_width`` wide.
    config : HarrisConfig
    backend : str
        ``"pysim"`` (Amaranth's simulator) or ``"verilator"`` (the exported Verilog, compiled).
    stall : float
        Per-cycle probability of an input bubble and, independently, of output back-pressure.
    seed : int
        Seed of the stall pattern.
    progress : callable(rows_done, partial SimResult), optional
        Called as each row of taps comes out. The partial result's arrays are the engine's
        own, filled up to that row: copy what must outlive the call.
    vcd : str, optional
        Waveform file (pysim only).

    Returns
    -------
    SimResult
    """
    gray = np.asarray(gray)
    if gray.ndim != 2 or gray.dtype != np.uint8 or gray.size == 0:
        raise ValueError(f"gray must be a non-empty 2-D uint8 array, not {gray.dtype} {gray.shape}")
    if gray.shape[1] > config.max_width:
        raise ValueError(f"image is {gray.shape[1]} pixels wide, more than max_width "
                         f"{config.max_width}")
    if not 0.0 <= stall < 1.0:
        raise ValueError(f"stall must be a probability in [0, 1), not {stall!r}")
    if backend == "pysim":
        from .pysim import run_pysim
        return run_pysim(gray, config, stall=stall, seed=seed, progress=progress, vcd=vcd)
    if backend == "verilator":
        if vcd:
            raise ValueError("a VCD waveform is only written by the pysim backend")
        from .verilator import run_verilator
        return run_verilator(gray, config, stall=stall, seed=seed, progress=progress)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
