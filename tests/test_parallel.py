"""Sharded runs (``jaxsph.parallel``, issue #14 item 5) against the unsharded
run, on 2 and 4 CPU host devices.

The device count is fixed when JAX starts, so the comparison runs in a
subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``; it
prints the largest differences as JSON.  The particle order is a random
permutation within each body (the partition's reordering is exercised), and
N = 135 (1-D) is padded to 136 (inert particles).

Tolerances (measured: see README *Devices and ensembles*):

- no damage: gauges and energies within 1e-12 of their peak; the final
  state (u, v, s, p, E) within 1e-10 of each field's largest value (the
  sums over shards reorder; measured <= 4e-12);
- with damage (the hard bond model amplifies round-off): gauges within
  1e-6 of their peak, 40x below the spread of a 1e-12 perturbation of the
  impact speed (2.6e-5 of pmma_3's peak, README *Architecture*), and the
  energy ledger (with the damage work and the contact activation, each
  shard's rows summed) within 1e-6 of its largest value (measured 3.7e-13).
"""

import dataclasses
import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
import numpy as np
from jaxsph import api, parallel
from jaxsph.time import driver

def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(a))), 1e-300))

out = {"n_devices": len(jax.devices())}
import time
# (damage, ((devices, halos), ...)): the explicit halos on every case, GSPMD on one of each
for dmg, ks in (("none", ((2, "explicit"), (4, "explicit"), (2, "gspmd"))), ("bond", ((4, "explicit"), (4, "gspmd")))):
    cfg = api.config_for("panov", dim=1, sph__spacing="0.2 mm", run__t_end="7 us")
    # the rate-form law: the nonlocal one (copper's default) is refused sharded (tests/test_material_fracture.py)
    cfg = api.set_config(cfg, "damage.model", "none" if dmg == "none" else "cochran-banner")
    sim = api.build(cfg)
    r0 = driver.run(sim, 7.0, 0.05)
    rng = np.random.default_rng(1)
    order = np.concatenate([a + rng.permutation(b - a) for a, b, _ in sim.static.body_slices])
    for k, halos in ks:
        t0 = time.perf_counter()
        r = parallel.run(sim, 7.0, 0.05, devices=k, order=order, halos=halos)
        print(dmg, k, halos, "wall", time.perf_counter() - t0, "jit", r.jit_s, file=sys.stderr)
        d = {"gauges": max(rel(r0.gauges[g], r.gauges[g]) for g in r0.gauges), "energy": rel(r0.energy, r.energy),
             "n": int(r.sim.static.n), "broken0": int(np.sum(np.asarray(r0.sim.state.D) >= 1)),
             "broken": int(np.sum(np.asarray(r.sim.state.D) >= 1))}
        for f in ("u", "v", "s", "p", "E") + (("D",) if dmg != "none" else ()):  # (no damage: D is [N, 0])
            d[f] = rel(getattr(r0.sim.state, f), getattr(r.sim.state, f))
        d["D_width"] = [int(r0.sim.state.D.shape[1]), int(r.sim.state.D.shape[1])]
        out[f"{dmg}_{k}_{halos}"] = d
# a CFL violation: the explicit path's shards agree on the first one and report it as the unsharded run does
# (the Panov order: at t = 0 the ratios of a body tie exactly and argmax takes the first row in either order)
cfg = api.set_config(api.config_for("panov", dim=1, sph__spacing="0.2 mm"), "damage.model", "none")
sim = api.build(api.set_config(cfg, "run.dt", "0.1 us"))
msgs = []
for fn in (lambda: driver.run(sim, 0.5, 0.5), lambda: parallel.run(sim, 0.5, 0.5, devices=4)):
    try:
        fn()
        msgs.append(None)
    except driver.SimulationError as e:
        msgs.append(str(e))
out["cfl"] = msgs
# the collectives of the explicit path's compiled block without particle contact (the bond path alone)
sys.path.insert(0, "benchmarks")
import halo as bench
from jaxsph import halo
cfg = api.set_config(api.config_for("panov", dim=1, sph__spacing="0.2 mm", damage__model="cochran-banner"),
                     "contact.enabled", False)
s = parallel.shard(api.build(cfg), 2, halos="explicit")
plan, npad = s.sharding.halo, s.static.n
low = halo._advance.lower(halo.placed(s.carry, s.sharding.mesh, npad), s.params, plan.geom,
                          halo.local_static(s.static, plan), 1, 1, s.sharding.mesh, npad)
