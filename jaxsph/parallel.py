"""Particle arrays sharded across devices (``jax.sharding``, GSPMD).

A run on ``k`` devices (:func:`shard`, :func:`run`; ``api.simulate(...,
devices=k)``, CLI ``--devices k``):

1. **Static partition of the reference configuration.**  The particles are
   reordered once, at set-up, by a stable sort along the longest axis of the
   reference configuration *within each body* (bodies stay contiguous
   slices, which the constitutive update needs), so that shard ``r`` owns the
   contiguous rows ``[r N/k, (r+1) N/k)``: a slab of the body.  (For the
   Panov lattices, ordered x-slowest, this permutation is the identity.)  The
   permutation is kept; :func:`unshard` maps every output back.
2. **Padding.**  A sharded axis must divide by ``k``: ``N`` is padded with
   inert particles appended to the last body: no bonds (``mask = False``, so
   they are "lost" from the start: no force, no stress), their velocity
   prescribed to zero (``bc_mask``), far outside the configuration
   (so neither contact nor walls reach them), ``E = 0``.  They add nothing
   to any force, gauge, energy or momentum; :func:`unshard` removes them.
3. **Placement.**  Every ``[N, ...]`` array of the state and the geometry is
   placed with ``NamedSharding(Mesh(devices, ('p',)), PartitionSpec('p'))``;
   the ghosts (``[N + G]`` extended arrays), walls, gauges and ``Params`` are
   replicated.  The existing jitted step (:func:`jaxsph.time.step.step`) is
   run on them in one of two ways.  **Explicit halos** (``halos="explicit"``,
   the default; :mod:`jaxsph.halo`): every shard steps its own rows under
   ``jax.shard_map`` with a static halo (the remote rows its bonds read,
   found at set-up and exchanged by ``ppermute``), its bond indices remapped
   into ``[own; halo; ghosts]``, the global sums by ``psum``.  **GSPMD**
   (``halos="gspmd"``): the step is compiled for these shardings
   (:func:`advance`, which keeps the carry sharded at every step with
   ``with_sharding_constraint``); the SPMD partitioner inserts the
   collectives for the bond gathers ``x[nbr]`` that cross a shard boundary
   (it all-gathers whole arrays) and for the global sums (energies,
   momentum, the CFL minimum).
4. **Contact list.**  The list rows (``idx, valid, slot [N, C]``) are
   sharded with their particles (each shard holds the candidate partners of
   its own particles; ``contact="rows"``, the default) or replicated
   (``contact="replicated"``, GSPMD only).  The list is *built* from the
   gathered positions (a hashed cell search over all particles); with
   explicit halos the contact force reads all-gathered positions and
   velocities too (contact pairs are not known at set-up), in the steps
   where some pair can touch.

Results equal the unsharded run to round-off: the per-particle sums run over
the same bond slots in the same order; only global reductions (energies,
momentum, gauges' sums) and the contact partner order may differ in the last
bit (``tests/test_parallel.py``).

**Beyond one machine** (several processes, :func:`initialize`): every
process calls :func:`initialize` (``jax.distributed.initialize``) before
anything else and then runs the same program; ``jax.devices()`` is the
global device list, and :func:`run` with ``devices=None`` (all of them)
builds one mesh over every process.  Each process places and steps only the
rows of its own devices (the set-up, which is numpy, runs whole in every
process); the outputs are gathered (:func:`jaxsph.collectives.to_host`) so
that every process returns the same :class:`~jaxsph.time.driver.Result`.
A writer, a log or a checkpoint must then be given to every process alike
(each of them gathers the state); :func:`jaxsph.api.simulate` writes the
run directory from process 0 only.  Tested with two processes on one
machine (``tests/test_multiprocess.py``: gauges equal the single-process
run to 1e-12, and so does a gradient through the sharded scan).
"""

from __future__ import annotations

