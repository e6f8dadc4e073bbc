"""Neighbour lists with a search radius per particle (variable h).

The UL-SPH list of :mod:`jaxsph.solvers.ulsph` (``search = "global"``) finds
every pair within ``κ max(h) (1 + skin)``: one cell size, the largest
smoothing length.  Detonation products that expand into vacuum reach
``h = 4 h0`` at a free end while the rest of the charge is at ``h ≈ h0``:
every particle then carries the partners of a radius ``4×`` its own,
``O((4 κ h0/ℓ)^3)`` in 3-D (thousands), and so does every pair array of
the step.  That is what ran the 3-D Mock–Holt run out of memory.

Here (``search = "levels"``) particle ``k`` has its own search radius
``R_k = κ h_k (1 + skin)`` at the build, and the list holds the pairs with
``r < max(R_i, R_j)`` — a superset of the pairs the SPH sums need (the
kernel average ``½(∇W(h_i) + ∇W(h_j))`` vanishes for ``r ≥ κ max(h_i,
h_j)``), and symmetric (``j`` lists ``i`` iff ``i`` lists ``j``: the pair
forces stay antisymmetric, momentum exact).

**Levels.**  Cell sizes ``c_L = c0 2^L``, ``L = 0..n_levels-1`` (the top one
raised to the largest ``R`` if it is short, so every particle fits a
level); particle ``k`` belongs to the smallest level with ``c_L ≥ R_k``.
Per level two hashed grids: *cumulative* (the particles of level ``≤ L``)
and *exact* (level ``L`` only).  Row ``i`` (level ``L_i``) scans the
``3^d`` cells around it in the cumulative grid of ``L_i`` — every ``j`` of
level ``≤ L_i`` within ``c_{L_i} ≥ max(R_i, R_j)`` — and in the exact grid
of every level ``L > L_i`` — every ``j`` of level ``L`` within ``c_L ≥
max(R_i, R_j)``.  The sets are disjoint, so no pair is found twice, and no
pair with ``r < max(R_i, R_j)`` is missed.  All grids live in one sorted
key array (key = grid number × table size + cell hash; a particle not in a
grid gets a key past every grid), so a row's scans are ``n_levels × 3^d``
bucket look-ups of static size ``cell_capacity`` (overflow flagged, as in
:mod:`jaxsph.sph.neighbours`).  The hash table is sized by the particle
count, not by the volume the products fill.

**Validity** (the rebuild test): a pair missing from the list has ``r_b ≥
max(R_i, R_j)`` at the build; it interacts now only if ``r < κ max(h_i,
h_j)``, and ``r ≥ r_b - d_i - d_j`` (``d`` the displacements since the
build).  So the list is valid while ``κ h_k + d_k + max_j d_j ≤ R_k`` for
every (extended) particle ``k``.

:func:`build_cross_levels` is the same for the UL–TL cross list of
:mod:`jaxsph.solvers.coupling`: UL particle ``i`` needs the TL particles
within its own ``R_i``; TL particles are put in one grid per level and row
``i`` scans the grid of its level only.
"""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp

from .neighbours import ROW_BLOCK, ContactList, _compact, _hash, _list_counts, _scan_buckets

__all__ = ["n_levels_for", "level_sizes", "levels_of", "build_level_list", "level_list_valid", "build_cross_levels"]


def n_levels_for(r_max_possible, c0):
    """Number of levels with ``c0 2^(n-1) ≥ r_max_possible`` (at least 1)."""
    return 1 + max(0, int(math.ceil(math.log2(max(r_max_possible / c0, 1.0)) - 1e-9)))


def level_sizes(c0, n_levels, r_max):
    """Cell sizes ``[n_levels]``: ``c0 2^L``, the top one at least ``r_max``."""
    s = c0 * (2.0 ** jnp.arange(n_levels, dtype=jnp.asarray(r_max).dtype))
    return s.at[-1].set(jnp.maximum(s[-1], r_max * (1.0 + _GUARD)))


