import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def model_cache(tmp_path_factory):
    """Compiled simulators go to a cache of the test run's own, never the user's ~/.cache.

    pytest-xdist gives each worker its own base temp dir; their parent is the run's, so the
    workers share one cache (its build lock makes a second worker wait rather than compile).
    """
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    patch = pytest.MonkeyPatch()
    patch.setenv("XDG_CACHE_HOME", str(base / "cache"))
    yield base / "cache"
    patch.undo()