import dataclasses
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import halo
from .boundaries.contact import contact_search_radius
from .collectives import to_host
from .config import ConfigError
from .damage import BondDamage
from .damage.averaging import CochranBannerNonlocal, NonlocalTraction
from .output.gauges import gauge_values
from .state import EXT_FIELDS, INDEX_FIELDS, ROW_PADDING, STATE_PADDING
from .time import driver
from .time.loop import block_scan
from .time.scan import energies, momentum
from .time.step import initial_contact_list, step

__all__ = ["initialize", "process_count", "Partition", "partition_order", "shard", "unshard", "advance", "run", "mesh_of", "set_host_devices",
           "default_halos", "to_host"]


@dataclasses.dataclass(frozen=True)
class Partition:
    """How a sharded simulation maps to the original one: ``perm[i]`` is the
    original index of sharded row ``i`` (``i < n``), ``n`` real particles,
    ``n_pad`` inert ones after them, ``n_devices`` shards of ``rows`` rows."""

    perm: np.ndarray
    n: int
    n_pad: int
    n_ghost: int
    n_devices: int
    contact: str = "rows"
    halos: str = "explicit"

    @property
    def rows(self) -> int:
        return (self.n + self.n_pad) // self.n_devices

    @property
    def inverse(self) -> np.ndarray:
        inv = np.empty(self.n, int)
        inv[self.perm] = np.arange(self.n)
        return inv


@dataclasses.dataclass(frozen=True)
class Sharding:
    """A sharded simulation's layout (``Simulation.sharding``): the
    :class:`Partition`, the device ``mesh`` and, with explicit halos, the
    :class:`~jaxsph.halo.HaloPlan` (``None`` with GSPMD)."""

    partition: Partition
    mesh: Mesh
    halo: object = None


def default_halos(contact: str) -> str:
    """``"explicit"`` halos (:mod:`jaxsph.halo`) where they apply (the
    contact list's rows with their particles), else ``"gspmd"``: the
    explicit path equals the GSPMD one to round-off and used 2.2x and 8.8x
    less CPU per warm run on 2 and 4 host devices (docs/benchmarks.md,
    *Sharding*)."""
    return "explicit" if contact == "rows" else "gspmd"


ENV = ("JAXSPH_COORDINATOR", "JAXSPH_NUM_PROCESSES", "JAXSPH_PROCESS_ID")


def initialize(coordinator_address: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, local_devices: int | None = None) -> bool:
    """Join a run of several processes (``jax.distributed.initialize``),
    before JAX's backend starts.  The arguments default to the environment
    variables ``JAXSPH_COORDINATOR`` (``host:port`` of process 0),
    ``JAXSPH_NUM_PROCESSES`` and ``JAXSPH_PROCESS_ID``; without them (and
    without arguments) nothing happens and False is returned.  On CPU each
    process gets ``local_devices`` host devices (default 1), and the
    collectives between processes go through gloo (JAX's CPU default)."""
    env = [os.environ.get(k) for k in ENV]
    addr = coordinator_address or env[0]
    if addr is None and num_processes is None:
        return False
    missing = [k for k, v, a in zip(ENV, env, (addr, num_processes, process_id)) if v is None and a is None]
    if missing:
        raise ConfigError(f"a multi-process run needs {', '.join(missing)} (or the arguments of "
                          f"jaxsph.parallel.initialize)")
    nproc = int(num_processes if num_processes is not None else env[1])
    pid = int(process_id if process_id is not None else env[2])
    if not 0 <= pid < nproc:
        raise ConfigError(f"process id {pid} is not in [0, {nproc})")
    if local_devices is not None:
        set_host_devices(local_devices)
    jax.distributed.initialize(coordinator_address=addr, num_processes=nproc, process_id=pid)
    return True


def process_count() -> int:
    """The number of processes of this run (1 unless :func:`initialize`)."""
    return jax.process_count()


