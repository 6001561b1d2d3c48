"""A camera's sequence through the Verilator model: how fast a long run simulates, in what
memory, and whether the core keeps up with the camera.

A synthetic moving scene (the bundled photo scaled up and panned diagonally across) streams
through one Verilator process at a video mode's timing, with the main command's design (grid
selection, sub-pixel offsets, a budget of 500 corners) and the budget carried from frame to
frame; only the last frame's taps are captured, as a long run that shows its last frame does.
Every frame's corners and threshold, and the last frame's stages, are checked against the
golden model as the frames come out (:func:`harris_fpga.model.harris_frames`), in this
process while the harness runs on in its own.
"""

import os
import resource
import time
from dataclasses import replace

import numpy as np
from PIL import Image

from ..config import FRONT_END
from ..image import default_image_path, load_gray
from ..model import STAGES, harris_frames, primed_threshold
from ..sim.sequence import simulate_sequence
from ..sim.verilator import compile_model, model_is_cached
from ..video_modes import MODES

__all__ = ["FRAMES", "MODE", "panned_scene", "measure_sequence", "table"]

#: Frames of a full run: five seconds of 640×480 at 60 Hz.
FRAMES = 300
#: The camera's timing in a full run.
MODE = MODES["640x480@60"]
#: How much larger than a frame the scene is, along each axis.
_SCENE_SCALE = 1.5


def panned_scene(count, width, height):
    """``count`` ``width``×``height`` frames of the bundled photo, scaled to 1.5 times the
    frame and panned from its top-left corner to its bottom-right, one frame at a time.
    """
    photo = Image.fromarray(load_gray(default_image_path()))
    scene = np.asarray(photo.resize((round(width * _SCENE_SCALE), round(height * _SCENE_SCALE)),
                                    Image.Resampling.LANCZOS), dtype=np.uint8)
    xs = np.linspace(0, scene.shape[1] - width, count).round().astype(int)
    ys = np.linspace(0, scene.shape[0] - height, count).round().astype(int)
    for x, y in zip(xs, ys):
        yield np.ascontiguousarray(scene[y:y + height, x:x + width])


def _frames(count, width, height, config):
    """The sequence with its run-time parameters, the first frame's threshold primed as the
    command lines prime it.
    """
    scene = panned_scene(count, width, height)
    first = next(scene)
    yield first, config.at(threshold=primed_threshold(first, config))
    for gray in scene:
        yield gray, config


def _peak_rss():
    """Peak resident memory of this process and of its largest finished child, in bytes."""
    return {who: resource.getrusage(which).ru_maxrss * 1024
            for who, which in (("self", resource.RUSAGE_SELF),
                               ("children", resource.RUSAGE_CHILDREN))}


def _children_cpu():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure_sequence(log, *, frames=FRAMES, mode=MODE, size=None, config=FRONT_END,
                     cache_dir=None):
    """Run the sequence once, timing it, and check every frame against the golden model.

    Parameters
    ----------
    log : callable(str)
    frames : int
        Length of the sequence.
    mode : VideoMode
        The camera's timing.
    size : (int, int), optional
        (width, height) of the frames; the mode's active area by default.
    config : HarrisConfig
        The design; its line buffers are made the frames' width.
    cache_dir : path-like, optional
        Where the model is compiled (an empty folder times a first compile).

    Returns
    -------
    dict
        ``mode``, ``mode_total``, ``frame``, ``frames``, ``config``, ``load_average`` (at the
        start); ``compile_s`` (0 when the model was cached), ``compiled`` (whether it was
        compiled here), ``run_s`` (the sequence, from its first frame in to its last result),
        ``wall_s`` (both), ``golden_s`` (of the run, the golden model's checks),
        ``harness_cpu_s`` (the harness process's user and system seconds), ``host_cpu_s``
        (this process's, in the run: the log's decoding and the checks); ``active_pixels``,
        ``cycles`` (the last frame's closing record's cycle + 1), ``pixels_per_s`` and
        ``cycles_per_s`` (over ``run_s``), ``pixels_per_cpu_s`` and ``cycles_per_cpu_s``
        (over the harness's CPU seconds: the rate of an idle core); ``peak_rss_bytes``
        (``self`` and ``children``: the largest finished child, the compiler's if it ran);
        ``input_stalls`` (every frame's), ``frames_stalled``, ``max_frame_stalls``,
        ``first_stall`` (``frame``, ``cycle``, or None); ``corners`` (min, median, max per
        frame); ``thresholds`` (first and last); ``bit_exact`` (every frame's corners and
        threshold), ``tapped_bit_exact`` (the last frame's stages) and ``mismatched_frames``.
    """
    width, height = size or (mode.width, mode.height)
    config = replace(config, max_width=width)
    out = dict(mode=mode.name, mode_total=[mode.h_total, mode.v_total], frame=[width, height],
               frames=frames, config=config.to_json(), load_average=os.getloadavg()[0])
    cached = model_is_cached(config, cache_dir)
    log(f"sequence: {'cached' if cached else 'compiling'} the Verilator model "
        f"(max width {width})")
    started = time.perf_counter()
    compile_model(config, cache_dir)
    compile_s = time.perf_counter() - started

    log(f"sequence: {frames} frames of {width}×{height} at {mode.name} timing")
    golden = harris_frames(_frames(frames, width, height, config))
    stalls, corners, thresholds, mismatched = [], [], [], []
    tapped_exact = False
    first_stall = None
    golden_s = last_cycle = 0
    cpu, host = _children_cpu(), time.process_time()
    begun = time.perf_counter()
    for result in simulate_sequence(_frames(frames, width, height, config), config,
                                    backend="verilator", mode=mode, cache_dir=cache_dir,
                                    taps=lambda index: index == frames - 1):
        checked = time.perf_counter()
        want = next(golden)
        if not (np.array_equal(result.corners, want["corners"])
                and result.threshold == want["threshold"]):
            mismatched.append(result.index)
        if result.stages is not None:
            tapped_exact = all(np.array_equal(result.stages[name], want["stages"][name])
                               for name in STAGES)
        golden_s += time.perf_counter() - checked
        stalls.append(result.input_stalls)
        if first_stall is None and result.first_stall_cycle is not None:
            first_stall = dict(frame=result.index, cycle=result.first_stall_cycle)
        corners.append(len(result.corners))
        thresholds.append(result.threshold)
        last_cycle = result.end_cycle
        if result.index % 50 == 49:
            log(f"sequence: {result.index + 1} frames")
    run_s = time.perf_counter() - begun
    harness_cpu, host_cpu = _children_cpu() - cpu, time.process_time() - host
    pixels, cycles = frames * width * height, last_cycle + 1
    out.update(
        compile_s=0.0 if cached else compile_s, compiled=not cached, run_s=run_s,
        wall_s=compile_s + run_s, golden_s=golden_s, harness_cpu_s=harness_cpu,
        host_cpu_s=host_cpu,
        active_pixels=pixels, cycles=cycles, pixels_per_s=pixels / run_s,
        cycles_per_s=cycles / run_s, pixels_per_cpu_s=pixels / harness_cpu,
        cycles_per_cpu_s=cycles / harness_cpu, peak_rss_bytes=_peak_rss(),
        input_stalls=int(sum(stalls)), frames_stalled=sum(1 for s in stalls if s),
        max_frame_stalls=max(stalls), first_stall=first_stall,
        corners=dict(min=min(corners), median=float(np.median(corners)), max=max(corners)),
        thresholds=dict(first=thresholds[0], last=thresholds[-1]),
        bit_exact=not mismatched and len(corners) == frames, tapped_bit_exact=tapped_exact,
        mismatched_frames=mismatched[:10])
    return out


