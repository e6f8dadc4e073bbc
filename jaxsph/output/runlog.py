"""``DIR/run.log``: one line per chunk, written and flushed whether or not a
terminal is attached, and the same lines on stderr when asked (the CLI
without ``--no-progress``).  Lines come from
:func:`jaxsph.time.driver.chunk_line`; the header has the size estimate."""

from __future__ import annotations

import sys
import time

__all__ = ["RunLog"]


class RunLog:
    """A line sink: ``log(line)`` appends to ``path`` (flushed) and, with
    ``screen``, prints to stderr.  A context manager (closes the file)."""

    def __init__(self, path, screen: bool = False, append: bool = False, lazy: bool = False):
        self.path, self.mode = path, "a" if append else "w"
        self.f = None if lazy else open(path, self.mode)
        self.pending = []  # lazy: the header, held until the first chunk's line (a resume changes nothing before)
        self.screen = screen

    def _write(self, text: str):
        if self.f is None:
            self.f = open(self.path, self.mode)
            self.f.write("".join(self.pending))
            self.pending = []
        self.f.write(text)
        self.f.flush()

    def __call__(self, line: str):
        self._write(line + "\n")
        if self.screen:
            print(line, file=sys.stderr, flush=True)

    def header(self, est, resumed=None):
        """The run's size (``est``: :class:`jaxsph.estimate.Estimate`) and the start time."""
        when = time.strftime("%Y-%m-%d %H:%M:%S")
        text = ((f"resumed at t = {resumed:.6g} us, {when}\n" if resumed is not None else f"started {when}\n")
                + "".join(f"# {line}\n" for line in est.lines()))
        if self.f is None:
            self.pending.append(text)
        else:
            self._write(text)

    def close(self):
        if self.f is not None:
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
