"""What a board's design needs of its device, before synthesis, against the block RAM
geometries of the data sheets and against Yosys's own mapping; and the builds it refuses or
fits to a smaller variant.
"""

import argparse
import os
import re
import subprocess

import pytest

import harris_fpga.bitstream
from harris_fpga.bitstream import board_main, fit_options
from harris_fpga.bitstream.estimate import DEVICES, block_rams, needs
from harris_fpga.bitstream.fit import FIT_OPTIONS, Fitter
from harris_fpga.bitstream.options import board_parser
from harris_fpga.bitstream.toolchain import use_yowasp_where_missing
from harris_fpga.boards import board_args, icebreaker, ulx3s
from harris_fpga.config_args import given_options

BOARDS = {"icebreaker": icebreaker, "ulx3s": ulx3s}


@pytest.mark.parametrize("family, width, depth, blocks", [
    # iCE40 EBR: 4 kbit as 256×16, 512×8, 1024×4 or 2048×2.
    ("ice40", 32, 1024, 8),      # 8 blocks of 1024×4
    ("ice40", 10, 255, 1),       # one 256×16
    ("ice40", 3, 1024, 1),       # one 1024×4
    ("ice40", 32, 1280, 10),     # 2 × 5 blocks of 256×16
    ("ice40", 1, 4096, 2),       # 2 blocks of 2048×2
    # ECP5 DP16KD: 18 kbit as 16K×1 … 1K×18, 512×36 as a simple dual port.
    ("ecp5", 36, 512, 1),
    ("ecp5", 18, 1024, 1),
    ("ecp5", 180, 1920, 20),     # 20 blocks of 2K×9
    ("ecp5", 1, 16384, 1),
    ("ecp5", 37, 512, 2),
    ("ecp5", 2, 16385, 3),       # past 16K words: 3 blocks of 8K×2
])
def test_block_rams_per_geometry(family, width, depth, blocks):
    assert block_rams(width, depth, family) == blocks


def _board_needs(name, **options):
    board = BOARDS[name]
    platform, top, _, _ = board.make_top(board_args(name, **options))
    return needs(top, platform, synth_opts=board.SYNTH_OPTS)


def test_estimate_matches_yosys_on_an_ice40_grid(tmp_path):
    # A configuration the board does not build, so that its memories map otherwise than the
    # default build's (which CI's full build checks): 640-pixel lines in part-used block RAMs,
    # the grid selection's banks behind registered inputs. Yosys runs only up to its mapping
    # of memories and multipliers, which takes seconds.
    options = dict(max_width=640, cell=32, per_cell=2)
    estimate = _board_needs("icebreaker", **options)
    platform, top, _, _ = icebreaker.make_top(board_args("icebreaker", **options))
    plan = platform.prepare(top, "top")
    (tmp_path / "top.il").write_text(plan.files["top.il"])
    use_yowasp_where_missing()
    script = (f"read_rtlil top.il; synth_ice40 {' '.join(icebreaker.SYNTH_OPTS)} -top top "
              f"-run begin:map_ffram; tee -o stat.txt stat")
    subprocess.run([os.environ.get("YOSYS", "yosys"), "-q", "-p", script], cwd=tmp_path, check=True,
                   stdout=subprocess.DEVNULL)
    stat = (tmp_path / "stat.txt").read_text()
    cells = {name: int(n) for n, name in re.findall(r"^\s+(\d+)\s+(SB_\w+)\s*$", stat, re.M)}
    assert (estimate.brams, estimate.dsps) == (cells["SB_RAM40_4K"], cells["SB_MAC16"])
    assert estimate.brams == 38 > DEVICES["iCE40UP5K"].brams


def _exit(argv, board="ulx3s"):
    """board_main's exit status (returned or raised) for ``argv``."""
    module = BOARDS[board]
    try:
        return board_main(board=board, make_top=module.make_top, defaults=module.DEFAULTS,
                          synth_opts=module.SYNTH_OPTS,
                          variants=getattr(module, "VARIANTS", None), argv=argv)
    except SystemExit as e:
        return e.code