counts, shapes = bench.collectives(low.lowered.compile().as_text())
out["hlo"] = {"counts": dict(counts), "all_gather": dict(shapes), "npad": npad, "halo_rows": plan.halo_rows}
# with particle contact on: where the compiled step all-gathers particle rows (only inside the
# conditionals of the list rebuild and the pair loop: a step with neither gathers nothing)
import re
cfg = api.set_config(api.config_for("panov", dim=1, sph__spacing="0.2 mm"), "damage.model", "none")
s = parallel.shard(api.build(cfg), 2, halos="explicit")
plan, npad = s.sharding.halo, s.static.n
low = halo._advance.lower(halo.placed(s.carry, s.sharding.mesh, npad), s.params, plan.geom,
                          halo.local_static(s.static, plan), 1, 1, s.sharding.mesh, npad)
comps, cur, branches = {}, None, set()
for line in low.lowered.compile().as_text().splitlines():
    m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
    if m:
        cur = m.group(1)
        comps[cur] = []
    elif cur is not None:
        comps[cur].append(line)
        for b in re.findall(r"branch_computations=\{([^}]*)\}", line):
            branches.update(x.strip().lstrip("%") for x in b.split(","))
rows = {c: [re.search(r"= (\S+) all-gather", l).group(1) for l in body if " all-gather(" in l]
        for c, body in comps.items()}
out["contact_gathers"] = {"npad": npad, "in_branches": sorted(g for c, gs in rows.items() if c in branches for g in gs),
                          "outside": sorted(g for c, gs in rows.items() if c not in branches for g in gs)}
# a vmap (an ensemble of two initial velocities) through the explicit-halo scan against each unsharded run
import equinox as eqx
import jax.numpy as jnp
from jaxsph.time import scan
sim = api.build(api.set_config(api.config_for("panov", dim=1, sph__spacing="0.2 mm"), "damage.model", "none"))
s = parallel.shard(sim, 2)
def scaled(c, a):
    return eqx.tree_at(lambda t: t.state.v, c, c.state.v * a)
def sharded(a):
    return halo.advance(scaled(s.carry, a), s.params, s.static, 10, 15, plan=s.sharding.halo, mesh=s.sharding.mesh,
                        npad=s.static.n, gauges_only=True)[1]
a = jnp.asarray([0.9, 1.1])
gb = jax.vmap(sharded)(a)
out["vmap"] = [rel(scan.advance(scaled(sim.carry, a[i]), sim.params, sim.geom, sim.static, 10, 15,
                                gauges_only=True)[1], gb[i]) for i in range(2)]
print("RESULT " + json.dumps(out))
"""


@pytest.fixture(scope="module")
def sharded():
    flags = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def test_four_host_devices(sharded):
    print(json.dumps(sharded, indent=1))  # the measured differences (pytest -s)
    assert sharded["n_devices"] == 4


@pytest.mark.parametrize("case", ["2_explicit", "4_explicit", "2_gspmd"])
def test_sharded_equals_unsharded_no_damage(sharded, case):
    d = sharded[f"none_{case}"]
    assert d["n"] == 135  # the padding is removed from the result
    assert d["gauges"] < 1e-12 and d["energy"] < 1e-12, d
    for f in ("u", "v", "s", "p", "E"):
        assert d[f] < 1e-10, (f, d)
    assert d["D_width"] == [0, 0]  # no bond history carried without a damage model, sharded or not


@pytest.mark.parametrize("halos", ["explicit", "gspmd"])
def test_sharded_equals_unsharded_with_damage(sharded, halos):
    d = sharded[f"bond_4_{halos}"]
    assert d["broken0"] > 0 and d["broken"] == d["broken0"], d  # the target spalls, the same bonds break
    assert d["gauges"] < 1e-6, d
    # the ledger too: damage work and contact activation summed over the shards
    assert d["energy"] < 1e-6, d  # measured 3.7e-13


def test_sharded_reports_the_same_cfl_violation(sharded):
    unsharded, explicit = sharded["cfl"]
    assert unsharded is not None and "CFL violated" in unsharded and explicit == unsharded


def test_explicit_halo_compiles_without_full_all_gather(sharded):
    """The bond path under shard_map: the halo travels by collective-permute
    (2 rows per shard for 1-D slabs), no all-gather of a particle array;
    the only all-gathers are the CFL/NaN check's [k, 7] and [k, 2] rows."""
    h = sharded["hlo"]
    assert h["halo_rows"] == 2 and h["counts"].get("collective-permute", 0) > 0, h
    for shape in h["all_gather"]:
        assert str(h["npad"]) not in shape and shape.split("[")[1].startswith("2,"), h


