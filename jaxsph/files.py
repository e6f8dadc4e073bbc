"""Files of a run directory that survive a crash at any moment.

- :class:`RunLock`: an output directory is owned by one run.  The lock is an
  ``flock`` on ``DIR/.jaxsph.lock``, taken before anything is written (and
  before ``--force`` clears anything) and released when the run ends.  The
  kernel drops an ``flock`` when its process dies, so the lock of a killed
  run (even ``SIGKILL``) is free at once: a stale lock file is recognised and
  taken over, never waited on.  A second run is refused with one line naming
  the holder's process.
- :func:`atomic_write` / :func:`save_figure`: a final file (summary, config,
  plot, CSV) is written to a temporary name in the same directory, flushed
  to disk, then renamed over the old one (``os.replace`` is atomic on POSIX),
  so a crash leaves either the old file or the new one, never half of one.

The streaming outputs (``result.h5``, ``gauges.csv``, ``energy.csv``,
``run.log``) grow by appends after every chunk and are flushed each time;
the checkpoint (:mod:`.checkpoint`) holds the records up to its own time, so
a resume cuts them back to it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time

from .config import ConfigError

__all__ = ["LOCK_NAME", "RunLock", "lock_holder", "atomic_write", "save_figure", "DirectoryInUse"]

LOCK_NAME = ".jaxsph.lock"


class DirectoryInUse(ConfigError):
    """The output directory is held by another running jaxsph process."""


def _describe(info: dict) -> str:
    what = info.get("command") or "a jaxsph run"
    since = info.get("started")
    return (f"process {info.get('pid', '?')} on {info.get('host', '?')} ({what}"
            + (f", since {since}" if since else "") + ")")


def lock_holder(out: str) -> dict | None:
    """The holder of ``out``'s lock (``{"pid", "host", "started", "command"}``)
    when a live process holds it, else ``None`` (no lock file, or a stale
    one left by a process that died)."""
    path = os.path.join(out, LOCK_NAME)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return _read_info(fd)
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _read_info(fd) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return json.loads(os.read(fd, 4096).decode() or "{}")
    except (OSError, ValueError):
        return {}


class RunLock:
    """Exclusive ownership of the run directory ``out`` (a context manager).

    ``acquire()`` creates ``out`` if needed, then takes the lock or raises
    :class:`DirectoryInUse` (a :class:`~jaxsph.config.ConfigError`: one line,
    the holder's process id, host and command).  ``release()`` (or leaving
    the ``with`` block) removes the lock file and drops the lock.
    """

    def __init__(self, out: str, command: str = ""):
        self.out = out
        self.path = os.path.join(out, LOCK_NAME)
        self.command = command
        self.fd = None

    def acquire(self):
        if self.fd is not None:
            return self
        try:
            os.makedirs(self.out, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"output directory {self.out!r}: cannot write there ({e.strerror})") from None
        for _ in range(50):  # a holder that releases while we open can unlink the file: open it again
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise ConfigError(f"output directory {self.out!r}: cannot write there ({e.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                info = _read_info(fd)
                os.close(fd)
                if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise DirectoryInUse(f"output directory {self.out!r} is in use by {_describe(info)}; wait for "
                                         "it to end, or choose another --out") from None
                raise ConfigError(f"output directory {self.out!r}: cannot lock it ({e.strerror})") from None
            try:  # the file we locked must still be the one at the path (not unlinked by a releasing holder)
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:  # pragma: no cover - 50 lost races in a row
            raise ConfigError(f"output directory {self.out!r}: could not take its lock")
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                "command": self.command}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        self.fd = fd
        return self

    def release(self):
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # while still locked: a waiting opener re-checks the inode
        with contextlib.suppress(OSError):
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


def _tmp_name(path: str) -> str:
    d, base = os.path.split(path)
    return os.path.join(d, f".{base}.tmp-{os.getpid()}")


@contextlib.contextmanager
def atomic_write(path: str, mode: str = "w", **kw):
    """``open(path, mode)`` that replaces ``path`` only once the block has
    finished without an exception (temporary file, ``fsync``, ``os.replace``);
    an exception leaves the old file as it was and removes the temporary."""
    tmp = _tmp_name(path)
    try:
        with open(tmp, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def save_figure(fig, path: str, **kw):
    """``fig.savefig(path)`` through :func:`atomic_write` (the format from
    ``path``'s extension)."""
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or "png"
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format=fmt, **kw)
    return path
