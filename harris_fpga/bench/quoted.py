"""Published figures of other designs, quoted (not measured here) for comparison.

Each carries its source. The benchmark also puts this core's measured cycle counts at the
quoted clocks, which compares the designs at equal clock frequency.
"""

__all__ = ["SEED_ESTIMATE", "VITIS_CORNER_HARRIS"]

#: The seed design's own estimate: 10 clock cycles per pixel (4 arithmetic + 6 memory) at a
#: 6.5 ns clock, so 800 × 600 × 10 × 6.5 ns = 31 ms, about 32 frames/s.
SEED_ESTIMATE = dict(
    source="seed design report (estimate, not a measurement)",
    cycles_per_pixel=10, clock_ns=6.5, clock_mhz=1e3 / 6.5, frame=[800, 600],
    ms_per_frame=31, fps=32)

#: AMD Vitis Vision Library ``xf::cv::cornerHarris`` (HLS), published figures for 1920×1080
#: on a Zynq UltraScale+ with Sobel 3, box 3, NMS radius 1 and 1 pixel per clock.
VITIS_CORNER_HARRIS = dict(
    source="AMD Vitis Vision Library cornerHarris documentation (published figures)",
    device="Zynq UltraScale+", configuration="Sobel 3×3, box 3×3, NMS radius 1, NPC=1",
    pixels_per_clock=1, cycles_per_pixel=1, clock_mhz=300, frame=[1920, 1080],
    ms_per_frame=7, luts=3522, ffs=3254, bram18=33, dsps=10)