def table(figures):
    """The figures as Markdown: the run, then its rates, memory, stalls and agreement."""
    w, h = figures["frame"]
    cfg = figures["config"]
    gib = lambda b: f"{b / 2 ** 30:.2f}"
    stall = figures["first_stall"]
    rows = [
        ("Sequence", f"{figures['frames']} frames of {w}×{h} at {figures['mode']} timing "
                     f"({figures['mode_total'][0]}×{figures['mode_total'][1]} total), taps "
                     f"of the last only"),
        ("Design", f"{cfg['max_width']}-pixel line buffers, {cfg['gaussian']}×{cfg['gaussian']}"
                   f" window, {cfg['cell']}-pixel cells keeping {cfg['per_cell']}, sub-pixel "
                   f"{'on' if cfg['subpixel'] else 'off'}, budget {cfg['budget']}"),
        ("Wall time (s)", f"{figures['wall_s']:.1f}: compile {figures['compile_s']:.1f}"
                          f"{'' if figures['compiled'] else ' (cached)'}, run "
                          f"{figures['run_s']:.1f} (golden checks {figures['golden_s']:.1f}, "
                          f"beside it)"),
        ("CPU (s): harness; this process (decoding, checks)",
         f"{figures['harness_cpu_s']:.1f}; {figures['host_cpu_s']:.1f}"),
        ("Simulated pixels/s (wall; per CPU second)",
         f"**{figures['pixels_per_s']:,.0f}**; {figures['pixels_per_cpu_s']:,.0f}"),
        ("Simulated cycles/s (wall; per CPU second)",
         f"{figures['cycles_per_s']:,.0f}; {figures['cycles_per_cpu_s']:,.0f}"),
        ("Peak memory (GiB): this process; largest child",
         f"{gib(figures['peak_rss_bytes']['self'])}; "
         f"{gib(figures['peak_rss_bytes']['children'])}"),
        ("Input stalls", f"{figures['input_stalls']:,} in {figures['frames']} frames"
                         + (f", in {figures['frames_stalled']} of them (at most "
                            f"{figures['max_frame_stalls']:,} in one); the first at cycle "
                            f"{stall['cycle']:,}, frame {stall['frame']}" if stall else "")),
        ("Corners per frame (min, median, max)",
         f"{figures['corners']['min']}, {figures['corners']['median']:g}, "
         f"{figures['corners']['max']}"),
        ("Bit-exact (every frame's corners and threshold; the last frame's stages)",
         f"{'yes' if figures['bit_exact'] else '**no**'}; "
         f"{'yes' if figures['tapped_bit_exact'] else '**no**'}"),
    ]
    return (f"Load average {figures['load_average']:.1f} at the start.\n\n"
            + "|  |  |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows) + "\n")