def set_host_devices(k: int) -> None:
    """Ask for ``k`` CPU devices (``jax_num_cpu_devices``); only effective
    before JAX's backend starts (the CLI calls it first).  Accelerators are
    not affected: their device count is the hardware's."""
    try:
        jax.config.update("jax_num_cpu_devices", int(k))
    except Exception:  # backend already initialised: the count is what it is
        pass


def _devices(devices):
    if devices is None:
        return jax.devices()
    if isinstance(devices, int):
        avail = jax.devices()
        if jax.process_count() > 1 and devices != len(avail):
            raise ConfigError(f"devices = {devices} in a run of {jax.process_count()} processes: the mesh spans "
                              f"every process's devices ({len(avail)} in all); pass devices = {len(avail)} or None")
        if devices > len(avail):
            raise ConfigError(f"devices = {devices}, but JAX sees {len(avail)} device(s) ({avail[0].platform}); on CPU "
                              f"start with XLA_FLAGS=--xla_force_host_platform_device_count={devices} "
                              f"(the CLI's --devices does this)")
        return avail[:devices]
    return list(devices)


def mesh_of(devices) -> Mesh:
    """The 1-D mesh ``('p',)`` over ``devices`` (an int, a list, or None: all)."""
    return Mesh(np.array(_devices(devices)), ("p",))


def partition_order(sim) -> np.ndarray:
    """The static partition: a stable sort of the real particles along the
    longest axis of the reference configuration, within each body (bodies
    stay contiguous).  ``order[i]`` = original index of new row ``i``."""
    X = np.asarray(sim.geom.X)
    axis = int(np.argmax(np.ptp(X, axis=0))) if X.size else 0
    parts = [a + np.argsort(X[a:b, axis], kind="stable") for a, b, _ in sim.static.body_slices]
    return np.concatenate(parts) if parts else np.zeros(0, int)


def _pad_positions(X, spacing, n_pad, walls, r_search):
    """Positions for the inert particles: a row far outside the
    configuration, a search radius ×10 apart, clear of every wall."""
    lo, hi = X.min(0), X.max(0)
    span = float(np.max(hi - lo)) + 10 * r_search
    d = X.shape[1]
    for axis in range(d):
        for sgn in (1.0, -1.0):
            base = (hi if sgn > 0 else lo).copy()
            base[axis] += sgn * span
            P = np.tile(base, (n_pad, 1))
            P[:, axis] += sgn * 10 * r_search * np.arange(n_pad)
            wp, wn = walls
            if wp.shape[0] == 0 or np.all(np.einsum("nwa,wa->nw", P[:, None] - wp[None], wn) > spacing):
                return P
    raise ValueError("no place clear of every wall for the padding particles; choose N divisible by the device count")


