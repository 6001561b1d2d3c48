"""The folder of compiled Verilator models: its locks, its seals, and its failures in one line.

Models are built in ``.build-*`` folders beside the finished ones and renamed into place. Each
build folder is locked (``flock`` on the folder itself) for as long as its build runs, and is
made and locked under the cache's own lock, so a folder whose lock is free belongs to a process
that is gone (one killed mid-build, by SIGKILL or a crash, which has no chance to remove it):
the next run removes it, while a build running beside it keeps its folder.

A finished entry is sealed with the SHA-256 of its files (``contents.sha256``, in the format of
``sha256sum``), checked when a process first uses the entry, and again whenever a file's size,
inode or modification time has changed: a file truncated, overwritten or lost since (a full
disk while it was written back, a crash, a stray command) is found before anything runs it, and
the entry is built again.

A cache that cannot be written (a read-only file system, ``XDG_CACHE_HOME`` naming a file, a
disk with no space left) is the user's to fix, so it raises :class:`CacheError`, whose message
is the one line a command line prints, rather than a tool's failure deep inside the build.
"""

import contextlib
import errno
import fcntl
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["CacheError", "BuildFailed", "default_cache_dir", "reported", "locked", "work_dir",
           "clean_stale", "seal", "place", "intact"]

#: The seal of a finished entry.
SEAL = "contents.sha256"
#: Prefix of the folders builds run in.
_BUILDING = ".build-"
#: The cache's own lock: held while a build folder is made and locked, and while stale ones are
#: removed.
_LOCK = ".lock"
#: Free space below which a failed build step is put down to the disk. Not all tools say so:
#: Yosys's Verilog writer leaves a truncated file, which only Verilator's parser then fails on.
#: A compiler that fails to write removes its partial output, so some space is free again by
#: the time it exits.
_LOW_SPACE = 64 << 20
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


class CacheError(RuntimeError):
    """The model cache cannot be used; the message is one line for the user."""


class BuildFailed(RuntimeError):
    """A build step failed: the message's first line says which and how, the rest is its log.

    Parameters
    ----------
    step : str
        The step, as the message names it ("Verilator", "the Verilator build").
    out, err : str
        Its output.
    folder : path-like
        Where it ran: the free space of its disk is measured at once, before the build folder
        goes.

    Attributes
    ----------
    space : str or None
        Where the step said it ran out of space, or its disk had under :data:`_LOW_SPACE` free,
        the failure as a full disk's line gives it ("Verilator failed with 0.2 MiB free");
        None otherwise.
    """

    def __init__(self, step, out, err, folder):
        last = (err.strip().splitlines() or out.strip().splitlines() or ["no output"])[-1]
        super().__init__(f"{step} failed: {last}\n{out}\n{err}")
        said = next((os.strerror(n) for n in _NO_SPACE if os.strerror(n) in out + err), None)
        free = _free(Path(folder))
        self.space = (f"{step} failed: {said}" if said else
                      f"{step} failed with {free / 2 ** 20:.1f} MiB free"
                      if free is not None and free < _LOW_SPACE else None)


def default_cache_dir():
    """Where compiled models live: ``$XDG_CACHE_HOME/harris_fpga``, else
    ``~/.cache/harris_fpga``.
    """
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "harris_fpga"


@contextlib.contextmanager
def reported(root, *, default):
    """Turn a failure of the cache at ``root`` into a :class:`CacheError`.

    An OSError for lack of space, an OSError on a path in the cache, and a
    :class:`BuildFailed` for lack of space are the cache's; anything else passes unchanged.
    ``default``: whether ``root`` is :func:`default_cache_dir`, so that the message names
    ``XDG_CACHE_HOME``.
    """
    root = Path(root)
    advice = "set XDG_CACHE_HOME to a writable folder" if default else "use a writable folder"
    try:
        yield
    except OSError as e:
        if e.errno in _NO_SPACE:
            raise CacheError(_no_space(root, e.strerror, default)) from None
        if e.filename is None or not _inside(e.filename, root):
            raise
        raise CacheError(f"cannot write the Verilator model cache at {root}: {e.strerror}"
                         f"{_where(root) if default else ''}; {advice}") from None
    except BuildFailed as e:
        if e.space is None:
            raise
        raise CacheError(_no_space(root, e.space, default)) from None


