"""Test configuration: float64 on CPU (float32 tests ask for it in their config),
strict dtype promotion (an implicit float32 <-> float64 mix is an error, as in
equinox's suite), shared (session-cached) runs."""

import os

# Compile time (CI time): XLA's CPU fusion emitters off.  Measured on the
# 2-core machine: the gradient test's CPU time 54 -> 36 s, the main job's
# first run 6.0 -> 4.7 s, the 97k-block step time unchanged within noise;
# results differ from the default code generation at round-off (the Panov
# gauge by 1e-11 GPa).  Set before jax starts its CPU client; subprocesses
# (CLI tests, notebooks, the sharded and multi-process runs) inherit it.
TEST_XLA_FLAGS = "--xla_cpu_use_fusion_emitters=false"
if TEST_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + TEST_XLA_FLAGS).strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jaxsph import api  # noqa: E402

_CACHE = {}


def panov_run(dim=1, **sets):
    """Run (once per session and argument set) a Panov case; returns the Result.

    Damage is off unless ``damage__model`` is given (the issue-#2 core tests
    compare against damage-free closed forms)."""
    sets.setdefault("damage__model", "none")
    key = (dim, tuple(sorted(sets.items())))
    if key not in _CACHE:
        cfg = api.config_for("panov", dim=dim, **sets)
        _CACHE[key] = api.simulate(cfg)
    return _CACHE[key]


def arrival(t, g, frac=0.5, level=None):
    """First time the trace reaches ``level`` (default ``frac`` of its maximum),
    linearly interpolated."""
    thr = frac * np.max(g) if level is None else level
    k = int(np.argmax(g >= thr))
    if k == 0:
        return t[0]
    return t[k - 1] + (thr - g[k - 1]) * (t[k] - t[k - 1]) / (g[k] - g[k - 1])


@pytest.fixture(scope="session")
def panov1d():
    return panov_run(1)


@pytest.fixture(scope="session")
def panov1d_f32():
    """The default 1-D Panov run (no damage) in float32 (``run.dtype``)."""
    return panov_run(1, run__dtype="float32")


# Module-scoped runs shared by several tests (CI time, issue #10): under
# ``pytest -n 2 --dist loadgroup`` (.ci/run) every test that uses one of these
# goes to the same xdist worker, so the run is computed once instead of once per
# worker (the default scheduler deals consecutive tests to alternate workers).
# A module may list several fixtures (a tuple): a test goes to the group of the
# first one it uses.
SHARED_RUNS = {"test_taylor": "coarse", "test_coupling": "coupled_run", "test_mock_holt": "no_damage",
               "test_fracture": "spall1d", "test_output_xdmf": "panov_dir", "test_damage_switches": "stretched",
               "test_calibration_fit": "hard_025", "test_parallel": ("sharded", "panov_2d"), "test_ensemble": "ens",
               "test_multilevel": "tiny_3d", "test_multiprocess": "runs"}

# Work units (an xdist group, else a test id) that start first, longest first
# (CI time, issue #10): xdist deals the units out in collection order (its
# reorder by test count is turned off in pytest_configure below), so a
# long unit dealt last sets the tail while the other worker idles.  With the
# long ones first the short tests fill in at the end and the two workers
# finish together.  Ordered by the durations of a CI run (.ci/run, 2 workers);
# a unit not listed keeps its place after these.  Moving a group moves all its
# tests together (its module-scoped run is still set up once).
LONG_FIRST = (
    "tests/test_calibration_fit.py::test_twin_fit_writes_outputs_and_fits_to_the_noise",
    "tests/test_hostile_inputs.py::test_sigkill_at_random_moments_then_resume",
    "panov_damage_1d_0.1mm",
    "test_taylor::coarse",
    "tests/test_notebooks.py::test_notebook_executes[03_calibrate_spall.ipynb]",
    "test_mock_holt::no_damage",
    "test_parallel::sharded",
    "test_multiprocess::runs",
    "test_fracture::spall1d",
    "test_coupling::coupled_run",
    "test_multilevel::tiny_3d",
    "mock_holt_damage",  # test_mock_holt's damage_fragments, then notebook 05
    "tests/test_notebooks.py::test_notebook_executes[04_materials.ipynb]",
    "tests/test_notebooks.py::test_notebook_executes[02_spall.ipynb]",
    "tests/test_coupling.py::test_uncoupled_products_pass_the_case",
    "tests/test_calibration_fit.py::test_gradients_match_central_differences",
    "tests/test_ulsph.py::test_sod_against_exact_riemann_and_conservation",
    "tests/test_panov_modes.py::test_gradient_matches_finite_differences",
    "tests/test_panov_modes.py::test_resolution_convergence",
    "tests/test_panov_modes.py::test_2d_unconstrained_matches_1d",
)


def pytest_configure(config):
    # xdist would otherwise deal the units by their number of tests, most
    # first (its --loadscope-reorder default), not in LONG_FIRST's order
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def _unit(item):
    """The xdist work unit of ``item``: its xdist_group, else its node id."""
    m = item.get_closest_marker("xdist_group")
    return (m.args[0] if m.args else m.kwargs.get("name")) if m is not None else item.nodeid


def _slow_units():
    """``(tests, fixtures)`` of tests/slow.txt (written by tests/measure_slow.py)."""
    tests, fixtures = set(), set()
    path = os.path.join(os.path.dirname(__file__), "slow.txt")
    with open(path, encoding="utf-8") as f:
        text = f.read()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("fixture "):
            fixtures.add(line[len("fixture "):])
        elif line:
            tests.add(line)
    return tests, fixtures


def pytest_collection_modifyitems(config, items):
    slow_tests, slow_fixtures = _slow_units()
    for item in items:
        path = item.nodeid.split("::", 1)[0]
        if item.nodeid in slow_tests or any(f"{path}::{f}" in slow_fixtures for f in item.fixturenames):
            item.add_marker(pytest.mark.slow)
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else None
        names = SHARED_RUNS.get(module, ())
        for name in (names,) if isinstance(names, str) else names:
            if name in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(f"{module}::{name}"))
                break
    rank = {u: k for k, u in enumerate(LONG_FIRST)}
    order = {id(it): (rank.get(_unit(it), len(rank)), k) for k, it in enumerate(items)}
    items.sort(key=lambda it: order[id(it)])


# ---- where the suite's time goes: compilations per test (opt-in) ----
# ``JAXSPH_COMPILE_LOG=DIR pytest ...`` writes one JSON line per XLA backend
# compilation to DIR/<worker>.jsonl: the test that was running, the seconds
# (jax.monitoring's backend-compile event) and whether the persistent cache
# served it.  ``python tests/compile_log.py DIR`` sums them.
_COMPILE_LOG = os.environ.get("JAXSPH_COMPILE_LOG")
_CURRENT = {"test": "(collection)"}

if _COMPILE_LOG:
    import json as _json

    from jax import monitoring as _monitoring

    os.makedirs(_COMPILE_LOG, exist_ok=True)
    _log_file = open(os.path.join(_COMPILE_LOG, f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')}.jsonl"), "a")

    def _on_duration(event, duration, **kw):
        if event in ("/jax/core/compile/backend_compile_duration", "/jax/compilation_cache/cache_retrieval_time_sec"):
            _log_file.write(_json.dumps({"test": _CURRENT["test"], "event": event.rsplit("/", 1)[-1],
                                         "s": duration}) + "\n")
            _log_file.flush()

    _monitoring.register_event_duration_secs_listener(_on_duration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _CURRENT["test"] = item.nodeid
    yield