def shard(sim, devices=None, *, contact: str = "rows", order=None, pad_multiple: int | None = None,
          halos: str | None = None):
    """``sim`` reordered (:func:`partition_order`, or ``order``), padded to a
    multiple of the device count and placed on the mesh (module docstring).
    The result is an ordinary :class:`~jaxsph.builder.Simulation` (run it with
    :func:`run`/:func:`advance`); ``sim.sharding`` is its :class:`Sharding`
    (``.partition`` the :class:`Partition`).  ``pad_multiple`` pads N to a multiple of it
    instead of the device count (a multiple of the device count; testing).
    ``halos="explicit"`` (the default with ``contact="rows"``): the step runs
    under ``shard_map`` with static halos (:mod:`jaxsph.halo`;
    ``sim.sharding.halo`` its :class:`~jaxsph.halo.HaloPlan`); ``"gspmd"``
    (the default with ``contact="replicated"``): the SPMD partitioner places
    the communication."""
    if sim.geom.F0 is not None or (sim.reference_update is not None and sim.reference_update.threshold > 0):
        raise ValueError("sharding a run with an updated reference configuration (re-referencing) is not supported")
    dmg = sim.params.damage
    if isinstance(dmg, BondDamage) and (isinstance(dmg.law, CochranBannerNonlocal)
                                        or isinstance(dmg.traction, NonlocalTraction)):
        # its averaging rows [N, M] index the whole body: neither a shard's halo nor the padding carries them
        raise ConfigError("the nonlocal damage law (damage.model = cochran-banner-nonlocal, copper's default, or "
                          "damage.nonlocal_traction) does not run sharded: run it on one device, or set "
                          "damage.model = cochran-banner")
    if contact not in ("rows", "replicated"):
        raise ValueError(f"contact = {contact!r}: 'rows' or 'replicated'")
    halos = default_halos(contact) if halos is None else halos
    if halos not in ("explicit", "gspmd"):
        raise ValueError(f"halos = {halos!r}: 'explicit' or 'gspmd'")
    if halos == "explicit" and contact != "rows":
        raise ValueError("halos = 'explicit' keeps the contact list's rows with their particles (contact = 'rows')")
    mesh = mesh_of(devices)
    k = mesh.devices.size
    n, G = sim.static.n, sim.static.n_ghost
    perm = partition_order(sim) if order is None else np.asarray(order, int)
    _check_order(perm, sim.static)
    m = k if pad_multiple is None else int(pad_multiple)
    if m % k:
        raise ValueError(f"pad_multiple = {m} is not a multiple of the device count {k}")
    pad = _Padding.of(sim, perm, (-n) % m)
    geom, static = pad.geometry(sim.geom, sim.static)
    state = pad.state(sim.carry.state)
    clist = initial_contact_list(state, geom, static, capacity=sim.carry.clist.idx.shape[1])
    clist = eqx.tree_at(lambda c: c.n_builds, clist, sim.carry.clist.n_builds)
    carry = type(sim.carry)(state=state, clist=clist, errors=sim.carry.errors, step=sim.carry.step)
    part = Partition(perm=perm, n=n, n_pad=pad.n_pad, n_ghost=G, n_devices=k, contact=contact, halos=halos)
    plan = None
    if halos == "explicit":
        plan = halo.build(geom, static, part)
        plan = dataclasses.replace(plan, geom=jax.device_put(plan.geom, NamedSharding(mesh, PartitionSpec("p"))))
    out = dataclasses.replace(sim, carry=carry, geom=geom, static=static, meta=dict(sim.meta),
                              sharding=Sharding(partition=part, mesh=mesh, halo=plan))
    return place(out)


def _check_order(perm, static):
    if sorted(perm.tolist()) != list(range(static.n)):
        raise ValueError("order is not a permutation of the particles")
    for a, b, _ in static.body_slices:
        if perm[a:b].min(initial=a) < a or perm[a:b].max(initial=a) >= b:
            raise ValueError("order must keep every body's particles in its own slice")


