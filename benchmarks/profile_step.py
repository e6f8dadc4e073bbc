"""Per-sub-step profile of one time step on the throughput block (issue #14).

Builds the 3-D OFHC copper block of ``benchmarks/throughput.py`` (same
lattice, material, deforming velocity field, contact on), then times each
named sub-step of :func:`jaxsph.time.step.step` (theory §3) jitted on its own,
the whole step jitted, and a ``lax.scan`` of steps (:func:`advance`), each
the median of ``--reps`` calls with :func:`jax.block_until_ready`.  Prints
one table and the XLA cost analysis (flops, bytes accessed) of the jitted
step.

Sub-step times do not add up to the step exactly: XLA fuses across
sub-steps inside the whole step, and each sub-step timed alone pays its own
dispatch and output writes.

Usage::

    .venv/bin/python benchmarks/profile_step.py --n 97336 --dtype float64
    .venv/bin/python benchmarks/profile_step.py --n 27000 --dtype float32 --damage johnson --hourglass 0.1
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def build(n_target, dtype_name, damage="none", hourglass=None, seed=0):
    """The throughput block as a :class:`~jaxsph.builder.Simulation`."""
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    import jaxsph  # noqa: F401
    from jaxsph import builder, materials
    from jaxsph.solvers.tlsph import Hourglass
    from throughput import SPACING, V0, _damage_model

    dtype = {"float32": jnp.float32, "float64": jnp.float64}[dtype_name]
    if dtype_name == "float64":  # before the material is made (its constants would be rounded to float32)
        from jaxsph.precision import require_float64
        require_float64("profile_step")
    side = max(2, int(round(n_target ** (1.0 / 3.0))))
    L = side * SPACING
    X = builder.lattice_block([0.0, 0.0, 0.0], [L, L, L], SPACING, 3)
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], dtype)
    hg = None if hourglass is None else Hourglass(alpha=jnp.asarray(hourglass, dtype))
    sim = builder.assemble([builder.Body("cu", X, SPACING, 0, (0.0, 0.0, 0.0))], (cu,), dim=3, dtype=dtype,
                           gauges=[], damage=_damage_model(damage, dtype), hourglass=hg)
    rng = np.random.default_rng(seed)
    xi = (X - 0.5 * L) / (0.5 * L)
    v = np.zeros_like(X)
    v[:, 0] = -V0 * xi[:, 0]
    v[:, 1] = 0.5 * V0 * xi[:, 2]
    v += 0.01 * V0 * rng.standard_normal(X.shape)
    carry = eqx.tree_at(lambda c: c.state.v, sim.carry, jnp.asarray(v, dtype))
    return dataclasses.replace(sim, carry=carry)


def _time(fn, args, reps):
    import jax

    jax.block_until_ready(fn(*args))  # compile
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def sub_steps(sim):
    """``{name: (jitted fn, args)}`` for each sub-step of one step, fed with
    the inputs the step itself would give it.  Params and geometry are jit
    arguments, as in :func:`advance` (closed over, XLA would fold the
    gathers of geometry into constants)."""
    import equinox as eqx

    from jaxsph.boundaries import contact as _contact
    from jaxsph.sph.ghosts import extend_vector, extended_positions
    from jaxsph.time import step as S

    c, p, g, s = sim.carry, sim.params, sim.geom, sim.static
    st = c.state
    bw = p.damage.bond_weights(st, g, s)
    f, clist = S.forces(st, bw, c.clist, p, g, s)
    lf = S.leapfrog(st, f, p, g, s)
    kin = S.kinematics(st, lf, bw, f.J, g)
    jit = eqx.filter_jit

    def contact(p, g, st, bw, cl):
        xe = extended_positions(g.X + st.u, g)
        cl = S._rebuilt_contact_list(xe, cl, g, s)
        act = _contact.active_pairs(cl, bw.broken | ~g.mask, st.D if p.damage.contact_damage else None)
        return _contact.contact_force(xe, extend_vector(st.v, g), cl, act, g, p.contact, s.dim, p.damage.smooth_width)

    out = {
        "bond_weights": (lambda p, g, st: p.damage.bond_weights(st, g, s), (st,)),
        "forces (all)": (lambda p, g, st, bw, cl: S.forces(st, bw, cl, p, g, s), (st, bw, c.clist)),
        "  PK1 + internal_force": (lambda p, g, st, bw: _internal(st, bw, p, g), (st, bw)),
    }
    if s.contact:
        out["  contact (check + force)"] = (contact, (st, bw, c.clist))
        cap = c.clist.idx.shape[1]
        out["  contact list rebuild"] = (lambda p, g, st: S.initial_contact_list(st, g, s, cap), (st,))
    out["  moduli"] = (lambda p, g, st, J: S._material_moduli(p, s, st, J), (st, f.J))
    if p.hourglass is not None:
        out["  hourglass"] = (lambda p, g, st, bw, f: S._hourglass(st, bw, p, g, f.x, f.xe, f.K_s, f.G), (st, bw, f))
    out["leapfrog"] = (lambda p, g, st, f: S.leapfrog(st, f, p, g, s), (st, f))
    out["kinematics"] = (lambda p, g, st, lf, bw, J: S.kinematics(st, lf, bw, J, g), (st, lf, bw, f.J))
    out["damage.update"] = (lambda p, g, st, f: p.damage.update(st, g, p, s, f.xe, f.x, f.J), (st, f))
    out["constitutive"] = (lambda p, g, st, kin, f, lost: S.constitutive(st, kin, f, lost, p, g, s),
                           (st, kin, f, bw.lost))
    return {k: (jit(fn), (p, g) + args) for k, (fn, args) in out.items()}


def _internal(st, bw, p, g):
    from jaxsph.solvers import tlsph

    return tlsph.internal_force(_pk1(st, g), bw.L, g, p.damage.force_weight(bw, st.D))


def _pk1(st, g):
    import jax.numpy as jnp

    from jaxsph.sph.linalg import det, inv

    J = det(st.F)
    return J[:, None, None] * jnp.einsum("nab,ncb->nac", st.cauchy(with_q=True), inv(st.F))


def profile(sim, reps, steps):
    import equinox as eqx
    import jax

    from jaxsph.time.scan import advance
    from jaxsph.time.step import step

    rows = [(name, _time(fn, args, reps)) for name, (fn, args) in sub_steps(sim).items()]
    c, p, g, s = sim.carry, sim.params, sim.geom, sim.static
    dyn, stat = eqx.partition((c, p, g), eqx.is_array)
    one = jax.jit(lambda dyn: step(*eqx.combine(dyn, stat), s))
    rows.append(("step (jitted, one)", _time(one, (dyn,), reps)))
    adv = lambda c: advance(c, p, g, s, 1, steps)  # noqa: E731
    rows.append((f"advance ({steps} steps) / step", _time(adv, (c,), max(1, reps // 3)) / steps))
    cost = one.lower(dyn).compile().cost_analysis()
    if isinstance(cost, (list, tuple)):
        cost = cost[0] if cost else {}
    return rows, cost or {}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=97336, help="particles (rounded to a cube)")
    ap.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    ap.add_argument("--damage", default="none", help="bond damage law (as throughput.py --damage)")
    ap.add_argument("--hourglass", type=float, default=None, help="hourglass alpha (default off, as throughput.py)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10, help="steps of the advance call")
    a = ap.parse_args(argv)
    import jax

    sim = build(a.n, a.dtype, a.damage, a.hourglass)
    n, nb = int(sim.meta["n_particles"]), int(sim.meta["n_bonds"])
    rows, cost = profile(sim, a.reps, a.steps)
    step_s = dict(rows)[f"advance ({a.steps} steps) / step"]
    print(f"profile_step: N={n} bonds={nb} dtype={a.dtype} damage={a.damage} hourglass={a.hourglass} "
          f"contact={sim.static.contact}; jax {jax.__version__} {jax.default_backend()}, {os.cpu_count()} cores")
    print("| sub-step | ms | % of step |\n|---|---:|---:|")
    for name, t in rows:
        print(f"| {name} | {t * 1e3:.1f} | {100 * t / step_s:.0f} |")
    print(f"\nbond-updates/s (advance): {nb / step_s:.3g}")
    fl, by = cost.get("flops", float("nan")), cost.get("bytes accessed", float("nan"))
    print(f"HLO cost of the jitted step: flops {fl:.3g}, bytes accessed {by:.3g} "
          f"({fl / n:.0f} flops, {by / n:.0f} bytes per particle; {by / step_s / 1e9:.2f} GB/s achieved)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
