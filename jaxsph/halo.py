"""Explicit halos: the sharded step under ``jax.shard_map``.

:mod:`jaxsph.parallel` places the particle rows on a 1-D mesh ``('p',)`` in
contiguous slabs of ``R = N/k`` rows.  Its default (``halos="gspmd"``)
leaves the communication of the bond gathers ``x[nbr]`` to the SPMD
partitioner, which all-gathers the whole gathered array.  Here
(``halos="explicit"``) every shard runs the unchanged physics of
:func:`jaxsph.time.step.step` on its own rows, with:

1. **A static halo** (:func:`build`, numpy, at set-up).  The TL-SPH bonds
   are fixed at t = 0 (theory §2), so the remote rows that shard ``r``'s
   bonds read are known once: the real partners ``nbr`` outside the slab,
   the sources of the mirror ghosts its bonds reach (theory §6), and the rows
   holding the other copies of its bonds (``partner_row``: the damage and
   the force's partner term, theory §2, §5).  They are grouped by the shard
   that owns them, at the offset ``o = (s - r) mod k``; each offset with
   traffic is one ``lax.ppermute`` of ``S_o`` rows (the largest need at that
   offset, padded), so a shard sends and receives ``H = Σ_o S_o`` rows per
   exchanged field (only ``o = 1`` and ``o = k-1`` for slabs thicker than a
   bond).
2. **A local numbering.**  A shard's extended arrays are ``[own R; halo H;
   ghosts G_r]`` (its ghosts only, their sources remapped into own + halo);
   ``nbr`` and ``partner_row`` are remapped into it.  :mod:`jaxsph.sph.ghosts`'
   ``extend_*`` and :func:`jaxsph.solvers.tlsph.partner_values` exchange the
   halo when ``geom.halo`` is set (:meth:`~jaxsph.collectives.Halo.exchange`);
   nothing else of the physics changes.
3. **Global reductions** with ``psum`` (energies, ledger, momentum, gauges,
   contact and wall potential) where ``static.axis_name`` is set; the CFL
   and finiteness checks combine the shards' first violations
   (:func:`~jaxsph.collectives.global_errors`).  Materials are evaluated per
   row by material index (a slab may hold two bodies).
4. **Contact** (theory §6): the list rows stay with their particles; the
   candidates *and* the contact force read all-gathered positions and
   velocities (:func:`~jaxsph.collectives.contact_forces`): contact pairs
   are not fixed at set-up, so no static halo covers them.  With particle
   contact on, the step therefore all-gathers ``x`` and ``v`` in the steps
   that rebuild the list (a particle moved half the skin; the check is on
   the own rows, combined by ``pmax``) or in which some pair can touch
   (inside those branches only: one undamaged body gathers nothing between
   rebuilds, ``tests/test_parallel.py``); the bond gathers never do.

Not supported here: an updated reference configuration (as in
:mod:`jaxsph.parallel`).  A ``vmap`` of :func:`advance` (an ensemble of
initial states or parameters) runs through the same ``shard_map``
(``tests/test_parallel.py``); :mod:`jaxsph.ensemble`'s driver does not use
it yet.

Layers: the collectives a shard's step calls (the halo exchange, ``gsum``,
``global_errors``, ``contact_forces``) live below the step in
:mod:`jaxsph.collectives` (re-exported here); this module, the set-up and
the sharded scan, sits above :mod:`jaxsph.time.scan`.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from .collectives import AXIS, Halo, contact_forces, global_errors, gsum
from .state import ROW_FIELDS
from .time.scan import blocks

__all__ = ["Halo", "build", "HaloPlan", "gsum", "global_errors", "contact_forces", "local_static"]


@dataclasses.dataclass(frozen=True)
class HaloPlan:
    """The set-up's result: ``geom`` every shard's local geometry stacked on
    a leading axis ``[k, ...]``; ``halo_rows`` ``H`` (rows received per
    exchanged field and step, padding included), ``need`` the real need per
    shard, ``n_ghost_local`` ``G_r`` (padded), ``materials`` present;
    ``ext_ids[r]`` the global extended index of each of shard ``r``'s
    extended rows (padding: a row of its own)."""

    geom: object
    rows: int
    halo_rows: int
    need: tuple
    n_ghost_local: int
    materials: tuple
    ext_ids: tuple = ()


def local_static(static, plan: HaloPlan):
    """One shard's :class:`~jaxsph.state.Static`: ``n = R``, its extended
    rows, one (0, R) slice per material (selected per row by ``halo.mat``)."""
    return dataclasses.replace(static, n=plan.rows, n_ghost=plan.halo_rows + plan.n_ghost_local,
                               body_slices=tuple((0, plan.rows, mi) for mi in plan.materials), axis_name=AXIS)


def _needs(nbr, prow, gsrc, npad, R, k):
    """Per shard: ``({offset: remote rows}, ghosts)`` its bonds read."""
    out = []
    for r in range(k):
        lo, hi = r * R, (r + 1) * R
        nb = nbr[lo:hi]
        gh = np.unique(nb[nb >= npad]) - npad
        rows = np.unique(np.concatenate([nb[nb < npad].ravel(), prow[lo:hi].ravel(), gsrc[gh]]))
        rows = rows[(rows < lo) | (rows >= hi)]
        out.append(({o: rows[(rows // R - r) % k == o] for o in range(1, k)}, gh))
    return out


def _pad(a, m, fill):
    return np.concatenate([np.asarray(a, int), np.full(m - len(a), fill, int)])


def build(geom, static, part) -> HaloPlan:
    """The static halo and every shard's local geometry (module docstring,
    1-2) of a simulation sharded by :func:`jaxsph.parallel.shard`."""
    k, npad, G = part.n_devices, part.n + part.n_pad, part.n_ghost
    R = npad // k
    g = jax.tree_util.tree_map(np.asarray, geom)
    if g.F0 is not None:
        raise ValueError("explicit halos: an updated reference configuration is not supported")
    nbr, prow, gsrc = g.nbr.astype(int), g.partner_row.astype(int), g.ghost_src.astype(int)
    need = _needs(nbr, prow, gsrc, npad, R, k)
    offsets = tuple(o for o in range(1, k) if any(len(nd[0][o]) for nd in need))
    S = {o: max(len(nd[0][o]) for nd in need) for o in offsets}
    H = sum(S.values())
    Gm = max((len(nd[1]) for nd in need), default=0)
    mat = np.zeros(npad, np.int32)
    for a, b, mi in static.body_slices:
        mat[a:b] = mi
    shards, ids = zip(*[_one(g, r, R, npad, G, need, offsets, S, H, Gm, mat, k) for r in range(k)])
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *shards)
    stacked = jax.tree_util.tree_map(jnp.asarray, stacked)
    real = tuple(int(sum(len(v) for v in nd[0].values())) for nd in need)
    return HaloPlan(geom=stacked, rows=R, halo_rows=H, need=real, n_ghost_local=Gm,
                    materials=tuple(sorted({int(mi) for _, _, mi in static.body_slices})), ext_ids=ids)


def _one(g, r, R, npad, G, need, offsets, S, H, Gm, mat, k):
    """Shard ``r``'s local geometry (numpy leaves) and its extended rows' global indices."""
    lo, hi = r * R, (r + 1) * R
    halo_ids = np.concatenate([_pad(need[r][0][o], S[o], lo) for o in offsets]) if offsets else np.zeros(0, int)
    gh = need[r][1]
    m = np.full(npad + G, -1)
    m[lo:hi] = np.arange(R)
    pos = 0
    for o in offsets:
        real = need[r][0][o]
        m[real] = R + pos + np.arange(len(real))
        pos += S[o]
    m[npad + gh] = R + H + np.arange(len(gh))
    nbr_l, prow_l = m[g.nbr[lo:hi]], m[g.partner_row[lo:hi]]
    assert nbr_l.min(initial=0) >= 0 and prow_l.min(initial=0) >= 0 and prow_l.max(initial=0) < R + H
    gsrc_l = _pad(m[g.ghost_src[gh]], Gm, 0)
    assert gsrc_l.min(initial=0) >= 0 and gsrc_l.max(initial=0) < R + H
    ext_ids = np.concatenate([np.arange(lo, hi), halo_ids, _pad(npad + gh, Gm, lo)])
    send = []
    for o in offsets:  # this shard (source) sends to r - o what that shard needs from it
        d = (r - o) % k
        send.append(jnp.asarray(_pad(need[d][0][o] - lo, S[o], 0), jnp.int32))
    dt_i = g.nbr.dtype
    gi, gw = g.gauge_idx, g.gauge_w
    own = (gi >= lo) & (gi < hi)
    halo = Halo(send=tuple(send), mat=mat[lo:hi], row0=np.asarray(lo, np.int32), nbr_g=g.nbr[lo:hi],
                ghost_src_g=g.ghost_src, ghost_sign_g=g.ghost_sign, ghost_offset_g=g.ghost_offset,
                spacing_g=g.spacing, K_c_g=g.K_c, rho_c_g=g.rho_c, c_c_g=g.c_c, offsets=offsets, k=k)
    new = {f: getattr(g, f)[lo:hi] for f in _row_fields(g)}
    new.update({f: getattr(g, f)[ext_ids] for f in ("spacing", "V0", "K_c", "rho_c", "c_c", "body_e")})
    new.update(nbr=nbr_l.astype(dt_i), partner_row=prow_l.astype(g.partner_row.dtype),
               ghost_src=gsrc_l.astype(g.ghost_src.dtype),
               ghost_sign=np.concatenate([g.ghost_sign[gh], np.ones((Gm - len(gh),) + g.ghost_sign.shape[1:])]).astype(
                   g.ghost_sign.dtype),
               ghost_offset=np.concatenate([g.ghost_offset[gh], np.zeros((Gm - len(gh),) + g.ghost_offset.shape[1:])]
                                           ).astype(g.ghost_offset.dtype),
               gauge_idx=np.where(own, gi - lo, 0).astype(gi.dtype), gauge_w=np.where(own, gw, 0.0).astype(gw.dtype))
    out = eqx.tree_at(lambda t: [getattr(t, f) for f in new], g, list(new.values()))
    return eqx.tree_at(lambda t: t.halo, out, halo, is_leaf=lambda x: x is None), ext_ids


def _row_fields(g):
    return tuple(f for f in ROW_FIELDS if getattr(g, f) is not None and f not in ("nbr", "partner_row"))


# ---- the sharded scan --------------------------------------------------------

def _carry_specs(carry, npad):
    """``PartitionSpec`` per array leaf of the carry: particle rows of the
    state and the contact list's ``idx, valid, slot`` on ``'p'``, the rest
    (build positions, counters, errors) replicated."""
    def rows(a):
        return P(AXIS) if a.ndim >= 1 and a.shape[0] == npad else P()
    state = jax.tree_util.tree_map(rows, carry.state)
    cl = jax.tree_util.tree_map(lambda a: P(), carry.clist)
    cl = eqx.tree_at(lambda c: (c.idx, c.valid, c.slot), cl, (P(AXIS),) * 3)
    rep = jax.tree_util.tree_map(lambda a: P(), (carry.errors, carry.step))
    return type(carry)(state=state, clist=cl, errors=rep[0], step=rep[1])


@eqx.filter_jit
def _advance(carry, params, gstack, static, n_outer: int, n_inner: int, mesh, npad: int, gauges_only: bool = False,
             checkpoint: bool = False, n_active=None):
    c_arr, c_st = eqx.partition(carry, eqx.is_array)
    p_arr, p_st = eqx.partition(params, eqx.is_array)
    g_arr, g_st = eqx.partition(gstack, eqx.is_array)

    def body(c_arr, p_arr, g_arr, *active):  # active: (n_active,) or ()
        geom = jax.tree_util.tree_map(lambda a: a[0], eqx.combine(g_arr, g_st))
        c, rec = blocks(eqx.combine(c_arr, c_st), eqx.combine(p_arr, p_st), geom, static, n_outer, n_inner,
                        gauges_only=gauges_only, checkpoint=checkpoint, n_active=active[0] if active else None)
        return eqx.partition(c, eqx.is_array)[0], rec

    cspec = _carry_specs(c_arr, npad)
    pspec = jax.tree_util.tree_map(lambda a: P(), p_arr)
    gspec = jax.tree_util.tree_map(lambda a: P(AXIS), g_arr)
    active = () if n_active is None else (n_active,)
    fn = jax.shard_map(body, mesh=mesh, in_specs=(cspec, pspec, gspec) + (P(),) * len(active),
                       out_specs=(cspec, P()), check_vma=False)
    c_out, rec = fn(c_arr, p_arr, g_arr, *active)
    return eqx.combine(c_out, c_st), rec


def placed(carry, mesh, npad: int):
    """The carry in the shardings the sharded scan returns it in
    (:func:`_carry_specs`): the carry that :func:`jaxsph.parallel.place`
    made has the contact list's build positions on ``'p'`` when there are
    no ghosts, which would cost an all-gather and a second compilation."""
    arr, rest = eqx.partition(carry, eqx.is_array)
    arr = jax.device_put(arr, jax.tree_util.tree_map(lambda p: NamedSharding(mesh, p), _carry_specs(arr, npad)))
    return eqx.combine(arr, rest)


def advance(carry, params, static, n_outer: int, n_inner: int, *, plan: HaloPlan, mesh, npad: int,
            gauges_only: bool = False, checkpoint: bool = False, n_active=None):
    """:func:`jaxsph.time.scan.advance` with every shard stepping its own
    rows (:func:`jaxsph.time.step.step` on its local geometry, halos
    exchanged); ``static`` the sharded simulation's (made local here)."""
    return _advance(placed(carry, mesh, npad), params, plan.geom, local_static(static, plan), n_outer, n_inner, mesh,
                    npad, gauges_only=gauges_only, checkpoint=checkpoint, n_active=n_active)
