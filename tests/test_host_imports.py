"""The host side (golden model, outputs, link host, command lines up to the simulation engine)
imports no Amaranth: its constants come from plain Python modules shared with the gateware.
"""

import subprocess
import sys

#: Every module a host program loads before it runs a simulation engine or builds a design.
HOST_MODULES = (
    "harris_fpga",
    "harris_fpga.cli_signals",
    "harris_fpga.cli_parser",
    "harris_fpga.config_args",
    "harris_fpga.commands",
    "harris_fpga.config",
    "harris_fpga.video_modes",
    "harris_fpga.widths",
    "harris_fpga.wire",
    "harris_fpga.tmds_tokens",
    "harris_fpga.dvi",
    "harris_fpga.scene_model",
    "harris_fpga.model",
    "harris_fpga.reference",
    "harris_fpga.image",
    "harris_fpga.frames",
    "harris_fpga.tracking",
    "harris_fpga.photos",
    "harris_fpga.outputs",
    "harris_fpga.sequence_outputs",
    "harris_fpga.dashboard",
    "harris_fpga.sequence_dashboard",
    "harris_fpga.link",
    "harris_fpga.link.protocol",
    "harris_fpga.link.serial_host",
    "harris_fpga.link.__main__",
    "harris_fpga.link.cli",
    "harris_fpga.sim",
    "harris_fpga.sim.__main__",
    "harris_fpga.sim.cli",
    "harris_fpga.sim.sequence_cli",
    "harris_fpga.sim.sequence_run",
    "harris_fpga.sim.choice",
    "harris_fpga.sim.golden",
    "harris_fpga.sim.model_cache",
    "harris_fpga.sim.result",
    "harris_fpga.sim.sequence",
    "harris_fpga.sim.stalls",
)

# Imports the modules one by one in a fresh interpreter and names the first that brings in
# Amaranth, so that a failure points at the import to fix.
_PROBE = """
import importlib, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
    if any(m == "amaranth" or m.startswith("amaranth.") for m in sys.modules):
        print(name)
        break
"""


def test_host_modules_import_no_amaranth():
    done = subprocess.run([sys.executable, "-c", _PROBE, *HOST_MODULES],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "", f"{done.stdout.strip()} imports Amaranth"


def test_the_probe_sees_amaranth():
    done = subprocess.run([sys.executable, "-c", _PROBE, "harris_fpga.fixedpoint"],
                          capture_output=True, text=True, timeout=300)
    assert done.stdout.strip() == "harris_fpga.fixedpoint"
