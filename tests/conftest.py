import os

import platformdirs
import pytest


@pytest.fixture(scope="session", autouse=True)
def model_cache(tmp_path_factory):
    """Compiled simulators go to a cache of the test run's own, never the user's ~/.cache.

    pytest-xdist gives each worker its own base temp dir; their parent is the run's, so the
    workers share one cache (its build lock makes a second worker wait rather than compile).
    The YoWASP tools keep the cache they would have had (it follows ``XDG_CACHE_HOME``
    otherwise): their WebAssembly takes minutes to compile, which every run would then repeat.
    """
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    patch = pytest.MonkeyPatch()
    if "YOWASP_CACHE_DIR" not in os.environ:
        patch.setenv("YOWASP_CACHE_DIR", platformdirs.user_cache_dir("YoWASP", appauthor=False))
    patch.setenv("XDG_CACHE_HOME", str(base / "cache"))
    yield base / "cache"
    patch.undo()


def _minutes(item):
    """A test's expected minutes: ``@pytest.mark.slow(minutes=M)``, 1 for a plain ``slow``;
    none for a test its marks skip, which takes no time.
    """
    marker = item.get_closest_marker("slow")
    return 0 if marker is None or _skipped(item) else marker.kwargs.get("minutes", 1)


def _skipped(item):
    """Whether the test's marks skip it before it runs: a ``skip``, or a ``skipif`` whose
    condition is already decided (a string condition is only evaluated when the test runs).
    """
    if item.get_closest_marker("skip") is not None:
        return True
    return any(condition is True
               for mark in item.iter_markers("skipif")
               for condition in (*mark.args, mark.kwargs.get("condition")))


def pytest_collection_modifyitems(items):
    """Order the tests so that pytest-xdist's workers each start on a long one.

    With ``--dist worksteal`` (pyproject.toml) the first of ``n`` workers is given the first
    ``len // n`` tests, the next the next share, and so on; a worker that runs out takes half
    of another's queue, but never the test it is running, nor the one next in line. So the
    slow tests are dealt out longest first, each to the share with the fewest minutes so far,
    at the front of its share; the others follow in their collection order.
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    sizes, left = [], len(items)
    for k in range(workers):
        sizes.append(left // (workers - k))
        left -= sizes[-1]
    shares, load = [[] for _ in sizes], [0] * workers
    for item in sorted((i for i in items if _minutes(i)), key=_minutes, reverse=True):
        k = min((k for k in range(workers) if len(shares[k]) < sizes[k]), key=load.__getitem__)
        shares[k].append(item)
        load[k] += _minutes(item)
    rest = iter(i for i in items if not _minutes(i))
    for share, size in zip(shares, sizes):
        share.extend(next(rest) for _ in range(size - len(share)))
    items[:] = [item for share in shares for item in share]
