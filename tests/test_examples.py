import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).parent.parent / "examples"


def test_instantiate_example_counts_the_pattern_corners(tmp_path):
    # The model finds 18 corners in the 32×24 pattern of 8×8 squares.
    run = subprocess.run([sys.executable, str(EXAMPLES / "instantiate.py"), str(tmp_path)],
                         capture_output=True, text=True, check=True)
    assert run.stdout.splitlines()[:2] == ["frame 1: 18 corners", "frame 2: 18 corners"]
    assert "module corner_counter" in (tmp_path / "corner_counter.v").read_text()
