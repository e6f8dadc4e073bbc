"""Current-configuration neighbour search of fixed capacity (for contact).

A Verlet list built from a hashed cell list, in the manner of jax-md's
``partition`` module: shapes are static (``capacity`` partners per particle,
``cell_capacity`` particles per hash bucket), the build runs under ``jit``,
and overflow is recorded in a flag that the Python driver checks between
jitted chunks; it then re-allocates and re-runs the chunk, so no pair is ever
dropped silently.  The list is rebuilt when any particle has moved more than
half the skin since the last build.

Candidates are every extended particle (ghosts included) within
``r_search = r_contact + skin`` of a real particle, *bonded ones included*:
each entry remembers the bond slot that joins the pair (``-1`` if none), so
that a bond broken later by damage turns into a contact pair without a
rebuild.  Hash buckets that collide only add candidates, which the distance
test removes.
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["ContactList", "build_contact_list", "build_contact_list_chunked", "needs_rebuild"]

_PRIMES = (73856093, 19349663, 83492791)


class ContactList(eqx.Module):
    """``idx [N, C]`` partner (extended index; padding = self), ``valid [N, C]``,
    ``slot [N, C]`` bond slot joining the pair or ``-1``, ``x_build [Ne, d]``
    positions at the last build, ``overflow`` (bool), ``max_count`` (int, the
    largest number of partners seen, for re-allocation), ``n_builds``."""

    idx: jax.Array
    valid: jax.Array
    slot: jax.Array
    x_build: jax.Array
    overflow: jax.Array
    max_count: jax.Array
    n_builds: jax.Array


def _hash(cells, table_size):
    d = cells.shape[-1]
    # polynomial combination, then the murmur3 finaliser.  (An XOR of
    # products is symmetric under sign flips: cells (a, b, -c) and (-a, b, c)
    # collide, which mirror ghosts hit systematically.)
    h = jnp.zeros(cells.shape[:-1], jnp.uint32)
    for a in range(d):
        h = (h + cells[..., a].astype(jnp.uint32)) * jnp.uint32(_PRIMES[a])
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    h = h ^ (h >> 16)
    return (h % jnp.uint32(table_size)).astype(jnp.int32)


def _buckets(x_ext, r_search, table_size):
    """Cells, hash-sorted particle order and sorted hashes of all extended particles."""
    cells = jnp.floor(x_ext / r_search).astype(jnp.int32)
    h = _hash(cells, table_size)
    order = jnp.argsort(h)
    return cells, order, h[order]


def _rows(x_ext, rows, cells, order, hs, nbr, mask, r_search, capacity, cell_capacity, table_size):
    """The list of the real particles ``rows`` (an ``arange``): ``(idx, valid,
    slot, count, bucket_over)``; each row depends on its own data only."""
    ne, d = x_ext.shape
    nr = rows.shape[0]
    offsets = jnp.array(list(itertools.product((-1, 0, 1), repeat=d)), jnp.int32)  # [M, d]
    nc = cells[rows][:, None, :] + offsets[None]  # [n, M, d]
    hn = _hash(nc, table_size)  # [n, M]
    posc, in_bucket, bucket_over = _scan_buckets(hs, hn, cell_capacity, ne)
    cand = order[posc].reshape(nr, -1)
    ok = in_bucket.reshape(nr, -1)
    i = rows
    # the distance from one coordinate at a time, each read in hash order at the bucket positions (the
    # same values as x_ext[cand]): XLA's CPU gather of [n, M·cap, d] rows was 8-15x slower than d
    # scalar gathers (10,648-particle block: 105-118 ms against 7-13 ms, half of the rebuild)
    pc = posc.reshape(nr, -1)
    xr = x_ext[rows]
    d2 = sum((x_ext[order, a][pc] - xr[:, a][:, None]) ** 2 for a in range(d))
    r = jnp.sqrt(d2)
    ok = ok & (cand != i[:, None]) & (r < r_search)
    idx, valid, count = _compact(cand, ok, capacity, i)
    # bond slot joining (i, idx) or -1
    eq = (idx[:, :, None] == nbr[:, None, :].astype(idx.dtype)) & mask[:, None, :]
    slot = jnp.where(jnp.any(eq, -1), jnp.argmax(eq, -1), -1)
    slot = jnp.where(valid, slot, -1)
    return idx, valid, slot, count, bucket_over


def _scan_buckets(keys_sorted, qkeys, cell_capacity, n_total):
    """Candidates of query keys ``qkeys [n, Q]`` (``-1``: no query): positions
    into the sorted key array ``[n, Q, cap]``, their membership and the
    bucket-overflow flag (the entry after a bucket's last slot still belongs
    to it).  Keys repeated among the ``Q`` of a row (hash collisions of
    neighbouring cells) are scanned once."""
    q = qkeys.shape[1]
    earlier = jnp.tril(jnp.ones((q, q), bool), -1)
    dup = jnp.any((qkeys[:, :, None] == qkeys[:, None, :]) & earlier[None], axis=-1) | (qkeys < 0)
    start = jnp.searchsorted(keys_sorted, qkeys, side="left")
    pos = start[..., None] + jnp.arange(cell_capacity, dtype=start.dtype)
    posc = jnp.clip(pos, 0, n_total - 1)
    inb = (pos < n_total) & (keys_sorted[posc] == qkeys[..., None]) & ~dup[..., None]
    after = jnp.clip(start + cell_capacity, 0, n_total - 1)
    over = jnp.any((start + cell_capacity < n_total) & (keys_sorted[after] == qkeys) & ~dup)
    return posc, inb, over


def _compact(cand, ok, capacity, pad):
    """Valid candidates to the front, in their order: ``(idx, valid,
    count)``; padding entries hold ``pad [n]``.  Column ``c`` of a row
    holds the candidate at which the running count of valid ones first
    reaches ``c + 1`` (a binary search per column of the prefix sum).  A
    scatter of every candidate to its column gave the same lists at twice
    the cost (10,648-particle block: 140 against 60-80 ms; a sort of the
    candidates was slower still)."""
    m = cand.shape[1]
    pos = jnp.cumsum(ok, axis=1)
    count = pos[:, -1]
    col = jax.vmap(lambda p: jnp.searchsorted(p, jnp.arange(1, capacity + 1, dtype=p.dtype), side="left"))(pos)
    valid = col < m
    idx = jnp.take_along_axis(cand, jnp.minimum(col, m - 1), axis=1)
    return jnp.where(valid, idx, pad[:, None]), valid, count


def _list_counts(count, bucket_over, capacity, prev):
    """``(overflow, max_count, n_builds)`` of a list build, carried over from
    the list ``prev`` it replaces (any earlier overflow stays flagged)."""
    max_count = jnp.max(count)
    overflow = (max_count > capacity) | bucket_over
    n_builds = jnp.asarray(1, jnp.int32)
    if prev is not None:
        overflow = overflow | prev.overflow
        max_count = jnp.maximum(max_count, prev.max_count)
        n_builds = prev.n_builds + 1
    return overflow, max_count, n_builds


# the dtype of a list's partner indices and bond slots: int32 also with float64 enabled (whose
# default integer is int64), as the bond table's nbr; 8 bytes per contact slot less in the carry
LIST_INT = np.int32


def _finish(x_ext, idx, valid, slot, count, bucket_over, capacity, prev):
    overflow, max_count, n_builds = _list_counts(count, bucket_over, capacity, prev)
    return ContactList(idx=idx.astype(LIST_INT), valid=valid, slot=slot.astype(LIST_INT), x_build=x_ext,
                       overflow=overflow,
                       max_count=max_count, n_builds=n_builds)


def build_contact_list(x_ext, n_real, nbr, mask, r_search, *, capacity, cell_capacity, table_size,
                       prev: ContactList | None = None):
    """Build the list for real particles ``0..n_real-1`` against all of
    ``x_ext [Ne, d]``.  ``r_search`` is a Python/array scalar (cm)."""
    cells, order, hs = _buckets(x_ext, r_search, table_size)
    if n_real <= ROW_BLOCK:
        out = _rows(x_ext, jnp.arange(n_real), cells, order, hs, nbr, mask, r_search, capacity, cell_capacity,
                    table_size)
    else:
        out = _rows_blocked(x_ext, n_real, cells, order, hs, nbr, mask, r_search, capacity, cell_capacity,
                            table_size)
    return _finish(x_ext, *out, capacity, prev)


# rows per block of an in-step rebuild: the candidate arrays of
# a build are ``[rows, 3^d × cell_capacity]`` (27 × 24 candidates per row in
# 3-D); built for all rows at once they were ~80 % of the step's temporary
# memory (22.6 of 28.6 kB per particle, float64, the throughput block).  A
# ``lax.map`` over blocks of rows keeps one block's candidates alive.
ROW_BLOCK = 8192


def _rows_blocked(x_ext, n_real, cells, order, hs, nbr, mask, r_search, capacity, cell_capacity, table_size):
    """:func:`_rows` for rows ``0..n_real-1`` in equal blocks of at most
    :data:`ROW_BLOCK` rows under ``lax.map`` (each row depends on its own
    data only: the same list).  The last block is padded with copies of the
    last row, dropped after."""
    nb = -(-n_real // ROW_BLOCK)
    size = -(-n_real // nb)  # equal blocks of at most ROW_BLOCK rows (10,648 rows: 2 x 5324, not 2 x 8192)
    rows = jnp.minimum(jnp.arange(nb * size), n_real - 1).reshape(nb, size)

    def block(r):
        return _rows(x_ext, r, cells, order, hs, nbr[r], mask[r], r_search, capacity, cell_capacity, table_size)

    idx, valid, slot, count, over = jax.lax.map(block, rows)
    flat = lambda a: a.reshape((nb * size,) + a.shape[2:])[:n_real]  # noqa: E731
    return flat(idx), flat(valid), flat(slot), flat(count), jnp.any(over)


def build_contact_list_chunked(x_ext, n_real, nbr, mask, r_search, *, capacity, cell_capacity, table_size,
                               rows_per_chunk=1 << 14):
    """:func:`build_contact_list` (same lists), rows in jitted chunks: the
    ``[N, 3^d × cell_capacity]`` candidate arrays only ever exist for one
    chunk (for the set-up of large bodies).  The cells are found op by op
    outside ``jit``, as :func:`jaxsph.time.step.initial_contact_list` does
    (inside, XLA may round ``x / r`` differently at cell boundaries).
    ``capacity`` may be a function ``max_count -> capacity``: see
    :func:`build_contact_list_setup`, which this calls."""
    return build_contact_list_setup(np.asarray(x_ext), n_real, np.asarray(nbr), np.asarray(mask),
                                    np.asarray(r_search), capacity=capacity, cell_capacity=cell_capacity,
                                    table_size=table_size, rows_per_chunk=rows_per_chunk, x_build=x_ext)


# ---- the set-up list (numpy, at most one compilation) ----
#
# The list of capacity C is a prefix of the list of any larger capacity: the
# candidates of a row are compacted in their fixed order, the slot of an
# entry depends on that entry only, and the columns past a row's count hold
# (self, False, -1).  So the set-up finds the capacity from the exact count
# and slices (or pads) one list, instead of a probe and a rebuild (two
# compilations of `_rows`).  Everything but the distance test is integer
# work, done in numpy; in 1-D the distance |x_j - x_i| = sqrt(dx·dx) is
# exact too, so the 1-D list is all numpy.  In 2-D/3-D XLA may fuse the
# distance (a contracted multiply-add), so the list comes from the jitted
# `_rows` itself; numpy only estimates its capacity (a wrong estimate costs
# a slice, a pad or, if too small, a second call).

_SETUP_ROWS_NUMPY = 1 << 16  # 2-D/3-D: estimate the capacity in numpy up to this many rows, else probe in jit


def _int_dtype():
    """JAX's default integer (int64 with float64 enabled, else int32): the
    dtype of ``arange``, ``argsort``, ``sum`` of booleans and ``argmax``."""
    return jax.dtypes.canonicalize_dtype(np.int64)


def _hash_np(cells, table_size):
    """:func:`_hash` in numpy (the same uint32 arithmetic, modulo 2^32)."""
    d = cells.shape[-1]
    h = np.zeros(cells.shape[:-1], np.uint32)
    for a in range(d):
        h = (h + cells[..., a].astype(np.uint32)) * np.uint32(_PRIMES[a])
    h = h ^ (h >> np.uint32(16))
    h = h * np.uint32(0x85EBCA6B)
    h = h ^ (h >> np.uint32(13))
    h = h * np.uint32(0xC2B2AE35)
    h = h ^ (h >> np.uint32(16))
    return (h % np.uint32(table_size)).astype(np.int32)


def _buckets_np(x_ext, r_search, table_size):
    """:func:`_buckets` run op by op, in numpy.  XLA computes the op-by-op
    ``x / r`` (``r`` a scalar, broadcast) as ``x * (1 / r)`` (its algebraic
    simplifier's rewrite of a division by a broadcast), so this does too: a
    true division puts some particles one cell over (measured: 2-D Panov);
    ``jnp.argsort`` is a stable sort."""
    recip = np.asarray(1, x_ext.dtype) / np.asarray(r_search, x_ext.dtype)
    cells = np.floor(x_ext * recip).astype(np.int32)
    h = _hash_np(cells, table_size)
    order = np.argsort(h, kind="stable").astype(_int_dtype())
    return cells, order, h[order]


def _candidates_np(x_ext, rows, cells, order, hs, r_search, cell_capacity, table_size):
    """The candidates of ``rows`` in :func:`_rows`' order and which of them are
    partners: ``(cand [n, M], ok [n, M], bucket_over)``.  ``ok`` is exact
    for ``d = 1``; in 2-D/3-D the distance may round differently from XLA's."""
    ne, d = x_ext.shape
    nr = len(rows)
    offsets = np.array(list(itertools.product((-1, 0, 1), repeat=d)), np.int32)
    hn = _hash_np(cells[rows][:, None, :] + offsets[None], table_size)  # [n, M]
    m = offsets.shape[0]
    earlier = np.tril(np.ones((m, m), bool), -1)
    dup = np.any((hn[:, :, None] == hn[:, None, :]) & earlier[None], axis=-1)
    start = np.searchsorted(hs, hn, side="left")
    pos = start[..., None] + np.arange(cell_capacity)
    posc = np.clip(pos, 0, ne - 1)
    in_bucket = (pos < ne) & (hs[posc] == hn[..., None]) & ~dup[..., None]
    after = np.clip(start + cell_capacity, 0, ne - 1)
    bucket_over = bool(np.any((start + cell_capacity < ne) & (hs[after] == hn) & ~dup))
    cand = order[posc].reshape(nr, -1)
    dx = x_ext[cand] - x_ext[rows][:, None, :]
    r = np.sqrt(dx[..., 0] * dx[..., 0]) if d == 1 else np.linalg.norm(dx, axis=-1)
    ok = in_bucket.reshape(nr, -1) & (cand != rows[:, None]) & (r < r_search)
    return cand, ok, bucket_over


def _compact_np(rows, cand, ok, nbr, mask, capacity):
    """:func:`_rows`' lists ``(idx, valid, slot)`` of capacity ``capacity``
    from the candidates (integer work: identical)."""
    nr = len(rows)
    pos = np.cumsum(ok, axis=1) - 1
    keep = ok & (pos < capacity)
    ri, ci = np.nonzero(keep)
    idx = np.broadcast_to(rows[:, None], (nr, capacity)).copy()
    valid = np.zeros((nr, capacity), bool)
    idx[ri, pos[ri, ci]] = cand[ri, ci]
    valid[ri, pos[ri, ci]] = True
    eq = (idx[:, :, None] == nbr[:, None, :].astype(idx.dtype)) & mask[:, None, :]
    slot = np.where(np.any(eq, -1), np.argmax(eq, -1), -1).astype(idx.dtype)
    return idx, valid, np.where(valid, slot, -1)


def _resize(idx, valid, slot, capacity):
    """The set-up list (rows ``0..n-1``) at another capacity (the prefix
    property): slice, or pad with ``(self, False, -1)``.  Exact only when no
    row has more partners than the list's own capacity."""
    nr, c = idx.shape
    if capacity <= c:
        return idx[:, :capacity], valid[:, :capacity], slot[:, :capacity]
    pad = capacity - c
    own = np.broadcast_to(np.arange(nr, dtype=idx.dtype)[:, None], (nr, pad))
    return (np.concatenate([idx, own], 1), np.concatenate([valid, np.zeros((nr, pad), bool)], 1),
            np.concatenate([slot, np.full((nr, pad), -1, slot.dtype)], 1))


def _jit_rows(x_ext, cells, order, hs, nbr, mask, r_search, n_real, capacity, cell_capacity, table_size,
              rows_per_chunk):
    """The jitted :func:`_rows` over all real rows in chunks of one shape (the
    last one padded with copies of the last row): one compilation.  Returns
    numpy ``(idx, valid, slot, count, bucket_over)``."""
    rows_fn = jax.jit(_rows, static_argnums=(8, 9, 10))
    step = min(rows_per_chunk, n_real)
    xj, cj, oj, hj, rj = (jax.device_put(a) for a in (x_ext, cells, order, hs, r_search))
    parts = []
    for a in range(0, n_real, step):
        b = min(n_real, a + step)
        sel = np.minimum(np.arange(a, a + step), n_real - 1)
        rows = jax.device_put(sel.astype(_int_dtype()))
        out = rows_fn(xj, rows, cj, oj, hj, jax.device_put(nbr[sel]), jax.device_put(mask[sel]), rj, capacity,
                      cell_capacity, table_size)
        parts.append([np.asarray(v)[: b - a] for v in out[:4]] + [bool(out[4])])
    return (*(np.concatenate([p[k] for p in parts]) for k in range(4)), any(p[4] for p in parts))


# A distance this close to r_search (relative) may round either way in XLA
# (float32: a few ulps, ~3e-7): the pair search leaves such lists to `_rows`.
_PAIRS_MARGIN = 1e-5


def _bond_slots(nbr, mask, i, j, ne):
    """The bond slot joining each pair ``(i, j)`` (``-1`` if none): the first
    ``k`` with ``nbr[i, k] == j`` and ``mask[i, k]``, as ``_rows``' argmax."""
    K = nbr.shape[1]
    counts = mask.sum(axis=1)
    if K and np.array_equal(mask, np.arange(K)[None, :] < counts[:, None]) and np.all(
            (nbr[:, 1:] > nbr[:, :-1]) | ~mask[:, 1:]):
        # build_bonds' rows: the bonds first, by partner: a binary search in row i (first slot >= j)
        c = counts[i]
        lo, hi = np.zeros(len(i), np.int64), c.astype(np.int64)
        for _ in range(int(np.ceil(np.log2(K + 1)))):
            mid = (lo + hi) // 2
            go = (mid < hi) & (nbr[i, np.minimum(mid, K - 1)] < j)
            lo, hi = np.where(go, mid + 1, lo), np.where(go, hi, mid)
        found = (lo < c) & (nbr[i, np.minimum(lo, K - 1)] == j)
        return np.where(found, lo, -1)
    flat = np.flatnonzero(mask)  # row-major: by row, then slot
    bkeys = (flat // K) * ne + nbr.reshape(-1)[flat].astype(np.int64)
    if len(bkeys) > 1 and not np.all(bkeys[1:] > bkeys[:-1]):  # rows not sorted by partner (build_bonds sorts)
        perm = np.argsort(bkeys, kind="stable")  # equal keys keep the lower slot first
        bkeys, flat = bkeys[perm], flat[perm]
    q = i.astype(np.int64) * ne + j
    p = np.searchsorted(bkeys, q)
    pc = np.minimum(p, max(len(bkeys) - 1, 0))
    found = (p < len(bkeys)) & (bkeys[pc] == q) if len(bkeys) else np.zeros(len(q), bool)
    return np.where(found, flat[pc] % max(K, 1), -1)


def _pairs_list(x_ext, n_real, nbr, mask, r_search, cells, order, hs, cell_capacity, table_size):
    """The jitted :func:`_rows`' list of rows ``0..n_real-1`` at full width
    from one k-d tree pair query (2-D/3-D set-up; O(pairs), no ``[N, 3^d ×
    cell_capacity]`` candidates): ``(i, j, slot, count)`` of the entries in
    list order, or ``None`` where it could differ from ``_rows``' — a bucket
    over ``cell_capacity`` (truncation, overflow) or a distance within
    :data:`_PAIRS_MARGIN` of ``r_search`` (rounding); the caller then runs
    ``_rows``.  Every other step is integer work: a row's candidates are the
    buckets of its 3^d neighbour cells in offset order (a hash met again is
    scanned once, at its first offset), each in hash-sorted order."""
    from scipy.spatial import cKDTree

    from .bonds import pair_distance

    ne, d = x_ext.shape
    m_off = 3 ** d
    if n_real == 0 or ne * m_off * max(n_real, 1) >= 2 ** 62:
        return None
    if np.bincount(hs, minlength=table_size).max(initial=0) > cell_capacity:
        return None
    x = np.asarray(x_ext, np.float64)
    r = float(r_search)
    pairs = cKDTree(x).query_pairs(r * (1.0 + 10 * _PAIRS_MARGIN), output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    del pairs
    dist = pair_distance(x, x, b, a)
    if np.any(np.abs(dist - r) <= _PAIRS_MARGIN * r):
        return None
    keep = dist < r
    a, b = a[keep], b[keep]
    # directed entries (row i real, partner j extended)
    ra, rb = a < n_real, b < n_real
    i = np.concatenate([a[ra], b[rb]])
    j = np.concatenate([b[ra], a[rb]])
    del a, b, ra, rb, dist, keep
    m0 = np.zeros(len(i), np.int64)  # the offset of j's cell from i's, as its index in `offsets`
    for k in range(d):
        off = cells[j, k].astype(np.int64) - cells[i, k]
        if off.size and (off.min() < -1 or off.max() > 1):
            return None
        m0 += (off + 1) * 3 ** (d - 1 - k)
    del off
    # the first offset of each row's neighbour cells with the same hash
    offsets = np.array(list(itertools.product((-1, 0, 1), repeat=d)), np.int32)
    first = np.broadcast_to(np.arange(m_off, dtype=np.int8), (n_real, m_off))
    step, dup_rows, dup_first = 1 << 16, [], []
    for s in range(0, n_real, step):
        hn = _hash_np(cells[s:min(s + step, n_real)][:, None, :] + offsets[None], table_size)
        hs_ = np.sort(hn, axis=1)
        dup = np.flatnonzero(np.any(hs_[:, 1:] == hs_[:, :-1], axis=1))  # rows whose cells share a hash (rare)
        dup_rows.append(s + dup)
        dup_first.append(np.argmax(hn[dup][:, :, None] == hn[dup][:, None, :], axis=2).astype(np.int8))
    dup_rows = np.concatenate(dup_rows)
    if len(dup_rows):
        first = first.copy()
        first[dup_rows] = np.concatenate(dup_first)
    inv = np.empty(ne, np.int64)
    inv[order] = np.arange(ne)
    key = i * (m_off * ne) + first[i, m0].astype(np.int64) * ne + inv[j]
    del first, m0, i, j
    key.sort()
    i = key // (m_off * ne)
    j = order[key % ne].astype(np.int64)
    del key
    count = np.bincount(i, minlength=n_real)
    return i, j, _bond_slots(nbr, mask, i, j, ne), count


def _pairs_to_list(i, j, slot, count, n_real, capacity, idt):
    """``(idx, valid, slot)`` of capacity ``capacity`` from :func:`_pairs_list`'s entries."""
    rowptr = np.concatenate([[0], np.cumsum(count)])
    col = np.arange(len(i)) - rowptr[i]
    keep = col < capacity
    i, c = i[keep], col[keep]
    idx = np.broadcast_to(np.arange(n_real, dtype=idt)[:, None], (n_real, capacity)).copy()
    valid = np.zeros((n_real, capacity), bool)
    sl = np.full((n_real, capacity), -1, idt)
    idx[i, c] = j[keep]
    valid[i, c] = True
    sl[i, c] = slot[keep]
    return idx, valid, sl


def build_contact_list_setup(x_ext, n_real, nbr, mask, r_search, *, capacity, cell_capacity, table_size,
                             rows_per_chunk=1 << 14, x_build=None):
    """The contact list of the real particles ``0..n_real-1`` at set-up,
    identical to :func:`build_contact_list` with the cells found op by op
    (numpy arrays in; ``x_build``, default ``x_ext``, is stored as the build
    positions).  ``capacity``: an int, or a function ``max_count ->
    capacity`` (the list is then allocated from the exact occupancy)."""
    x_ext, nbr, mask = np.asarray(x_ext), np.asarray(nbr), np.asarray(mask)
    r_search = np.asarray(r_search)
    d = x_ext.shape[1]
    cells, order, hs = _buckets_np(x_ext, r_search, table_size)
    rows_all = np.arange(n_real, dtype=_int_dtype())
    fixed = capacity if not callable(capacity) else None
    pairs = _pairs_list(x_ext, n_real, nbr, mask, r_search, cells, order, hs, cell_capacity, table_size) \
        if d > 1 else None
    if pairs is None and (d == 1 or n_real <= _SETUP_ROWS_NUMPY):
        parts = []
        for a in range(0, n_real, rows_per_chunk):
            rows = rows_all[a:a + rows_per_chunk]
            parts.append(_candidates_np(x_ext, rows, cells, order, hs, r_search, cell_capacity, table_size))
        counts = [p[1].sum(axis=1) for p in parts]
        est = int(max((int(c.max()) for c in counts if c.size), default=0))
    if pairs is not None:  # 2-D/3-D, no bucket overflow, no distance near r_search: one pair query
        count = pairs[3].astype(_int_dtype())
        cap = fixed if fixed is not None else int(capacity(int(count.max())))
        idx, valid, slot = _pairs_to_list(*pairs, n_real, cap, _int_dtype())
        bucket_over = False
    elif d == 1:
        cap = fixed if fixed is not None else int(capacity(est))
        lists = [_compact_np(rows_all[a:a + rows_per_chunk], p[0], p[1], nbr[a:a + rows_per_chunk],
                             mask[a:a + rows_per_chunk], cap) for a, p in zip(range(0, n_real, rows_per_chunk), parts)]
        idx, valid, slot = (np.concatenate([li[k] for li in lists]) if lists else
                            np.zeros((0, cap), (_int_dtype(), bool, _int_dtype())[k]) for k in range(3))
        count = np.concatenate(counts).astype(_int_dtype()) if counts else np.zeros(0, _int_dtype())
        bucket_over = any(p[2] for p in parts)
    else:
        if fixed is not None:
            guess = fixed
        elif n_real <= _SETUP_ROWS_NUMPY:
            guess = int(capacity(est))
        else:  # too many rows for the numpy estimate: a probe of capacity 1 gives the count
            guess = int(capacity(int(_jit_rows(x_ext, cells, order, hs, nbr, mask, r_search, n_real, 1,
                                               cell_capacity, table_size, rows_per_chunk)[3].max())))
        idx, valid, slot, count, bucket_over = _jit_rows(x_ext, cells, order, hs, nbr, mask, r_search, n_real,
                                                         guess, cell_capacity, table_size, rows_per_chunk)
        mc = int(count.max()) if count.size else 0
        cap = fixed if fixed is not None else int(capacity(mc))
        if cap != guess:
            if mc <= guess:  # the prefix property: no entry was dropped
                idx, valid, slot = _resize(idx, valid, slot, cap)
            else:  # the estimate was short: the list at the right capacity
                idx, valid, slot, count, bucket_over = _jit_rows(x_ext, cells, order, hs, nbr, mask, r_search,
                                                                 n_real, cap, cell_capacity, table_size,
                                                                 rows_per_chunk)
    max_count = count.max() if count.size else np.zeros((), count.dtype)
    idt = _int_dtype()
    put = jax.device_put  # (jnp.asarray of a numpy array compiles a copy per shape)
    return ContactList(idx=put(idx.astype(LIST_INT)), valid=put(valid), slot=put(slot.astype(LIST_INT)),
                       x_build=put(x_ext) if x_build is None else x_build,
                       overflow=put(np.asarray(bool(max_count > cap) | bool(bucket_over))),
                       max_count=put(np.asarray(max_count, idt)), n_builds=put(np.asarray(1, np.int32)))


# the vmap axis of an ensemble (jaxsph.ensemble): inside it, one member's
# rebuild rebuilds every member's list, so the rebuild stays a lax.cond (a
# batched predicate would turn it into a select: a rebuild at every step)
ENSEMBLE_AXIS = "jaxsph_ensemble"


def needs_rebuild(x_ext, clist: ContactList, skin):
    """True when some particle moved more than ``skin/2`` since the build
    (in an ensemble: in some member)."""
    disp = jnp.max(jnp.sum((x_ext - clist.x_build) ** 2, axis=-1))
    need = disp > (0.5 * skin) ** 2
    try:
        return jax.lax.psum(need.astype(jnp.int32), ENSEMBLE_AXIS) > 0
    except NameError:  # not inside an ensemble's vmap
        return need


def brute_force_pairs(x_ext, n_real, r_search):
    """All ``(i, j)`` with ``|x_i - x_j| < r_search`` (numpy, for tests)."""
    x = np.asarray(x_ext)
    out = set()
    for i in range(n_real):
        r = np.linalg.norm(x - x[i], axis=1)
        for j in np.nonzero(r < r_search)[0]:
            if j != i:
                out.add((i, int(j)))
    return out
