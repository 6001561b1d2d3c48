import subprocess
import sys
from pathlib import Path

import numpy as np

from harris_fpga.model import harris_stages

EXAMPLES = Path(__file__).parent.parent / "examples"


def test_instantiate_example_counts_the_pattern_corners(tmp_path):
    yy, xx = np.mgrid[:24, :32]
    pattern = ((((xx >> 3) ^ (yy >> 3)) & 1) * 255).astype(np.uint8)
    want = int(harris_stages(pattern)["mask"].sum())
    run = subprocess.run([sys.executable, str(EXAMPLES / "instantiate.py"), str(tmp_path)],
                         capture_output=True, text=True, check=True)
    assert run.stdout.splitlines()[:2] == [f"frame 1: {want} corners", f"frame 2: {want} corners"]
    assert want > 0
    assert "module corner_counter" in (tmp_path / "corner_counter.v").read_text()