def _no_space(root, detail, default):
    return (f"no space left on the cache disk at {root}: {detail}; free space"
            + (" or set XDG_CACHE_HOME" if default else ""))


def _where(root):
    """Where the default cache comes from, for its line."""
    base = os.environ.get("XDG_CACHE_HOME")
    return (f" (XDG_CACHE_HOME={base})" if base
            else f" (XDG_CACHE_HOME is unset, so {root.parent})")


def _inside(path, root):
    """Whether ``path`` is ``root``, inside it, or one of the folders above it."""
    path, root = Path(os.path.abspath(path)), Path(os.path.abspath(root))
    return path == root or root in path.parents or path in root.parents


def _free(root):
    """Bytes free on the disk of ``root`` (its nearest existing folder), or None."""
    for folder in (root, *root.parents):
        with contextlib.suppress(OSError):
            return shutil.disk_usage(folder).free
    return None


@contextlib.contextmanager
def locked(path):
    """Hold an exclusive ``flock`` on the file ``path`` (made if missing)."""
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


@contextlib.contextmanager
def work_dir(models, prefix):
    """A new build folder in ``models``, locked while the caller uses it, then removed (if it
    was not renamed into place).
    """
    with locked(models / _LOCK):
        work = Path(tempfile.mkdtemp(prefix=_BUILDING + prefix, dir=models))
        # Not inherited by the build's tools: the lock goes with this process alone.
        handle = os.open(work, os.O_RDONLY | os.O_DIRECTORY)
        fcntl.flock(handle, fcntl.LOCK_EX)
    try:
        yield work
    finally:
        shutil.rmtree(work, ignore_errors=True)
        os.close(handle)


def clean_stale(models):
    """Remove the build folders in ``models`` whose process is gone.

    Returns
    -------
    list[str]
        The names removed.
    """
    try:
        found = [p for p in Path(models).iterdir() if p.name.startswith(_BUILDING)]
    except OSError:
        return []
    removed = []
    if not found:
        return removed
    # A cache this process cannot write holds no build folder it could remove.
    with contextlib.suppress(OSError), locked(models / _LOCK):
        for folder in found:
            try:
                handle = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
            except OSError:
                continue                    # finished and renamed, or removed, meanwhile
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue                    # its build is running
            else:
                shutil.rmtree(folder, ignore_errors=True)
                removed.append(folder.name)
            finally:
                os.close(handle)
    return removed


def _digest(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def seal(folder, names):
    """Record the digests of ``folder``'s files ``names``, before it is renamed into place."""
    lines = "".join(f"{_digest(Path(folder) / name)}  {name}\n" for name in names)
    (Path(folder) / SEAL).write_text(lines)


def place(work, final, names):
    """Rename the sealed build folder ``work`` to ``final``, unless an intact ``final`` is
    there already (from a concurrent build of the same files); a damaged one is replaced.

    Returns
    -------
    pathlib.Path
        ``final``.
    """
    with locked(final.parent / _LOCK):
        if not intact(final, names):
            shutil.rmtree(final, ignore_errors=True)
            work.rename(final)
    return final


#: Files this process has found intact, with their inode, size and modification time then:
#: hashed once, not on every run of a model, whose executable is megabytes.
_checked = {}


def intact(folder, names):
    """Whether ``folder`` holds the files ``names`` exactly as they were sealed."""
    try:
        sealed = dict(reversed(line.split("  ", 1))
                      for line in (Path(folder) / SEAL).read_text().splitlines())
        return set(sealed) >= set(names) and all(
            _matches(Path(folder) / name, sealed[name]) for name in names)
    except (OSError, ValueError):
        return False


def _matches(path, digest):
    stat = path.stat()
    seen = (stat.st_ino, stat.st_size, stat.st_mtime_ns, digest)
    if _checked.get(path) != seen:
        if _digest(path) != digest:
            return False
        _checked[path] = seen
    return True