def test_contact_gathers_particles_only_where_it_needs_them(sharded):
    """Explicit halos with particle contact on (Panov 1-D, 2 shards): the
    all-gathers of particle rows (x, v: [136, 1]) sit only in the branches
    of the list rebuild and of the pair loop (taken when a particle has
    moved half the skin, or some pair can touch); outside them the step
    gathers only the check rows ([2, 7], [2, 2])."""
    g = sharded["contact_gathers"]
    npad = str(g["npad"])
    assert len(g["in_branches"]) >= 3 and all(f"[{npad}," in x for x in g["in_branches"]), g
    assert g["outside"] and not any(npad in x for x in g["outside"]), g


def test_vmap_through_the_sharded_scan(sharded):
    """An ensemble (``vmap`` over two initial velocities, 0.9 and 1.1 of
    the flyer's) through the explicit-halo scan on 2 devices: each member
    equals its own unsharded run within 1e-12 of its peak gauge (measured
    3.2e-16), as the no-damage sharded run does."""
    assert len(sharded["vmap"]) == 2 and max(sharded["vmap"]) < 1e-12, sharded["vmap"]


@pytest.fixture(scope="module")
def panov_2d():
    from jaxsph import api

    return api.build(api.config_for("panov", dim=2, sph__spacing="0.5 mm", extrusion__n_transverse=2,
                                    damage__model="cochran-banner"))  # the nonlocal law is not sharded


def test_halo_plan_remaps_bonds(panov_2d):
    """Every shard's bonds and partner rows, read through its local numbering
    [own; halo; ghosts], are the global table's (2-D with mirror ghosts, 4
    shards); the halo is a small part of a slab."""
    import jax
    import numpy as np

    from jaxsph import halo, parallel

    s = parallel.shard(panov_2d, 1, pad_multiple=4)
    part = dataclasses.replace(s.sharding.partition, n_devices=4)
    plan = halo.build(s.geom, s.static, part)
    g, R = s.geom, plan.rows
    assert s.static.n_ghost > 0 and 0 < plan.halo_rows < R
    for r in range(4):
        lg = jax.tree_util.tree_map(lambda a: np.asarray(a[r]), plan.geom)
        ids = plan.ext_ids[r]
        assert len(ids) == R + plan.halo_rows + plan.n_ghost_local
        assert np.array_equal(ids[np.asarray(lg.nbr)], np.asarray(g.nbr)[r * R:(r + 1) * R])
        assert np.array_equal(ids[np.asarray(lg.partner_row)], np.asarray(g.partner_row)[r * R:(r + 1) * R])
        gs = np.asarray(lg.ghost_src)[:np.sum(ids[R + plan.halo_rows:] >= s.static.n)]
        n_gh = len(gs)  # the local ghosts' sources are the global ghosts' sources
        gh = ids[R + plan.halo_rows:R + plan.halo_rows + n_gh] - s.static.n
        assert np.array_equal(ids[gs], np.asarray(g.ghost_src)[gh])


def test_partition_keeps_bodies_contiguous(panov_2d):
    from jaxsph import parallel

    sim = panov_2d
    order = parallel.partition_order(sim)
    for a, b, _ in sim.static.body_slices:
        assert sorted(order[a:b]) == list(range(a, b))
    s = parallel.shard(sim, 1, pad_multiple=4)
    part = s.sharding.partition
    assert (part.n, part.n_pad) == (108, 0) and s.static.n == 108
    s = parallel.shard(sim, 1, pad_multiple=5)  # 108 -> 110: two inert particles, far away, no bonds, fixed
    import numpy as np

    assert s.static.n == 110 and s.static.body_slices[-1][1] == 110
    assert not np.any(np.asarray(s.geom.mask[108:])) and np.all(np.asarray(s.geom.bc_mask[108:]))
    assert np.all(np.asarray(s.geom.nbr[:108]) < 110 + sim.static.n_ghost)
    assert np.all(np.asarray(s.geom.nbr[:108][np.asarray(sim.geom.nbr) >= 108]) >= 110)  # ghosts shifted
