"""Every file of the package that is not Python ships in an installed (non-editable) package.

The C++ harnesses and the header they share are compiled from the installed package's folder,
so a file left out of ``package-data`` works in a checkout and fails after ``pip install .``.
"""

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "harris_fpga"


def test_every_data_file_is_package_data():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = pyproject["tool"]["setuptools"]["package-data"]["harris_fpga"]
    files = [path.relative_to(PACKAGE).as_posix() for path in PACKAGE.rglob("*")
             if path.is_file() and path.suffix not in (".py", ".pyc")
             and "__pycache__" not in path.parts]
    assert {"sim/harness.cpp", "sim/stream_drive.h", "bitstream/gatelevel.cpp",
            "bitstream/gatelevel_link.cpp"} <= set(files)
    missing = [f for f in files if not any(fnmatch.fnmatch(f, p) for p in patterns)]
    assert missing == []
