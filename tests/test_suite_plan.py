"""The suite's scheduling plan (tests/conftest.py) names things that exist: a
renamed test or group in ``LONG_FIRST`` silently loses its early start (a
stale name once left the longest unit, the twin fit, to start last)."""

import pathlib

from conftest import LONG_FIRST, SHARED_RUNS

ROOT = pathlib.Path(__file__).resolve().parents[1]


def unit_exists(unit: str) -> bool:
    """A test id ``tests/x.py::name[param]`` whose file defines ``name``, an
    ``xdist_group`` named in a test file, or a ``module::fixture`` of
    ``SHARED_RUNS``."""
    if unit.startswith("tests/"):
        path, _, name = unit.partition("::")
        f = ROOT / path
        return f.exists() and f"def {name.split('[')[0]}(" in f.read_text(encoding="utf-8")
    module, _, fixture = unit.partition("::")
    if fixture:
        names = SHARED_RUNS.get(module, ())
        return fixture in ((names,) if isinstance(names, str) else names)
    return any(f'"{unit}"' in f.read_text(encoding="utf-8") for f in (ROOT / "tests").glob("test_*.py")
               if f.name != "test_suite_plan.py")


def test_the_check_rejects_a_missing_unit():
    assert not unit_exists("tests/test_calibration_fit.py::test_no_such_test")
    assert not unit_exists("test_taylor::no_such_fixture") and not unit_exists("no_such_group")
    assert unit_exists("tests/test_suite_plan.py::test_the_check_rejects_a_missing_unit")


def test_every_long_first_unit_exists():
    missing = [u for u in LONG_FIRST if not unit_exists(u)]
    assert missing == [], f"tests/conftest.py LONG_FIRST names units that do not exist: {missing}"
