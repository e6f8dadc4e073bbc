"""Precision is the caller's choice (issue #10 item 5): ``import jaxsph``
leaves JAX's ``jax_enable_x64`` alone; a float32 config runs in float32
without touching it (API and CLI); a float64 config (the default
``run.dtype``) enables it where it is built, and refuses to run silently in
float32 where it cannot be enabled.

The checks run in one fresh interpreter (this suite's conftest enables x64;
one interpreter, because starting JAX costs more than the checks)."""

import os
import subprocess
import sys
import textwrap

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SCRIPT = """
import jax
import jaxsph, jaxsph.api as api
from jaxsph import cli
from jaxsph.precision import PrecisionError
import calibration.fit_spall, calibration.make_synthetic, calibration.model
print("import", jax.config.jax_enable_x64)
sim = api.build(api.config_for("panov", run__dtype="float32", sph__spacing="0.2 mm"))
print("float32", jax.config.jax_enable_x64, sim.state.u.dtype, sim.geom.X.dtype)
rc = cli.main(["run", "panov", "--set", "run.dtype=float32", "--set", "run.t_end=0.2 us",
               "--set", "sph.spacing=0.2 mm", "--set", "run.snapshots=0", "--no-progress", "--out", OUT])
print("cli-float32", rc, jax.config.jax_enable_x64)
with jax.enable_x64(False):  # the global flag cannot take effect inside this context
    try:
        api.build(api.config_for("panov", sph__spacing="0.2 mm"))
        print("NOT refused")
    except PrecisionError as e:
        print("refused:", e)
sim = api.build(api.config_for("panov", sph__spacing="0.2 mm"))
print("float64", jax.config.jax_enable_x64, sim.state.u.dtype, sim.geom.X.dtype)
"""


def test_precision_is_the_callers_choice(tmp_path):
    """In order: import (flag off), float32 build (still off, float32
    arrays), float32 CLI run (exit 0, still off), float64 build inside
    ``jax.enable_x64(False)`` (PrecisionError naming float64), float64 build
    (flag on, float64 arrays); ``api.build``/``simulate`` say so in their
    docstrings."""
    from jaxsph import api

    assert "float64" in api.build.__doc__ and "float64" in api.simulate.__doc__
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.pop("JAX_ENABLE_X64", None)
    code = f"OUT = {str(tmp_path / 'f32')!r}\n" + textwrap.dedent(SCRIPT)
    res = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = [ln for ln in res.stdout.splitlines() if ln.split(" ")[0] in
             ("import", "float32", "cli-float32", "refused:", "NOT", "float64")]
    assert lines[0] == "import False"
    assert lines[1] == "float32 False float32 float32"
    assert lines[2] == "cli-float32 0 False"
    assert lines[3].startswith("refused:") and "float64" in lines[3]
    assert lines[4] == "float64 True float64 float64"
