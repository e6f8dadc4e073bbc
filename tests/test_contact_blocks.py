"""The in-step contact-list rebuild in row blocks (issue #14, memory): a list
built block by block under ``lax.map`` is the list built in one piece, array
for array, and both are the brute-force pair set; overflow (list and bucket)
is still flagged when it happens in any block, the padded last one included."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.sph import neighbours


def _build(x, n, nbr, mask, r, capacity, cell_capacity, block):
    old = neighbours.ROW_BLOCK
    neighbours.ROW_BLOCK = block
    try:  # jit, as in the step (a fresh trace per block size)
        f = jax.jit(lambda xx: neighbours.build_contact_list(xx, n, nbr, mask, r, capacity=capacity,
                                                             cell_capacity=cell_capacity, table_size=1024))
        return f(jnp.asarray(x))
    finally:
        neighbours.ROW_BLOCK = old


@pytest.mark.parametrize("dim,block", [(2, 97), (3, 200)])
def test_blocked_rebuild_is_the_one_piece_list(dim, block):
    rng = np.random.default_rng(20 + dim)
    n = 500
    x = rng.random((n, dim)) * (n ** (1 / dim)) * 0.1
    # a few real bonds so that the slot column is exercised
    nbr = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    mask = np.stack([np.zeros(n, bool), np.ones(n, bool)], axis=1)
    r = 0.15
    one = _build(x, n, jnp.asarray(nbr), jnp.asarray(mask), r, 64, 32, 10**9)
    blk = _build(x, n, jnp.asarray(nbr), jnp.asarray(mask), r, 64, 32, block)
    nb = -(-n // block)
    assert n % -(-n // nb) != 0  # equal blocks (6 x 84 and 3 x 167 rows): the last one is padded
    for k in ("idx", "valid", "slot", "overflow", "max_count", "n_builds", "x_build"):
        a, b = np.asarray(getattr(one, k)), np.asarray(getattr(blk, k))
        assert a.dtype == b.dtype and np.array_equal(a, b), k
    got = {(i, int(j)) for i in range(n) for j, v in zip(np.asarray(blk.idx[i]), np.asarray(blk.valid[i])) if v}
    assert got == neighbours.brute_force_pairs(x, n, r)
    assert not bool(blk.overflow)
    # overflow of the list and of a hash bucket are flagged from the blocks
    assert bool(_build(x, n, jnp.asarray(nbr), jnp.asarray(mask), r, 2, 32, block).overflow)
    assert bool(_build(x, n, jnp.asarray(nbr), jnp.asarray(mask), r, 64, 1, block).overflow)
