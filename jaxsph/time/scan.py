"""The chunked ``lax.scan`` over the pure step: one :func:`advance` for
forward runs and for differentiable (calibration) runs."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..allocator import keep_heap
from ..collectives import gsum
from ..output.gauges import gauge_values
from .loop import block_scan
from .step import Carry, step

__all__ = ["advance", "energies", "momentum", "total_energy", "ENERGY_COLUMNS"]

ENERGY_COLUMNS = ("kinetic", "internal", "contact", "hourglass", "boundary_work", "damage_work")

UNROLL_MAX = 8  # steps of a checkpointed block unrolled (compile time grows with it)


def energies(state, ke, pe, geom, static=None):
    """``[kinetic, internal, contact, hourglass, boundary_work, damage_work]``
    (:data:`ENERGY_COLUMNS`).  Kinetic energy is the mean of the half-step
    values around the last force evaluation, ``pe`` the contact potential
    there; ``contact`` = spring potential + damper dissipation; ``hourglass``
    = energy removed by hourglass forces; ``boundary_work`` = work done by
    boundary conditions; ``damage_work`` = energy released by bond damage
    (:func:`jaxsph.time.step.damage_work`) less what it puts into the
    contact springs (:func:`jaxsph.time.step.contact_activation`), plus the
    work of the force that the stress softening removed
    (:func:`jaxsph.time.step.softening_work`).  With ``static`` of one shard
    (:mod:`jaxsph.halo`) the internal energy is summed over the shards (the
    other terms the step already summed)."""
    ie = gsum(jnp.sum((geom.V0[: state.E.shape[0]] if geom.V00 is None else geom.V00) * state.E), static)
    led = state.ledger
    return jnp.stack([ke, ie, pe + led.contact_dissipated, led.hourglass_work, led.boundary_work, led.damage_work])


def total_energy(e):
    """The conserved total of :func:`energies` rows ``e [..., 6]``: kinetic +
    internal + contact + hourglass + damage work − boundary work."""
    return e[..., :4].sum(-1) - e[..., 4] + e[..., 5]


def momentum(state, geom, static=None):
    """Total linear momentum ``[d]`` (over all shards with one shard's ``static``)."""
    return gsum(jnp.sum(geom.mass[:, None] * state.v, axis=0), static)


def advance(carry: Carry, params, geom, static, n_outer: int, n_inner: int, *, gauges_only: bool = False,
            checkpoint: bool = False, n_active=None):
    """Run ``n_outer × n_inner`` steps; record after every ``n_inner`` steps.

    Returns ``(carry, records)``: ``records = (t [n_outer], gauges [n_outer,
    Ng], energies [n_outer, 5], momentum [n_outer, d])``, or with
    ``gauges_only`` just ``gauges [n_outer, Ng]`` (calibration).

    ``checkpoint`` rematerialises each block of ``n_inner`` steps in the
    backward pass (``jax.checkpoint`` on the outer scan body): reverse-mode
    memory is ``n_outer`` carries plus one block of ``n_inner``, instead of
    one carry per step.  Under ``jax.grad`` capacities are frozen: the caller
    must check ``carry.clist.overflow``.  With ``checkpoint`` the steps of a
    block are unrolled (up to :data:`UNROLL_MAX`): the block's backward pass
    then has no inner loop over stacked residuals (1-D Panov: gradient /
    forward CPU time 8.2 -> 5.5, ``benchmarks/grad_memory.py``).

    ``n_active`` (an int32 array): run only the first ``n_active`` blocks
    of a program compiled for ``n_outer`` (the driver's chunks:
    :func:`jaxsph.time.loop.block_scan`); the records after them are zeros.

    The first call sets the allocator to keep freed buffers
    (:func:`jaxsph.allocator.keep_heap`).
    """
    keep_heap()
    return _advance(carry, params, geom, static, n_outer, n_inner, gauges_only=gauges_only, checkpoint=checkpoint,
                    n_active=n_active)


@eqx.filter_jit
def _advance(carry, params, geom, static, n_outer, n_inner, *, gauges_only, checkpoint, n_active=None):
    """The jitted body of :func:`advance`."""
    return blocks(carry, params, geom, static, n_outer, n_inner, gauges_only=gauges_only, checkpoint=checkpoint,
                  n_active=n_active)


def blocks(carry, params, geom, static, n_outer, n_inner, *, gauges_only, checkpoint, n_active=None):
    """The scan of :func:`advance` (traced, not jitted): ``n_outer`` blocks of
    ``n_inner`` steps, a record after each (:func:`jaxsph.time.loop.block_scan`);
    also one shard's body under ``shard_map`` (:mod:`jaxsph.halo`, whose
    ``static`` makes the records' sums global)."""

    def record(c, outs):
        pes, kes = outs
        g = gauge_values(c.state, geom, params, static)
        if gauges_only:
            return g
        return (c.state.t, g, energies(c.state, kes[-1], pes[-1], geom, static), momentum(c.state, geom, static))

    unroll = min(n_inner, UNROLL_MAX) if checkpoint else 1
    return block_scan(lambda c: step(c, params, geom, static), record, carry, n_outer, n_inner, unroll=unroll,
                      checkpoint=checkpoint, n_active=n_active)
