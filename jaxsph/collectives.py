"""Collectives of the sharded step (:mod:`jaxsph.halo`), below the step.

What one shard of an explicit-halo run calls inside
:func:`jaxsph.time.step.step`: the halo exchange (:meth:`Halo.exchange`, one ``lax.ppermute`` per offset),
global sums (:func:`gsum`, the identity unsharded), the combined first
violation (:func:`global_errors`) and the particle contact over
all-gathered positions (:func:`contact_forces`).  The halo's set-up and the
sharded scan stay in :mod:`jaxsph.halo`, above the step.
"""

from __future__ import annotations

from types import SimpleNamespace

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.experimental import multihost_utils

from .boundaries import contact as _contact
from .boundaries.contact import contact_possible, contact_search_radius, contact_weights
from .sph import neighbours as _nb

__all__ = ["AXIS", "Halo", "gsum", "global_errors", "contact_forces", "to_host"]

AXIS = "p"


def to_host(a) -> np.ndarray:
    """``a`` as a host (numpy) array.  An array that spans devices of other
    processes (a multi-process run, :func:`jaxsph.parallel.initialize`) is
    gathered from every process first: every process must then call this
    for the same arrays in the same order, as with any collective."""
    if isinstance(a, jax.Array) and not a.is_fully_addressable:
        return np.asarray(multihost_utils.process_allgather(a, tiled=True))
    return np.asarray(a)


class Halo(eqx.Module):
    """One shard's halo: ``send[o] [S_o]`` own rows sent at offset
    ``offsets[o]`` (to shard ``r - o``), ``mat [R]`` material index of the own
    rows, ``row0`` the global index of the first own row, and the global
    view the contact needs: ``nbr_g [R, K]`` (own bonds, global extended
    numbering), the global ghosts ``ghost_src_g, ghost_sign_g,
    ghost_offset_g`` and ``spacing_g, K_c_g, rho_c_g, c_c_g [Ne]``."""

    send: tuple
    mat: jax.Array
    row0: jax.Array
    nbr_g: jax.Array
    ghost_src_g: jax.Array
    ghost_sign_g: jax.Array
    ghost_offset_g: jax.Array
    spacing_g: jax.Array
    K_c_g: jax.Array
    rho_c_g: jax.Array
    c_c_g: jax.Array
    offsets: tuple = eqx.field(static=True)
    k: int = eqx.field(static=True)
    axis: str = eqx.field(static=True, default=AXIS)

    def exchange(self, a):
        """``a [R, ...]`` (own rows) -> ``[H, ...]``: the halo rows, one
        ``ppermute`` per offset (shard ``s`` sends ``a[send]`` to ``s - o``)."""
        parts = []
        for o, idx in zip(self.offsets, self.send):
            perm = [(s, (s - o) % self.k) for s in range(self.k)]
            parts.append(lax.ppermute(a[idx], self.axis, perm))
        return jnp.concatenate(parts) if parts else a[:0]


def gsum(x, static):
    """``Σ`` over all shards of a shard's partial sum (identity unsharded)."""
    ax = getattr(static, "axis_name", None)
    return x if ax is None else lax.psum(x, ax)


def global_errors(prev, local, static):
    """The first violation over all shards (:func:`jaxsph.time.checks.check`
    per shard, its particle indices local): the CFL violation of the largest
    ratio (lowest row on ties, as ``argmax``), the non-finite value of the
    lowest shard; particle indices made global (``row0 + i``).  Two
    ``all_gather``s of ``k`` small rows per step."""
    ax = static.axis_name
    row0 = lax.axis_index(ax).astype(jnp.int32) * static.n

    def glob(i):
        return jnp.where(i >= 0, row0 + i, i).astype(jnp.int32)
    cfl_new = (local.cfl_step >= 0) & (prev.cfl_step < 0)
    nan_new = (local.nan_step >= 0) & (prev.nan_step < 0)
    ints = lax.all_gather(jnp.stack([cfl_new.astype(jnp.int32), nan_new.astype(jnp.int32), local.cfl_step,
                                     glob(local.cfl_particle), local.nan_step, glob(local.nan_particle),
                                     local.nan_field.astype(jnp.int32)]), ax)  # [k, 7]
    ratios = lax.all_gather(jnp.stack([jnp.where(cfl_new, local.cfl_ratio, -jnp.inf), local.cfl_ratio]), ax)
    w = jnp.argmax(ratios[:, 0])
    f = jnp.argmax(ints[:, 1])
    cfl_any, nan_any = jnp.any(ints[:, 0] > 0), jnp.any(ints[:, 1] > 0)
    return type(prev)(
        cfl_step=jnp.where(cfl_any, ints[w, 2], prev.cfl_step),
        cfl_particle=jnp.where(cfl_any, ints[w, 3], prev.cfl_particle),
        cfl_ratio=jnp.where(cfl_any, ratios[w, 1], prev.cfl_ratio),
        nan_step=jnp.where(nan_any, ints[f, 4], prev.nan_step),
        nan_particle=jnp.where(nan_any, ints[f, 5], prev.nan_particle),
        nan_field=jnp.where(nan_any, ints[f, 6], prev.nan_field),
    )


