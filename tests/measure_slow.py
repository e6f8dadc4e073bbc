"""Regenerate ``tests/slow.txt`` (the units ``pytest -m "not slow"`` leaves
out) from the durations of a full run.

    .venv/bin/python -m pytest -n 2 --dist loadgroup -q --durations=0 > durations.log
    .venv/bin/python tests/measure_slow.py durations.log [THRESHOLD_S]

A test is slow when its setup + call took more than ``THRESHOLD_S``
(default 8 s) in that run; a module- or session-scoped fixture is slow when
the setup that built it did, and then so is every test that uses it (the
fast subset must not build it either).  ``tests/conftest.py`` reads the
file and marks those tests ``slow``; tests marked in their module stay slow.
"""

from __future__ import annotations

import collections
import pathlib
import re
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "slow.txt"
BUILTIN = {"tmp_path_factory", "worker_id", "testrun_uid", "monkeypatch", "request"}


class _Fixtures:
    """Collects, per test id, its fixtures of module or session scope."""

    def __init__(self):
        self.wide = {}

    def pytest_collection_finish(self, session):
        for it in session.items:
            defs = getattr(it, "_fixtureinfo", None)
            names = defs.name2fixturedefs.items() if defs is not None else ()
            self.wide[it.nodeid] = [n for n, d in names if d[-1].scope in ("module", "session") and n not in BUILTIN]


def durations(log: str):
    setup, total = collections.Counter(), collections.Counter()
    for line in pathlib.Path(log).read_text().splitlines():
        m = re.match(r"\s*([\d.]+)s (setup|call|teardown)\s+(\S+)", line)
        if m and m.group(2) != "teardown":
            total[m.group(3)] += float(m.group(1))
            if m.group(2) == "setup":
                setup[m.group(3)] += float(m.group(1))
    return setup, total


def main(argv):
    log, threshold = argv[0], float(argv[1]) if len(argv) > 1 else 8.0
    plug = _Fixtures()
    pytest.main(["--collect-only", "-q", "-p", "no:cacheprovider", str(ROOT / "tests")], plugins=[plug])
    setup, total = durations(log)
    fixtures = {}
    for test, s in setup.items():
        if s > threshold:
            for name in plug.wide.get(test, ()):
                fixtures[f"{test.split('::')[0]}::{name}"] = s
    tests = {t: s for t, s in total.items() if s > threshold and t in plug.wide}
    lines = ["# Units that `pytest -m \"not slow\"` leaves out (tests/measure_slow.py; CI runs everything):",
             f"# setup + call over {threshold:g} s in a full run of `.ci/run`, and the wide-scope fixtures",
             "# whose set-up took that long (every test using one is slow)."]
    lines += [f"fixture {k}  # {v:.0f} s" for k, v in sorted(fixtures.items())]
    lines += [f"{k}  # {v:.0f} s" for k, v in sorted(tests.items())]
    OUT.write_text("\n".join(lines) + "\n")
    print(f"{len(fixtures)} fixtures, {len(tests)} tests -> {OUT}")


if __name__ == "__main__":
    main(sys.argv[1:])
