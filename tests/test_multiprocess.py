"""A sharded run over two processes (``jax.distributed``, issue #31 item
4) equals the single-process run: the multi-host path of
:mod:`jaxsph.parallel` tested on one machine.

Two processes of ``tests/multiprocess_run.py`` join one run
(:func:`jaxsph.parallel.initialize`, one CPU device each, gloo collectives
between them), build the same Panov 1-D shot (0.2 mm, damage off), shard it
over the two devices with explicit halos (each process steps its own rows)
and run it to 5 µs in chunks with a run log, whose lines gather the state
from both processes; then a gradient through the sharded scan (reverse mode,
150 steps).  A third process runs the same unsharded.

Tolerances: the gauges, energies and final u, v within 1e-12 of each
field's largest value (the sharded sums reorder; measured 1.3e-13 at most,
the 4-device single-process test of ``tests/test_parallel.py`` allows the
same); the gradient within 1e-12 relative of the unsharded one (measured
5.5e-16), which itself agrees with a central difference (h = 1e-5) to
1e-8 relative (measured 1.4e-10; the difference converges to it as h²:
1.0e-4 / 5.2e-7 relative at h = 1e-3 / 1e-4).
"""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from jaxsph.cli import without_device_count

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "tests", "multiprocess_run.py")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    env = dict(os.environ, XLA_FLAGS=without_device_count(os.environ.get("XLA_FLAGS", "")))
    env.update(JAX_PLATFORMS="cpu", PYTHONPATH=ROOT + os.pathsep + env.get("PYTHONPATH", ""))
    return env


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("multiprocess")
    ref, two = str(d / "one.json"), str(d / "two.json")
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, SCRIPT, "2", str(i), port, two], env=_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    one = subprocess.run([sys.executable, SCRIPT, "1", "0", "0", ref], env=_env(), capture_output=True, text=True,
                         timeout=900)
    outs = [p.communicate(timeout=900) for p in procs]
    assert one.returncode == 0, one.stderr[-3000:]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    with open(ref) as f1, open(two) as f2:
        return json.load(f1), json.load(f2)


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


def test_two_processes_make_one_mesh(runs):
    one, two = runs
    assert one["processes"] == 1
    assert (two["processes"], two["devices"], two["local"]) == (2, 2, 1)


def test_two_processes_equal_one(runs):
    one, two = runs
    for g in one["gauges"]:
        assert _rel(one["gauges"][g], two["gauges"][g]) < 1e-12, g
    for f in ("energy", "u", "v"):
        assert _rel(one[f], two[f]) < 1e-12, f
    # the run log saw the whole state after every chunk, in both processes alike
    assert two["log_lines"] == one["log_lines"] >= 4
    assert "completed at step 500" in two["last_line"]


def test_gradient_through_two_processes_equals_one(runs):
    one, two = runs
    assert one["grad"] != 0.0
    assert abs(one["grad"] - one["fd"]) < 1e-8 * abs(one["grad"])
    assert abs(two["grad"] - one["grad"]) < 1e-12 * abs(one["grad"])
    assert abs(two["loss"] - one["loss"]) < 1e-12 * abs(one["loss"])


def test_cli_processes_writes_one_run_directory(runs, tmp_path):
    """``jaxsph run ... --processes 2``: two processes of the CLI, one
    run directory written by process 0 (the other's scratch copy removed),
    gauges equal to the single-process run within 1e-12 of their peak."""
    import h5py

    one, _ = runs
    out = tmp_path / "run"
    cmd = [sys.executable, "-c", "import sys; from jaxsph.cli import main; sys.exit(main())", "run", "panov",
           "--dim", "1", "--damage", "none", "--set", "sph.spacing=0.2 mm", "--set", "run.t_end=5 us",
           "--set", "run.output_dt=0.05 us", "--processes", "2", "--out", str(out), "--no-progress"]
    env = _env()
    env["TMPDIR"] = str(tmp_path)  # where the other process's scratch directory goes (and must be gone)
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.count("done:") == 1  # one summary line: process 0's
    with h5py.File(out / "result.h5") as f:
        for g in one["gauges"]:
            assert _rel(100.0 * np.asarray(one["gauges"][g]), np.asarray(f["gauges"][g])) < 1e-12, g  # Mbar -> GPa
    assert sorted(x.name for x in tmp_path.iterdir()) == ["run"]