@dataclasses.dataclass(frozen=True)
class _Padding:
    """Reorders particle rows by ``perm`` and appends ``n_pad`` padding rows,
    filled by the per-field rules of :mod:`jaxsph.state` (``ROW_PADDING``,
    ``INDEX_FIELDS``, ``STATE_PADDING``)."""

    perm: np.ndarray
    inv: np.ndarray  # old real index -> new
    n_pad: int
    last: int  # template row for the padding (a particle of the last body)
    pad_X: np.ndarray | None

    @classmethod
    def of(cls, sim, perm, n_pad):
        n, g = sim.static.n, sim.geom
        inv = np.empty(n, int)
        inv[perm] = np.arange(n)
        pad_X = None
        if n_pad:
            r_search = float(contact_search_radius(g, sim.static)[0])
            pad_X = _pad_positions(np.asarray(g.X), float(np.max(np.asarray(g.spacing))), n_pad,
                                   (np.asarray(g.wall_point), np.asarray(g.wall_normal)), r_search)
        return cls(perm=perm, inv=inv, n_pad=n_pad, last=int(perm[-1]) if n else 0, pad_X=pad_X)

    def fill(self, a, rule):
        """The padding block of the rows of ``a`` ([n_pad, ...])."""
        n, shape = len(self.inv), (self.n_pad,) + a.shape[1:]
        if rule in ("zero", "one", "false", "true", "inf"):
            value = {"zero": 0, "one": 1, "false": False, "true": True, "inf": np.inf}[rule]
            return np.full(shape, value, a.dtype)
        if rule == "eye":
            return np.broadcast_to(np.eye(a.shape[-1], dtype=a.dtype), shape)
        if rule == "template":
            return np.repeat(a[self.last:self.last + 1], self.n_pad, axis=0)
        if rule == "position":
            return self.pad_X.astype(a.dtype)
        if rule == "self":
            return np.broadcast_to((n + np.arange(self.n_pad))[:, None], shape).astype(a.dtype)
        if rule == "slot":
            return np.broadcast_to(np.arange(a.shape[1])[None], shape).astype(a.dtype)
        raise ValueError(f"unknown padding rule {rule!r}")

    def rows(self, a, rule):
        a = np.asarray(a)[self.perm]
        return np.concatenate([a, self.fill(a, rule)]) if self.n_pad else a

    def index(self, a, space):
        """Particle indices renumbered: real i -> inv[i]; ghost n + g -> n + n_pad + g."""
        n = len(self.inv)
        a = np.asarray(a)
        if space == "real":
            return self.inv[a]
        return np.where(a < n, self.inv[np.minimum(a, n - 1)], a + self.n_pad)

    def geometry(self, g, static):
        n = len(self.inv)
        new = {}
        for name, rule in ROW_PADDING.items():
            a = getattr(g, name)
            if a is not None:
                a = self.index(a, INDEX_FIELDS[name]) if name in INDEX_FIELDS else np.asarray(a)
                new[name] = self.rows(a, rule)
        for name in EXT_FIELDS:
            a = np.asarray(getattr(g, name))
            new[name] = np.concatenate([self.rows(a[:n], "template"), a[n:]])
        for name in ("ghost_src", "gauge_idx"):
            new[name] = self.index(getattr(g, name), INDEX_FIELDS[name])
        geom = eqx.tree_at(lambda t: [getattr(t, f) for f in new], g,
                           [jnp.asarray(v, getattr(g, f).dtype) for f, v in new.items()])
        static = dataclasses.replace(static, n=n + self.n_pad, body_slices=tuple(
            (a, (b + self.n_pad) if b == n else b, mi) for a, b, mi in static.body_slices))
        return geom, static

    def state(self, st):
        fields = list(STATE_PADDING)
        state = eqx.tree_at(lambda s: [getattr(s, f) for f in fields], st,
                            [jnp.asarray(self.rows(getattr(st, f), STATE_PADDING[f])) for f in fields])
        return eqx.tree_at(lambda s: s.history, state,
                           {h: jnp.asarray(self.rows(v, "template")) for h, v in st.history.items()})


def _specs(tree, npad, mesh):
    row = NamedSharding(mesh, PartitionSpec("p"))
    rep = NamedSharding(mesh, PartitionSpec())

    def one(a):
        if not isinstance(a, jax.Array | np.ndarray):
            return None
        return row if (a.ndim >= 1 and a.shape[0] == npad) else rep
    return jax.tree_util.tree_map(one, tree)


def place(sim):
    """Put a sharded simulation's arrays on its mesh (rows sharded, the rest replicated)."""
    part, mesh = sim.sharding.partition, sim.sharding.mesh
    npad = part.n + part.n_pad
    carry = _put(sim.carry, npad, mesh, part.contact)
    geom = _put(sim.geom, npad, mesh)
    params = _put(sim.params, -1, mesh)
    return dataclasses.replace(sim, carry=carry, geom=geom, params=params)