def _global_ext(a, h, offset=False):
    """All-gathered rows ``[Npad, ...]`` extended with the global ghosts."""
    if h.ghost_src_g.shape[0] == 0:
        return a
    gh = a[h.ghost_src_g] * h.ghost_sign_g
    return jnp.concatenate([a, gh + h.ghost_offset_g if offset else gh])


def contact_forces(st, bw, clist, params, geom, static, x):
    """One shard's particle contact (theory §6; module docstring, 4): the list
    rebuilt from the all-gathered positions when a particle has moved half
    the skin (the same decision on every shard), the force of each own row
    over its listed partners.  Positions and velocities are all-gathered
    only in a step that rebuilds the list or computes the force (some pair
    can touch, on some shard).  Returns ``(f_spring, f_damp, pe, clist,
    active, e)`` (``pe`` summed over shards; ``active`` and ``e`` [R, C] as
    ``time.step.forces`` keeps them: the weights and each pair's potential at
    full weight, for ``time.step.contact_activation``)."""
    h, R = geom.halo, static.n
    r_s, skin = contact_search_radius(SimpleNamespace(spacing=h.spacing_g), static)

    def gathered():  # positions and velocities of every particle and ghost: only where the list or the force needs them
        return (_global_ext(lax.all_gather(x, h.axis, tiled=True), h, offset=True),
                _global_ext(lax.all_gather(st.v, h.axis, tiled=True), h))

    def rebuild(c):
        xge = gathered()[0]
        cells, order, hs = _nb._buckets(xge, r_s, static.hash_size)
        rows = jnp.arange(R)
        out = _nb._rows(xge, rows + h.row0.astype(rows.dtype), cells, order, hs, h.nbr_g, geom.mask,
                        r_s, c.idx.shape[1], static.cell_capacity, static.hash_size)
        new = _nb._finish(xge, *out, c.idx.shape[1], c)
        over = lax.pmax(new.overflow.astype(jnp.int32), h.axis) > 0
        return eqx.tree_at(lambda t: (t.overflow, t.max_count), new, (over, lax.pmax(new.max_count, h.axis)))
    # the skin check on the own rows, combined over the shards (a ghost moves as its source does): no
    # all-gather in a step that neither rebuilds the list nor has a pair that can touch
    moved = jnp.max(jnp.sum((x - lax.dynamic_slice_in_dim(clist.x_build, h.row0, R)) ** 2, axis=-1),
                    initial=0.0) > (0.5 * skin) ** 2
    clist = lax.cond(lax.pmax(moved.astype(jnp.int32), h.axis) > 0, rebuild, lambda c: c, clist)
    # the contact view [own R; global Ne]: own rows first, partners at R + global index
    cl = eqx.tree_at(lambda c: c.idx, clist, clist.idx + R)
    cg = SimpleNamespace(**{f: jnp.concatenate([getattr(geom, f)[:R], getattr(h, f + "_g")])
                            for f in ("spacing", "K_c", "rho_c", "c_c")})

    def on(_):
        active = contact_weights(clist, bw.broken, st.D, geom, params)
        xge, vge = gathered()
        xc, vc = jnp.concatenate([x, xge]), jnp.concatenate([st.v, vge])
        rest = _contact.rest_lengths(clist, st.l_touch, geom, params.contact)
        out = _contact.contact_force(xc, vc, cl, active, cg, params.contact, static.dim, params.damage.smooth_width,
                                     rest=rest, pair_energy=True)
        return out[:3] + (active, out[3])

    def off(_):
        z, zc = jnp.zeros_like(st.u), jnp.zeros(clist.idx.shape, st.u.dtype)
        return z, z, jnp.zeros((), st.u.dtype), zc, zc
    # the same decision on every shard (the pair loop's all-gather is a collective, and the unsharded
    # step's condition is global too)
    go = lax.pmax(contact_possible(clist, st.D, geom).astype(jnp.int32), h.axis) > 0
    fs, fd, pe, active, pair_pe = lax.cond(go, on, off, None)
    return fs, fd, lax.psum(pe, h.axis), clist, active, pair_pe, go
