"""A tmpfs mounted for a test: an output directory on a mount point, or a disk that fills up."""

import contextlib
import shutil
import subprocess

import pytest


@contextlib.contextmanager
def tmpfs(path, size=None):
    """A tmpfs of ``size`` (e.g. ``"16k"``; tmpfs gives every file a whole 4 KiB page) mounted
    at ``path``, which is made; the test is skipped where mounting is not permitted (it needs
    root, or a container's CAP_SYS_ADMIN).
    """
    if shutil.which("mount") is None or shutil.which("umount") is None:
        pytest.skip("no mount command here")
    path.mkdir()
    options = ["-o", f"size={size}"] if size else []
    done = subprocess.run(["mount", "-t", "tmpfs", *options, "tmpfs", str(path)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)