def _put(tree, npad, mesh, contact="rows"):
    arrays, rest = eqx.partition(tree, eqx.is_array)
    if contact == "replicated" and hasattr(arrays, "clist"):
        cl = arrays.clist
        arrays = eqx.tree_at(lambda c: c.clist, arrays, jax.device_put(cl, NamedSharding(mesh, PartitionSpec())),
                             is_leaf=lambda x: x is None)
        specs = _specs(eqx.tree_at(lambda c: c.clist, arrays, None, is_leaf=lambda x: x is None), npad, mesh)
        body = jax.device_put(eqx.tree_at(lambda c: c.clist, arrays, None, is_leaf=lambda x: x is None), specs)
        arrays = eqx.tree_at(lambda c: c.clist, body, arrays.clist, is_leaf=lambda x: x is None)
    else:
        arrays = jax.device_put(arrays, _specs(arrays, npad, mesh))
    return eqx.combine(arrays, rest)


def _constrain(carry, npad, mesh, contact):
    row = NamedSharding(mesh, PartitionSpec("p"))
    rep = NamedSharding(mesh, PartitionSpec())

    def one(a):
        if a.ndim >= 1 and a.shape[0] == npad:
            return jax.lax.with_sharding_constraint(a, row)
        return a
    state = jax.tree_util.tree_map(one, carry.state)
    if contact == "rows":
        clist = eqx.tree_at(lambda c: (c.idx, c.valid, c.slot), carry.clist,
                            tuple(one(a) for a in (carry.clist.idx, carry.clist.valid, carry.clist.slot)))
    else:
        clist = jax.tree_util.tree_map(lambda a: jax.lax.with_sharding_constraint(a, rep), carry.clist)
    return type(carry)(state=state, clist=clist, errors=carry.errors, step=carry.step)


@eqx.filter_jit
def _advance(carry, params, geom, static, n_outer: int, n_inner: int, mesh, npad: int, contact: str,
             gauges_only: bool = False, checkpoint: bool = False, n_active=None):
    def one_step(c):
        c, out = step(_constrain(c, npad, mesh, contact), params, geom, static)
        return _constrain(c, npad, mesh, contact), out

    def record(c, outs):
        pes, kes = outs
        g = gauge_values(c.state, geom, params, static)
        if gauges_only:
            return g
        return c.state.t, g, energies(c.state, kes[-1], pes[-1], geom), momentum(c.state, geom)

    return block_scan(one_step, record, _constrain(carry, npad, mesh, contact), n_outer, n_inner,
                      checkpoint=checkpoint, n_active=n_active)


def advance(carry, params, geom, static, n_outer: int, n_inner: int, *, partition: Partition, mesh: Mesh,
            gauges_only: bool = False, checkpoint: bool = False, n_active=None):
    """:func:`jaxsph.time.scan.advance` for a sharded simulation: the same
    blocks of :func:`~jaxsph.time.step.step`, with the carry's particle rows
    kept on their shards at every step."""
    return _advance(carry, params, geom, static, n_outer, n_inner, mesh, partition.n + partition.n_pad,
                    partition.contact, gauges_only=gauges_only, checkpoint=checkpoint, n_active=n_active)


def advance_for(sim):
    """An ``advance`` with :func:`jaxsph.time.scan.advance`'s signature for
    the driver (``driver.run(..., advance=advance_for(sim))``)."""
    part, mesh = sim.sharding.partition, sim.sharding.mesh
    if part.halos == "explicit":
        plan = sim.sharding.halo

        def adv_x(carry, params, geom, static, n_outer, n_inner, **kw):
            return halo.advance(carry, params, static, n_outer, n_inner, plan=plan, mesh=mesh,
                                npad=part.n + part.n_pad, **kw)
        return adv_x

    def adv(carry, params, geom, static, n_outer, n_inner, **kw):
        return advance(carry, params, geom, static, n_outer, n_inner, partition=part, mesh=mesh, **kw)
    return adv


