"""Where one step's VJP spends its time (issue #14), by sub-step and pass.

Builds the 1-D (or 2-D) Panov calibration model (``calibration.model.SpallModel``),
jits one :func:`jaxsph.time.step.step` and its VJP (all-ones cotangents), puts
the sub-steps in named scopes (a monkeypatch in this process only; forward
numerics unchanged) and sums the durations of XLA's CPU thunks from a
``jax.profiler`` trace, split into the linearisation pass (``F``: the primal
recomputed with its residuals) and the transpose (``T``)::

    .venv/bin/python benchmarks/profile_grad_step.py [dim]

Durations are from the profiler (inflated by it, and by other load); use them
as shares, not as absolute costs.
"""

from __future__ import annotations

import collections
import functools
import glob
import gzip
import json
import re
import shutil
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxsph.time.step as S  # noqa: E402
from calibration.model import SpallModel  # noqa: E402
from jaxsph import api  # noqa: E402
from jaxsph.damage import model as DM  # noqa: E402
from jaxsph.solvers import tlsph  # noqa: E402


def _scoped(name, fn):
    @functools.wraps(fn)
    def w(*a, **k):
        with jax.named_scope(name):
            return fn(*a, **k)
    return w


def _instrument():
    for nm in ("internal_force", "hourglass_force", "gradient_sum", "correction_matrix"):
        setattr(tlsph, nm, _scoped(nm, getattr(tlsph, nm)))
    for nm in ("forces", "leapfrog", "kinematics", "constitutive", "check", "_contact_forces",
               "_rebuilt_contact_list", "_material_moduli"):
        setattr(S, nm, _scoped(nm, getattr(S, nm)))
    DM.BondDamage.update = _scoped("damage_update", DM.BondDamage.update)
    DM.BondDamage.bond_weights = _scoped("bond_weights", DM.BondDamage.bond_weights)


SCOPES = r"(internal_force|hourglass_force|gradient_sum|correction_matrix|forces|leapfrog|kinematics|constitutive|check|" \
         r"_contact_forces|_rebuilt_contact_list|_material_moduli|damage_update|bond_weights)"


def _op_names(compiled):
    meta = {}
    for line in compiled.as_text().splitlines():
        mm = re.search(r"%([\w\.\-]+) = .*?op_name=\"([^\"]*)\"", line)
        if mm:
            meta[mm.group(1)] = mm.group(2)
    return meta


def _profile(fn, meta, n=30):
    d = tempfile.mkdtemp()
    try:
        with jax.profiler.trace(d, create_perfetto_trace=True):
            for _ in range(n):
                jax.block_until_ready(fn())
        tr = json.load(gzip.open(glob.glob(d + "/**/perfetto_trace.json.gz", recursive=True)[-1]))
    finally:
        shutil.rmtree(d, ignore_errors=True)
    cat, kinds = collections.Counter(), collections.Counter()
    for e in tr["traceEvents"]:
        nm = e.get("name", "")
        if e.get("ph") != "X" or nm not in meta or nm.startswith(("cond", "while", "conditional")):
            continue  # leaf thunks only (a cond's event spans its branch's thunks)
        op = meta[nm]
        sc = re.findall(SCOPES, op)
        key = ">".join(dict.fromkeys(sc)) if sc else "(rest)"
        pas = "T" if "transpose(" in op else "F"
        cat[(pas, key)] += e["dur"] / n
        kinds[(pas, "scatter" if "scatter" in nm else "other")] += e["dur"] / n
    return cat, kinds


def main():
    dim = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    _instrument()
    cfg = api.config_for("panov", dim=dim, sph__spacing="0.1 mm", extrusion__n_transverse=2)
    m = SpallModel(cfg, t_split=3.5, t_end=7.5 if dim == 1 else 4.5, checkpoint=True)
    g, static, carry = m.sim.geom, m.sim.static, m.sim.carry
    p = m.params_with({"spall_strength": 1.2, "d_crit": 0.007})
    f = lambda c, p: S.step(c, p, g, static)  # noqa: E731
    fj = jax.jit(f)
    out = fj(carry, p)
    ct = jax.tree_util.tree_map(lambda a: jnp.ones_like(a) if jnp.issubdtype(a.dtype, jnp.inexact)
                                else np.zeros(a.shape, jax.dtypes.float0), out)
    vj = jax.jit(lambda c, p, ct: jax.vjp(f, c, p)[1](ct))
    jax.block_until_ready(vj(carry, p, ct))
    fwd, _ = _profile(lambda: fj(carry, p), _op_names(fj.lower(carry, p).compile()))
    bwd, kinds = _profile(lambda: vj(carry, p, ct), _op_names(vj.lower(carry, p, ct).compile()))
    tf = sum(fwd.values())
    tF = sum(t for (ps, _), t in bwd.items() if ps == "F")
    tT = sum(t for (ps, _), t in bwd.items() if ps == "T")
    print(f"{dim}-D Panov, N = {g.nbr.shape[0]}, K = {g.nbr.shape[1]}: forward {tf:.0f} us; VJP {tF + tT:.0f} us = "
          f"linearisation {tF:.0f} ({tF / tf:.1f} x forward) + transpose {tT:.0f} ({tT / tf:.1f} x); "
          f"scatter(-add)s {kinds[('T', 'scatter')] + kinds[('F', 'scatter')]:.0f} us")
    print("| sub-step | forward us | VJP: linearisation us | VJP: transpose us |")
    print("|---|---:|---:|---:|")
    keys = sorted({k for _, k in bwd} | {k for _, k in fwd}, key=lambda k: -(bwd[("F", k)] + bwd[("T", k)]))
    for k in keys:
        print(f"| {k} | {fwd[('F', k)]:.0f} | {bwd[('F', k)]:.0f} | {bwd[('T', k)]:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