# a radius sits in a cell at least (1 + _GUARD) times larger: two points
# closer than the cell size are then in adjacent cells despite the rounding
# of floor(x / cell)
_GUARD = 1e-9


def levels_of(R, sizes):
    """Level of each radius: the smallest ``L`` with ``sizes[L] ≥ R (1 + ε)``."""
    n = sizes.shape[0]
    return jnp.sum(R[:, None] * (1.0 + _GUARD) > sizes[None, : n - 1], axis=1).astype(jnp.int32)


def _cells(x, inv):
    """Cell indices ``[d]`` of ``x`` for the reciprocal cell size ``inv``:
    one formula (a product, not a division, which XLA may rewrite) for the
    grid and for the queries, so a point's cell is the same in both."""
    return jnp.floor(x * inv).astype(jnp.int32)


def _offsets(d):
    return jnp.array(list(itertools.product((-1, 0, 1), repeat=d)), jnp.int32)


# candidates per block of rows: a build's temporaries are [rows, candidates]
# (positions: 24 bytes each in float64), so blocks of at most this many
# candidates keep them near 100 MB whatever the bucket size
CANDIDATE_BLOCK = 1 << 22


def _blocked(fn, n_rows, n_out_counts, n_cand):
    """``fn(rows)`` over ``0..n_rows-1`` in blocks of at most
    :data:`ROW_BLOCK` rows and :data:`CANDIDATE_BLOCK` candidates (``n_cand``
    per row; ``lax.map``, every row depends on its own data only).  ``fn``
    returns per-row arrays and, last, one bool (any bucket overflow)."""
    block = max(1, min(ROW_BLOCK, CANDIDATE_BLOCK // max(n_cand, 1)))
    if n_rows <= block:
        return fn(jnp.arange(n_rows))
    nb = -(-n_rows // block)
    rows = jnp.minimum(jnp.arange(nb * block), n_rows - 1).reshape(nb, block)
    out = jax.lax.map(fn, rows)
    flat = lambda a: a.reshape((nb * block,) + a.shape[2:])[:n_rows]  # noqa: E731
    return tuple(flat(a) for a in out[:n_out_counts]) + (jnp.any(out[-1]),)


def build_level_list(x_ext, R_ext, n_real, *, c0, n_levels, capacity, cell_capacity, table_size,
                     prev: ContactList | None = None) -> ContactList:
    """The pairs ``r < max(R_i, R_j)`` of the real particles ``0..n_real-1``
    among all extended ones ``x_ext [Ne, d]`` with radii ``R_ext [Ne]``
    (module docstring).  Padding = self, ``slot`` all ``-1`` (no bonds)."""
    ne, d = x_ext.shape
    sizes = level_sizes(c0, n_levels, jnp.max(R_ext))
    lev = levels_of(R_ext, sizes)
    T = int(table_size)
    n_grids = 2 * n_levels
    if n_grids * T + 1 >= 2**31:
        raise ValueError("build_level_list: hash table too large for int32 keys")
    sentinel = jnp.int32(n_grids * T)
    inv = 1.0 / sizes
    cells = jnp.stack([_cells(x_ext, inv[L]) for L in range(n_levels)])  # [n_levels, Ne, d]
    keys = []
    for L in range(n_levels):
        h = _hash(cells[L], T)
        keys.append(jnp.where(lev <= L, (2 * L) * T + h, sentinel))  # cumulative grid of level L
        keys.append(jnp.where(lev == L, (2 * L + 1) * T + h, sentinel))  # exact grid of level L
    keys = jnp.concatenate(keys).astype(jnp.int32)
    order = jnp.argsort(keys)
    ks = keys[order]
    src = (order % ne).astype(jnp.int32)
    n_total = ks.shape[0]
    offs = _offsets(d)

    def rows_fn(rows):
        rows = rows.astype(jnp.int32)
        li = lev[rows]  # [n]
        qk = []
        for q in range(n_levels):
            L = li + q  # [n]
            ok_q = L < n_levels
            Lc = jnp.minimum(L, n_levels - 1)
            cell_r = cells[Lc, rows]  # [n, d]: the grid's own cells
            hq = _hash(cell_r[:, None, :] + offs[None], T)  # [n, 3^d]
            base = (2 * Lc + (1 if q > 0 else 0)) * T
            qk.append(jnp.where(ok_q[:, None], base[:, None] + hq, -1))
        qk = jnp.concatenate(qk, axis=1).astype(jnp.int32)  # [n, n_levels 3^d]
        posc, inb, over = _scan_buckets(ks, qk, cell_capacity, n_total)
        nr = rows.shape[0]
        cand = src[posc].reshape(nr, -1)
        okc = inb.reshape(nr, -1)
        r = jnp.linalg.norm(x_ext[cand] - x_ext[rows][:, None, :], axis=-1)
        okc = okc & (cand != rows[:, None]) & (r < jnp.maximum(R_ext[rows][:, None], R_ext[cand]))
        idx, valid, count = _compact(cand, okc, capacity, rows)
        return idx, valid, count, over

    idx, valid, count, over = _blocked(rows_fn, n_real, 3, n_levels * 3**d * cell_capacity)
    overflow, max_count, n_builds = _list_counts(count, over, capacity, prev)
    slot = jnp.full(idx.shape, -1, jnp.int32)
    return ContactList(idx=idx.astype(jnp.int32), valid=valid, slot=slot, x_build=x_ext, overflow=overflow,
                       max_count=max_count, n_builds=n_builds)


def level_list_valid(x_ext, reach_now, x_build, R_build):
    """True while ``reach_now_k + d_k + max_j d_j ≤ R_build_k`` for every
    ``k`` (``reach_now = κ h`` now): no pair outside the list interacts."""
    d = jnp.sqrt(jnp.sum((x_ext - x_build) ** 2, axis=-1))
    return jnp.all(reach_now + d + jnp.max(d) <= R_build)


def build_cross_levels(xq, Rq, xt, *, c0, n_levels, capacity, cell_capacity, table_size):
    """Every target ``xt [Nt, d]`` within ``Rq [Nu]`` of each query ``xq [Nu,
    d]``: ``(idx [Nu, C] (padding 0), valid, count [Nu], bucket_over)``.  One
    grid of all targets per level; row ``i`` scans the grid of its level."""
    nq, d = xq.shape
    nt = xt.shape[0]
    sizes = level_sizes(c0, n_levels, jnp.max(Rq))
    T = int(table_size)
    if n_levels * T + 1 >= 2**31:
        raise ValueError("build_cross_levels: hash table too large for int32 keys")
    inv = 1.0 / sizes
    keys = jnp.concatenate([L * T + _hash(_cells(xt, inv[L]), T) for L in range(n_levels)]).astype(jnp.int32)
    order = jnp.argsort(keys)
    ks = keys[order]
    src = (order % nt).astype(jnp.int32)
    n_total = ks.shape[0]
    lev = levels_of(Rq, sizes)
    offs = _offsets(d)

    def rows_fn(rows):
        rows = rows.astype(jnp.int32)
        L = lev[rows]
        cell_r = _cells(xq[rows], inv[L][:, None])
        qk = (L[:, None] * T + _hash(cell_r[:, None, :] + offs[None], T)).astype(jnp.int32)
        posc, inb, over = _scan_buckets(ks, qk, cell_capacity, n_total)
        nr = rows.shape[0]
        cand = src[posc].reshape(nr, -1)
        okc = inb.reshape(nr, -1)
        r = jnp.linalg.norm(xt[cand] - xq[rows][:, None, :], axis=-1)
        okc = okc & (r < Rq[rows][:, None])
        idx, valid, count = _compact(cand, okc, capacity, jnp.zeros(nr, jnp.int32))
        return idx, valid, count, over

    return _blocked(rows_fn, nq, 3, 3**d * cell_capacity)