def unshard_carry(carry, part: Partition):
    """The carry in the original particle order on the host, padding removed
    (the contact list's rows too; its partner indices stay those of the
    sharded order).  Particle indices in ``errors`` are mapped back."""
    perm_inv = part.inverse
    n = part.n

    def st(a):
        a = to_host(a)
        return jnp.asarray(a[:n][perm_inv]) if a.ndim >= 1 and a.shape[0] == n + part.n_pad else jnp.asarray(a)
    state = jax.tree_util.tree_map(st, carry.state)
    err = carry.errors

    def back(i):
        i = int(to_host(i))
        return jnp.asarray(part.perm[i] if 0 <= i < n else i, jnp.int32)
    errors = type(err)(cfl_step=err.cfl_step, cfl_particle=back(err.cfl_particle), cfl_ratio=err.cfl_ratio,
                       nan_step=err.nan_step, nan_particle=back(err.nan_particle), nan_field=err.nan_field)
    clist = jax.tree_util.tree_map(lambda a: jnp.asarray(to_host(a)), carry.clist)
    errors = jax.tree_util.tree_map(lambda a: jnp.asarray(to_host(a)), errors)
    return type(carry)(state=state, clist=clist, errors=errors, step=jnp.asarray(to_host(carry.step)))


def unshard(sim, original):
    """``original`` (the unsharded simulation it was made from) with the
    state of the sharded ``sim``, in the original order (host arrays).  The
    contact list is rebuilt in the original order."""
    part = sim.sharding.partition
    c = unshard_carry(sim.carry, part)
    clist = initial_contact_list(c.state, original.geom, original.static,
                                 capacity=int(sim.carry.clist.idx.shape[1]))
    clist = eqx.tree_at(lambda t: t.n_builds, clist, c.clist.n_builds)
    carry = type(c)(state=c.state, clist=clist, errors=c.errors, step=c.step)
    static = dataclasses.replace(original.static, contact_capacity=sim.static.contact_capacity,
                                 cell_capacity=sim.static.cell_capacity)
    return dataclasses.replace(original, carry=carry, static=static)


class _WriterProxy:
    """Hands a run writer the carry and the result in the original order."""

    def __init__(self, writer, part, original):
        self._w, self._part, self._orig = writer, part, original

    def __getattr__(self, name):
        return getattr(self._w, name)

    def append(self, t, g, e, m, carry):
        return self._w.append(t, g, e, m, unshard_carry(carry, self._part))

    def close(self, res, **kw):
        res = dataclasses.replace(res, sim=unshard(res.sim, self._orig))
        return self._w.close(res, **kw)


def run(sim, t_end, output_dt=None, *, devices=None, contact: str = "rows", order=None, pad_multiple=None,
        halos: str | None = None, writer=None, checkpoint=None, start=None, **kw):
    """:func:`jaxsph.time.driver.run` on ``devices`` (an int, a list, None:
    all): :func:`shard` (``halos``: ``"explicit"`` or ``"gspmd"``, default
    :func:`default_halos`), run, and the :class:`~jaxsph.time.driver.Result`
    with ``res.sim`` in the original order (:func:`unshard`).  ``writer``
    and ``checkpoint`` see the original order too."""
    original = sim
    if start is not None:
        sim = dataclasses.replace(sim, carry=start[0])
    s = shard(sim, devices, contact=contact, order=order, pad_multiple=pad_multiple, halos=halos)
    part = s.sharding.partition
    if start is not None:
        start = (s.carry,) + tuple(start[1:])
    w = None if writer is None else _WriterProxy(writer, part, original)
    ck = None if checkpoint is None else (
        lambda sm, c, d, r: checkpoint(unshard(sm, original), unshard_carry(c, part), d, r))
    # the driver re-allocates the contact list with initial_contact_list on the sharded arrays (fine)
    res = driver.run(s, t_end, output_dt, writer=w, checkpoint=ck, start=start, advance_fn=advance_for(s), **kw)
    res.sim = unshard(res.sim, original)
    return res
