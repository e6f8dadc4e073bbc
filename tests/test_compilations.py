"""The main job compiles a fixed, small number of XLA programs.

Every distinct program is a compilation (seconds each for the scanned
step), so a change that multiplies programs (a new static chunk length, a
per-snapshot program, op-by-op set-up) slows every run and the test suite.
This test runs the README's main job (``jaxsph run panov --dim 1``) in a
fresh process with JAX's persistent compilation cache off and counts XLA
backend compilations through ``jax.monitoring``.  It fails if the count
grows past :data:`MAIN_JOB_COMPILATIONS` (measured: 11); lower it when a
change removes programs.
"""

import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAIN_JOB_COMPILATIONS = 11

SCRIPT = """
import sys
from jax import monitoring

count = [0]


def on_duration(event, duration, **kw):
    if event == "/jax/core/compile/backend_compile_duration":
        count[0] += 1


monitoring.register_event_duration_secs_listener(on_duration)
from jaxsph.cli import main

rc = main(["run", "panov", "--dim", "1", "--out", sys.argv[1], "--no-progress"])
print("COMPILATIONS", count[0], rc)
"""


def test_main_job_compilation_count(tmp_path):
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false",
           "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "run")], capture_output=True, text=True,
                       env=env, cwd=ROOT, timeout=600)
    line = [x for x in r.stdout.splitlines() if x.startswith("COMPILATIONS")]
    assert line, r.stdout[-2000:] + r.stderr[-2000:]
    _, n, rc = line[-1].split()
    assert rc == "0", r.stderr[-2000:]
    assert 1 <= int(n) <= MAIN_JOB_COMPILATIONS, f"the main job compiled {n} programs (at most {MAIN_JOB_COMPILATIONS})"


def test_run_length_does_not_multiply_programs():
    """A second run of the same simulation to another ``t_end`` (so other
    chunk lengths: a shorter last chunk) compiles nothing: every chunk runs
    the program compiled for the chunk capacity (jaxsph.time.loop.block_scan
    with a traced block count).  With static chunk lengths the second run
    compiled its own scan."""
    from jax import monitoring

    from jaxsph import api
    from jaxsph.time import driver

    sim = api.build(api.config_for("panov", dim=1, sph__spacing="0.2 mm", damage__model="none"))
    r1 = driver.run(sim, 2.0, 0.05, chunk_steps=200)
    count = [0]

    def on_duration(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            count[0] += 1

    monitoring.register_event_duration_secs_listener(on_duration)
    try:
        r2 = driver.run(sim, 3.3, 0.05, chunk_steps=200)
    finally:
        monitoring.unregister_event_duration_listener(on_duration)
    assert len(r2.time) > len(r1.time)
    np.testing.assert_array_equal(r2.time[:len(r1.time)], r1.time)  # the same steps
    assert count[0] == 0, f"the second run compiled {count[0]} programs"