@pytest.fixture
def no_build(monkeypatch):
    """A build that starts fails the test at once, instead of running for minutes."""
    def build_board(*args, **kwargs):
        raise AssertionError("the build started")
    monkeypatch.setattr(harris_fpga.bitstream, "build_board", build_board)


#: The 85F's defaults, every one given, so that none is fitted to the device.
EIGHTY_FIVE = ["--max-width", "1920", "--gaussian", "5", "--cell", "32", "--per-cell", "8",
               "--subpixel", "--budget-unit"]


# A dozen elaborations of the ULX3S's design, about a second each (30 s at a load average of
# 10): the search for what fits.
@pytest.mark.slow(minutes=1)
def test_a_configuration_that_cannot_fit_is_refused_at_once(tmp_path, capsys, no_build):
    out = tmp_path / "out"
    assert _exit(["--variant", "25F", *EIGHTY_FIVE, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert ("error: the LFE5U-25F has 56 block RAMs, this configuration needs 83: "
            in err[0]), err
    assert not out.exists()
    # Each option the line offers makes it fit, by the same estimate.
    offered = re.findall(r"`([^`]+)`", err[0])
    assert offered
    for option in offered:
        assert _exit(["--variant", "25F", *EIGHTY_FIVE, *option.split(), "--estimate"]) == 0


# Two dozen elaborations of the ULX3S's design (50 s at a load average of 10): each variant's
# search for its defaults, and the check of what it chose.
@pytest.mark.slow(minutes=1)
def test_each_variant_builds_its_largest_fitting_defaults(capsys, no_build):
    # Every documented variant fits with its defaults: the 85F's where they fit, else the
    # largest configuration that does, in one line.
    for variant in ulx3s.VARIANTS:
        assert _exit(["--variant", variant, "--estimate"]) == 0
        out = capsys.readouterr().out.splitlines()
        device = f"LFE5U-{variant}"
        capacity = DEVICES[device]
        chosen = ulx3s.DEFAULTS.options()
        if variant in ("12F", "25F"):
            note, = [line for line in out if "defaults" in line]
            assert note.startswith(f"{device}: defaults --") and "(the 85F's do not fit: " in note
            # The note's options, as the command line reads them.
            options = note.split("(")[0].split(": defaults ")[1].split()
            parsed = board_parser(board="ulx3s", defaults=ulx3s.DEFAULTS,
                                  variants=ulx3s.VARIANTS).parse_args(options)
            chosen |= {key: getattr(parsed, key) for key in given_options(parsed)}
        else:
            assert not any("defaults" in line for line in out)
        fitter = Fitter(ulx3s.make_top, argparse.Namespace(**vars(board_args("ulx3s"))
                                                           | {"variant": variant}
                                                           | {k: chosen[k] for k in FIT_OPTIONS}))
        need = fitter.needs({})
        assert need.brams <= capacity.brams and need.dsps <= capacity.dsps
        assert f"needs {need.brams} of {capacity.brams} block RAMs" in out[-1]
        if chosen["per_cell"] < ulx3s.DEFAULTS.config.per_cell:
            # The largest: one corner more per cell does not fit.
            assert not fitter.fits({"per_cell": chosen["per_cell"] + 1})


def test_a_configuration_within_the_estimates_error_is_built_with_a_warning():
    # The options all given, and LUTs 5 % over the estimate: neither surely short, nor surely
    # enough.
    fitter = Fitter(icebreaker.make_top, board_args("icebreaker"))
    need = fitter.needs({})
    fitter.capacity = fitter.capacity._replace(luts=round(need.luts * 1.05))
    lines = []
    assert fit_options(fitter, set(FIT_OPTIONS), "board", log=lines.append) == fitter.options
    assert lines == [f"The iCE40UP5K has {fitter.capacity.luts} LUTs, this configuration needs "
                     f"about {need.luts} (estimated to ±10%), within the estimate's error: "
                     f"placement may fail"]
    # 15 % short of the estimate is surely short.
    fitter.capacity = fitter.capacity._replace(luts=round(need.luts * 0.85))
    with pytest.raises(ValueError, match=f"the iCE40UP5K has {fitter.capacity.luts} LUTs, "
                                         f"this configuration needs about {need.luts}"):
        fit_options(fitter, set(FIT_OPTIONS), "board", log=lines.append)
