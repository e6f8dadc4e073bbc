"""The set-up contact list (numpy, capacity from the exact occupancy) is the
list that :func:`build_contact_list` builds at that capacity."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder
from jaxsph.sph import bonds, ghosts, neighbours


def _reference(xe, n, nbr, mask, r, capacity, cell_capacity, table_size):
    """The list as the set-up built it before: cells op by op, then the jitted rows."""
    import jax

    xe, r = jnp.asarray(xe), jnp.asarray(r)
    cells, order, hs = neighbours._buckets(xe, r, table_size)
    out = jax.jit(neighbours._rows, static_argnums=(8, 9, 10))(
        xe, jnp.arange(n), cells, order, hs, jnp.asarray(nbr), jnp.asarray(mask), r, capacity, cell_capacity,
        table_size)
    return neighbours._finish(xe, *out, capacity, None)


def _same(a, b):
    return all(np.asarray(getattr(a, k)).tobytes() == np.asarray(getattr(b, k)).tobytes()
               and np.asarray(getattr(a, k)).dtype == np.asarray(getattr(b, k)).dtype
               for k in ("idx", "valid", "slot", "x_build", "overflow", "max_count", "n_builds"))


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_setup_list_is_the_built_list(dim, monkeypatch):
    dx = 0.1
    X = builder.lattice_block([0.0] * dim, [1.6, 0.8, 0.6][:dim], dx, dim)
    X = X + np.random.default_rng(dim).uniform(-0.1, 0.1, X.shape) * dx
    n, h = len(X), np.full(len(X), 1.3 * dx)
    planes = tuple(ghosts.SymmetryPlane(a, 0.0) for a in range(1, dim))
    gh = ghosts.make_ghosts(X, planes, band=2.6 * dx * 1.0001) if planes else ghosts.no_ghosts(dim)
    t = bonds.build_bonds(X, h, np.zeros(n, int), 2.0, gh)
    xe = np.concatenate([X, X[gh.src] * gh.sign + gh.offset]) if gh.n else X
    xe = xe + np.random.default_rng(10 + dim).normal(0.0, 0.05 * dx, xe.shape)
    nbr, mask, r = t.nbr.astype(np.int32), t.mask, np.float64(1.5 * dx)
    kw = dict(cell_capacity=2 * 2 ** dim + 8, table_size=1 << 12)
    policy = lambda mc: mc + max(8, mc // 2)  # noqa: E731
    refs = {}
    for numpy_rows in ((10 ** 9, 0) if dim > 1 else (10 ** 9,)):  # the capacity estimated in numpy, or probed
        monkeypatch.setattr(neighbours, "_SETUP_ROWS_NUMPY", numpy_rows)
        got = neighbours.build_contact_list_setup(xe, n, nbr, mask, r, capacity=policy, rows_per_chunk=50, **kw)
        cap = got.idx.shape[1]
        assert cap == policy(int(got.max_count))
        for c in (cap, 1):  # the set-up's capacity, and one too small (overflow recorded)
            if c not in refs:
                refs[c] = _reference(xe, n, nbr, mask, r, c, **kw)
            if c != cap:
                got = neighbours.build_contact_list_setup(xe, n, nbr, mask, r, capacity=c, rows_per_chunk=50, **kw)
            assert _same(got, refs[c])
    assert bool(refs[1].overflow) and not bool(refs[cap].overflow)


@pytest.mark.parametrize("case", ["collisions", "bucket_over", "borderline", "float32"])
def test_pair_query_list_or_its_fallback(case, monkeypatch):
    """The set-up list from one pair query (2-D/3-D) is `_rows`' list: hash
    collisions among a row's neighbour cells (a bucket scanned once, at its
    first offset) included; a bucket over ``cell_capacity`` or a distance at
    ``r_search`` (rounding) falls back to the jitted rows, the same list."""
    dim, dx = 3, 0.1
    X = builder.lattice_block([0.0] * dim, [0.8, 0.6, 0.5], dx, dim)
    if case != "borderline":
        X = X + np.random.default_rng(7).uniform(-0.15, 0.15, X.shape) * dx
    n, h = len(X), np.full(len(X), 1.3 * dx)
    planes = (ghosts.SymmetryPlane(0, 0.0), ghosts.SymmetryPlane(2, 0.0))
    gh = ghosts.make_ghosts(X, planes, band=2.6 * dx * 1.0001)
    t = bonds.build_bonds(X, h, np.zeros(n, int), 2.0, gh)
    xe = np.concatenate([X, X[gh.src] * gh.sign + gh.offset])
    nbr, mask = t.nbr.astype(np.int32), t.mask
    r = np.float64(dx) if case == "borderline" else np.float64(1.5 * dx)  # lattice distances dx = r exactly
    if case == "float32":
        xe, r = xe.astype(np.float32), np.float32(r)
    kw = {"collisions": dict(cell_capacity=200, table_size=8), "bucket_over": dict(cell_capacity=3, table_size=1 << 12),
          }.get(case, dict(cell_capacity=2 * 2 ** dim + 8, table_size=1 << 12))
    seen = []
    real = neighbours._pairs_list
    monkeypatch.setattr(neighbours, "_pairs_list", lambda *a: seen.append(real(*a)) or seen[-1])
    policy = lambda mc: mc + max(8, mc // 2)  # noqa: E731
    got = neighbours.build_contact_list_setup(xe, n, nbr, mask, r, capacity=policy, rows_per_chunk=64, **kw)
    assert (seen[0] is None) == (case in ("bucket_over", "borderline"))
    cap = got.idx.shape[1]
    assert _same(got, _reference(xe, n, nbr, mask, r, cap, **kw))
    assert bool(got.overflow) == (case == "bucket_over")
    if case != "bucket_over":  # a fixed capacity below the occupancy: the same truncated list, overflow recorded
        small = neighbours.build_contact_list_setup(xe, n, nbr, mask, r, capacity=3, rows_per_chunk=64, **kw)
        assert _same(small, _reference(xe, n, nbr, mask, r, 3, **kw)) and bool(small.overflow)
