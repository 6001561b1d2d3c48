"""docs/performance.md's deterministic rows against a fresh simulation of the design as it is.

Cycle counts and latencies do not vary from run to run: the throughput table's, stalled rows
included (the benchmark draws every stall pattern from one seed, ``STALL_SEED``, which these
runs use too), the comparison's figures derived from them at the quoted clocks, and the
cycles of the pysim rate's band (Verilator's cycles are pysim's, cycle for cycle). Each is
simulated again here with Verilator, in seconds once the models are cached, so a page
generated for an older design fails. The other rows are timed, or a board build's (the frame
rates at fmax divide a build's measured fmax by cycles), or minutes of simulation (the camera
sequence's 300 frames), and are not re-derived.

Slow: the test run's own model cache starts empty, and the benchmark's 1920-pixel design is
compiled for this test alone (the 320- and 640-pixel ones are the simulator tests' too).
"""

import pytest

from harris_fpga.bench.frames import frame
from harris_fpga.bench.pysim_rate import band_designs
from harris_fpga.bench.quoted import SEED_ESTIMATE, VITIS_CORNER_HARRIS
from harris_fpga.bench.run import STALLS, plan
from harris_fpga.bench.throughput import STALL_SEED, design_for
from harris_fpga.image import default_image_path, load_gray
from harris_fpga.photos import centre_crop
from harris_fpga.sim.verilator import run_verilator

from .page import PAGE, number, sections, table_rows

pytestmark = pytest.mark.slow(minutes=2)

SECTIONS = sections(PAGE.read_text(encoding="utf-8"))


def _throughput_rows():
    rows = []
    for cells in table_rows(SECTIONS["Throughput and latency"]):
        size, line_buffers, window, stall, cycles, per_pixel, latency, lines = cells
        width, height = (int(v) for v in size.split("×"))
        rows.append(dict(width=width, height=height, max_width=int(line_buffers),
                         gaussian=int(window.split("×")[0]), stall=float(stall),
                         cycles=int(number(cycles)), cycles_per_pixel=per_pixel,
                         latency=int(number(latency)), latency_lines=lines))
    return rows


THROUGHPUT = _throughput_rows()


def test_the_page_is_a_full_run_of_every_frame_and_stall():
    full = plan(quick=False, tiny=False)
    assert [(r["width"], r["height"], r["stall"]) for r in THROUGHPUT] == [
        (w, h, s) for w, h in full.frames for s in STALLS]


@pytest.fixture(scope="module")
def fresh():
    """Each throughput row simulated now, as the benchmark simulates it."""
    runs = {}
    for r in THROUGHPUT:
        config = design_for(r["width"])
        result = run_verilator(frame(r["width"], r["height"]), config, stall=r["stall"],
                               seed=STALL_SEED)
        runs[r["width"], r["height"], r["stall"]] = config, result
    return runs


@pytest.mark.parametrize("row", THROUGHPUT, ids=lambda r: f"{r['width']}x{r['height']}"
                                                          f"-stall{r['stall']:g}")
def test_throughput_row(fresh, row):
    config, result = fresh[row["width"], row["height"], row["stall"]]
    assert (row["max_width"], row["gaussian"]) == (config.max_width, config.gaussian)
    latency = int(result.pixel_cycles[0, 0])
    assert (row["cycles"], row["latency"]) == (int(result.cycles), latency)
    pixels = row["width"] * row["height"]
    assert row["cycles_per_pixel"] == f"{result.cycles / pixels:.4f}"
    assert row["latency_lines"] == f"{latency / row['width']:.2f}"


def test_comparison_at_the_quoted_clocks(fresh):
    rows = {cells[0]: cells[1] for cells in table_rows(SECTIONS["Comparison"])}
    widest = max(THROUGHPUT, key=lambda r: r["width"] * r["height"])
    _, result = fresh[widest["width"], widest["height"], 0.0]
    per_pixel = result.cycles / (widest["width"] * widest["height"])
    assert rows["Cycles per pixel"].startswith(
        f"{per_pixel:.4f} ({widest['width']}×{widest['height']}, latency included)")
    for quoted in (SEED_ESTIMATE, VITIS_CORNER_HARRIS):
        width, height = quoted["frame"]
        _, at = fresh[width, height, 0.0]
        ms = at.cycles / (quoted["clock_mhz"] * 1e3)
        assert rows[f"{width}×{height} frame"].startswith(
            f"{ms:.2f} ms ({1e3 / ms:.0f} fps) at {quoted['clock_mhz']:.1f} MHz")


def test_pysim_rate_band_cycles():
    # The band the section's runs simulate, in Verilator: the same cycles as in pysim.
    rows = table_rows(SECTIONS["Amaranth simulator rate behind the engine choice"])
    page = [int(number(cells[3])) for cells in rows]
    gray = load_gray(default_image_path())
    band = centre_crop(gray, gray.shape[1], plan(quick=False, tiny=False).pysim_band[1])
    designs = band_designs(gray)
    cycles = [int(run_verilator(band, designs[key]).cycles) for key in ("front_end", "plain")]
    assert page == cycles
