"""The detector's options on every command line: one name, range and meaning on each."""

from dataclasses import replace

import pytest

from harris_fpga.bitstream.options import board_parser
from harris_fpga.boards import icebreaker, ulx3s
from harris_fpga.config import FRONT_END, HarrisConfig
from harris_fpga.config_args import ConfigError, from_args, given_options, option_text
from harris_fpga.link.cli import _arguments as link_parser
from harris_fpga.sim.cli import build_parser as sim_parser

#: Each command's parser, the arguments it needs besides the detector's, and what it builds
#: and runs without options (the simulator's and the link's lines are the image's, 64 here).
COMMANDS = {
    "sim": (sim_parser, [], replace(FRONT_END, max_width=64)),
    "link": (link_parser, ["--sim", "image.png", "--out", "out"],
             replace(FRONT_END, max_width=64)),
    "icebreaker": (lambda: board_parser(board="icebreaker", defaults=icebreaker.DEFAULTS),
                   [], icebreaker.DEFAULTS.config),
    "ulx3s": (lambda: board_parser(board="ulx3s", defaults=ulx3s.DEFAULTS,
                                   variants=ulx3s.VARIANTS), [], ulx3s.DEFAULTS.config),
}
RUNS = ("sim", "link")


def _config(command, argv):
    make, extra, defaults = COMMANDS[command]
    return from_args(make().parse_args(extra + argv), defaults)


def _error(command, argv, capsys):
    """The one line a command's parser ends ``argv`` with, after ``error: ``."""
    make, extra, _ = COMMANDS[command]
    with pytest.raises(SystemExit) as exit_info:
        make().parse_args(extra + argv)
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    return lines[0].split(": error: ", 1)[1]


@pytest.mark.parametrize("command", COMMANDS)
def test_no_option_is_the_commands_defaults(command):
    assert _config(command, []) == COMMANDS[command][2]


# What README.md says each option does, as the configuration it builds.
@pytest.mark.parametrize("argv, wanted", [
    (["--cell", "0"], dict(cell=None)),
    (["--cell", "8", "--per-cell", "2"], dict(cell=8, per_cell=2)),
    (["--gaussian", "5", "--max-width", "640"], dict(gaussian=5, max_width=640)),
    (["--threshold", "100"], dict(threshold=100, budget=0)),     # fixed, the budget off
    (["--threshold", "100", "--budget", "12"], dict(threshold=100, budget=12)),
    (["--budget", "0"], dict(budget=0)),
    (["--all-maxima"], dict(all_maxima=True)),
])
def test_the_simulator_and_the_link_read_an_option_alike(argv, wanted):
    configs = {command: _config(command, argv) for command in RUNS}
    assert configs == {command: replace(COMMANDS[command][2], **wanted) for command in RUNS}


@pytest.mark.parametrize("command", ["icebreaker", "ulx3s"])
@pytest.mark.parametrize("argv, wanted", [
    (["--cell", "0"], dict(cell=None)),
    (["--cell", "16", "--per-cell", "3"], dict(cell=16, per_cell=3)),
    (["--no-subpixel", "--budget-unit"], dict(subpixel=False, budget_unit=True)),
    (["--subpixel", "--no-budget-unit"], dict(subpixel=True, budget_unit=False)),
    (["--gaussian", "5", "--max-width", "640"], dict(gaussian=5, max_width=640)),
])
def test_a_board_reads_its_options_as_the_simulator_does(command, argv, wanted):
    assert _config(command, argv) == replace(COMMANDS[command][2], **wanted)
    # Every option of the board's the simulator takes too means the same there.
    units = ("subpixel", "budget_unit")
    shared = [a for a in argv if a.lstrip("-").removeprefix("no-").replace("-", "_") not in units]
    assert ({k: getattr(_config("sim", shared), k) for k in wanted if k not in units}
            == {k: v for k, v in wanted.items() if k not in units})


@pytest.mark.parametrize("argv, message", [
    (["--cell", "1"], "argument --cell: must be 0 (no grid) or in 2..4096, not 1"),
    (["--cell", "4097"], "argument --cell: must be in 0..4096, not 4097"),
    (["--cell", "many"], "argument --cell: not an integer: 'many'"),
    (["--per-cell", "0"], "argument --per-cell: must be in 1..16, not 0"),
    (["--per-cell", "17"], "argument --per-cell: must be in 1..16, not 17"),
    (["--max-width", "1"], "argument --max-width: must be in 2..65535, not 1"),
    (["--max-width", "65536"], "argument --max-width: must be in 2..65535, not 65536"),
    (["--gaussian", "4"], "argument --gaussian: invalid choice: 4 (choose from 3, 5)"),
])
def test_a_bad_hardware_value_is_the_same_line_on_every_command(argv, message, capsys):
    assert {command: _error(command, argv, capsys) for command in COMMANDS} == \
        dict.fromkeys(COMMANDS, message)


@pytest.mark.parametrize("argv, message", [
    (["--threshold", "-1"], "argument --threshold: must be in 0..2147483647, not -1"),
    (["--threshold", str(2 ** 31)], "argument --threshold: must be in 0..2147483647, not "
                                    "2147483648"),
    (["--budget", "65536"], "argument --budget: must be in 0..65535, not 65536"),
    (["--budget", "lots"], "argument --budget: not an integer: 'lots'"),
])
def test_a_bad_run_time_value_is_the_same_line_on_both_runs(argv, message, capsys):
    assert {command: _error(command, argv, capsys) for command in RUNS} == \
        dict.fromkeys(RUNS, message)


@pytest.mark.parametrize("command", RUNS)
def test_all_maxima_without_a_grid_is_refused(command):
    with pytest.raises(ConfigError, match=r"^--all-maxima needs a grid to bypass: without one "
                                          r"\(--cell 0\) every local maximum is emitted"):
        _config(command, ["--cell", "0", "--all-maxima"])


@pytest.mark.parametrize("command", COMMANDS)
def test_per_cell_without_a_grid_is_kept_as_a_board_fit_offers_it(command):
    # The fit of a board offers `--cell 0` to a command line that gives --per-cell already.
    config = _config(command, ["--per-cell", "2", "--cell", "0"])
    assert (config.cell, config.per_cell, config.selects) == (None, 2, False)


def test_only_the_options_given_are_in_the_namespace():
    make = COMMANDS["ulx3s"][0]
    assert given_options(make().parse_args(["--cell", "0", "--no-subpixel"])) == {"cell",
                                                                                    "subpixel"}
    assert given_options(make().parse_args([])) == set()


@pytest.mark.parametrize("name, value, text", [
    ("cell", None, "--cell 0"), ("cell", 32, "--cell 32"), ("per_cell", 3, "--per-cell 3"),
    ("max_width", 1280, "--max-width 1280"), ("gaussian", 5, "--gaussian 5"),
    ("subpixel", False, "--no-subpixel"), ("budget_unit", True, "--budget-unit")])
def test_option_text_is_what_the_command_line_reads_back(name, value, text):
    assert option_text(name, value) == text
    config = _config("ulx3s", text.split())
    assert getattr(config, name) == value


def test_the_boards_defaults_are_configurations():
    assert isinstance(icebreaker.DEFAULTS.config, HarrisConfig)
    assert icebreaker.DEFAULTS.options() == dict(
        max_width=1024, gaussian=3, cell=None, per_cell=1, subpixel=False, budget_unit=False,
        clock_mhz=48.0, baud=3_000_000, seeds=(8, 3, 4, 5, 1, 2), variant=None)
    assert ulx3s.DEFAULTS.variant == "85F" and ulx3s.DEFAULTS.seeds == (3, 1, 2)
