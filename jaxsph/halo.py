"""Explicit halos: the sharded step under ``jax.shard_map`` (issue #14 item 5).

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
   halo when ``geom.halo`` is set (:meth:`Halo.exchange`); nothing else of
   the physics changes.
3. **Global reductions** with ``psum`` (energies, ledger, momentum, gauges,
   contact and wall potential) where ``static.axis_name`` is set; the CFL
   and finiteness checks combine the shards' first violations
   (:func:`global_errors`).  Materials are evaluated per row by material
   index (a slab may hold two bodies).
4. **Contact** (theory §6): the list rows stay with their particles; the
   candidates *and* the contact force read all-gathered positions and
   velocities (:func:`contact_forces`): contact pairs are not fixed at
   set-up, so no static halo covers them.  With particle contact on, the
   step therefore still all-gathers ``x`` and ``v`` once per step (for the
   contact only); the bond gathers never do.

Not supported here: an updated reference configuration (as in
:mod:`jaxsph.parallel`), ensembles.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["Halo", "build", "HaloPlan", "gsum", "global_errors", "contact_forces", "local_static"]

AXIS = "p"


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


def gsum(x, static):
    """``Σ`` over all shards of a shard's partial sum (identity unsharded)."""
    ax = getattr(static, "axis_name", None)
    return x if ax is None else lax.psum(x, ax)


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
    from .parallel import _ROW_FIELDS

    return tuple(f for f in _ROW_FIELDS if getattr(g, f) is not None and f not in ("nbr", "partner_row"))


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
    over its listed partners.  Returns ``(f_spring, f_damp, pe, clist,
    active, e)`` (``pe`` summed over shards; ``active`` and ``e`` [R, C] as
    ``time.step.forces`` keeps them: the weights and each pair's potential at
    full weight, for ``time.step.contact_activation``)."""
    from .boundaries import contact as _contact
    from .sph import neighbours as _nb
    from .time.step import contact_needed, contact_search_radius, contact_weights

    h, R = geom.halo, static.n
    xge = _global_ext(lax.all_gather(x, h.axis, tiled=True), h, offset=True)
    vge = _global_ext(lax.all_gather(st.v, h.axis, tiled=True), h)
    r_s, skin = contact_search_radius(SimpleNamespace(spacing=h.spacing_g), static)

    def rebuild(c):
        cells, order, hs = _nb._buckets(xge, r_s, static.hash_size)
        rows = jnp.arange(R)
        out = _nb._rows(xge, rows + h.row0.astype(rows.dtype), cells, order, hs, h.nbr_g, geom.mask,
                        r_s, c.idx.shape[1], static.cell_capacity, static.hash_size)
        new = _nb._finish(xge, *out, c.idx.shape[1], c)
        over = lax.pmax(new.overflow.astype(jnp.int32), h.axis) > 0
        return eqx.tree_at(lambda t: (t.overflow, t.max_count), new, (over, lax.pmax(new.max_count, h.axis)))
    clist = lax.cond(_nb.needs_rebuild(xge, clist, skin), rebuild, lambda c: c, clist)
    active = contact_weights(clist, bw.broken, st.D, geom, params)
    # the contact view [own R; global Ne]: own rows first, partners at R + global index
    cl = eqx.tree_at(lambda c: c.idx, clist, clist.idx + R)
    xc, vc = jnp.concatenate([x, xge]), jnp.concatenate([st.v, vge])
    cg = SimpleNamespace(**{f: jnp.concatenate([getattr(geom, f)[:R], getattr(h, f + "_g")])
                            for f in ("spacing", "K_c", "rho_c", "c_c")})

    def on(_):
        rest = _contact.pair_bond_values(clist, st.l_touch, jnp.inf) if params.contact.rest_at_damage else None
        return _contact.contact_force(xc, vc, cl, active, cg, params.contact, static.dim, params.damage.smooth_width,
                                      rest=rest, pair_energy=True)

    def off(_):
        z = jnp.zeros_like(st.u)
        return z, z, jnp.zeros((), st.u.dtype), jnp.zeros(clist.idx.shape, st.u.dtype)
    # the same decision on every shard (the pair loop holds no collective, but
    # the unsharded step's condition is global too)
    go = lax.pmax(contact_needed(active, st.D, geom).astype(jnp.int32), h.axis) > 0
    fs, fd, pe, pair_pe = lax.cond(go, on, off, None)
    return fs, fd, lax.psum(pe, h.axis), clist, active, pair_pe


# ---- the sharded scan --------------------------------------------------------

def _carry_specs(carry, npad):
    """``PartitionSpec`` per array leaf of the carry: particle rows of the
    state and the contact list's ``idx, valid, slot`` on ``'p'``, the rest
    (build positions, counters, errors) replicated."""
    from jax.sharding import PartitionSpec as P

    def rows(a):
        return P(AXIS) if a.ndim >= 1 and a.shape[0] == npad else P()
    state = jax.tree_util.tree_map(rows, carry.state)
    cl = jax.tree_util.tree_map(lambda a: P(), carry.clist)
    cl = eqx.tree_at(lambda c: (c.idx, c.valid, c.slot), cl, (P(AXIS),) * 3)
    rep = jax.tree_util.tree_map(lambda a: P(), (carry.errors, carry.step))
    return type(carry)(state=state, clist=cl, errors=rep[0], step=rep[1])


@eqx.filter_jit
def _advance(carry, params, gstack, static, n_outer: int, n_inner: int, mesh, npad: int, gauges_only: bool = False,
             checkpoint: bool = False):
    from jax.sharding import PartitionSpec as P

    from .time.scan import blocks

    c_arr, c_st = eqx.partition(carry, eqx.is_array)
    p_arr, p_st = eqx.partition(params, eqx.is_array)
    g_arr, g_st = eqx.partition(gstack, eqx.is_array)

    def body(c_arr, p_arr, g_arr):
        geom = jax.tree_util.tree_map(lambda a: a[0], eqx.combine(g_arr, g_st))
        c, rec = blocks(eqx.combine(c_arr, c_st), eqx.combine(p_arr, p_st), geom, static, n_outer, n_inner,
                        gauges_only=gauges_only, checkpoint=checkpoint)
        return eqx.partition(c, eqx.is_array)[0], rec

    cspec = _carry_specs(c_arr, npad)
    pspec = jax.tree_util.tree_map(lambda a: P(), p_arr)
    gspec = jax.tree_util.tree_map(lambda a: P(AXIS), g_arr)
    fn = jax.shard_map(body, mesh=mesh, in_specs=(cspec, pspec, gspec), out_specs=(cspec, P()), check_vma=False)
    c_out, rec = fn(c_arr, p_arr, g_arr)
    return eqx.combine(c_out, c_st), rec


def placed(carry, mesh, npad: int):
    """The carry in the shardings the sharded scan returns it in
    (:func:`_carry_specs`): the carry that :func:`jaxsph.parallel.place`
    made has the contact list's build positions on ``'p'`` when there are
    no ghosts, which would cost an all-gather and a second compilation."""
    from jax.sharding import NamedSharding

    arr, rest = eqx.partition(carry, eqx.is_array)
    arr = jax.device_put(arr, jax.tree_util.tree_map(lambda p: NamedSharding(mesh, p), _carry_specs(arr, npad)))
    return eqx.combine(arr, rest)


def advance(carry, params, static, n_outer: int, n_inner: int, *, plan: HaloPlan, mesh, npad: int,
            gauges_only: bool = False, checkpoint: bool = False):
    """:func:`jaxsph.time.scan.advance` with every shard stepping its own
    rows (:func:`jaxsph.time.step.step` on its local geometry, halos
    exchanged); ``static`` the sharded simulation's (made local here)."""
    return _advance(placed(carry, mesh, npad), params, plan.geom, local_static(static, plan), n_outer, n_inner, mesh,
                    npad, gauges_only=gauges_only, checkpoint=checkpoint)
