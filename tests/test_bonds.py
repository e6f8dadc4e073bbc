"""Reference bond lists, symmetry ghosts and the current-configuration search."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder
from jaxsph.sph import bonds, ghosts, neighbours


def _two_bodies(dim, rng):
    dx = 0.1
    A = builder.lattice_block([0.0] * dim, [0.8] + [0.5] * (dim - 1), dx, dim)
    B = builder.lattice_block([0.85] + [0.0] * (dim - 1), [1.4] + [0.5] * (dim - 1), dx, dim)
    X = np.concatenate([A, B]) + rng.normal(0, 0.01, (len(A) + len(B), dim))
    body = np.r_[np.zeros(len(A), int), np.ones(len(B), int)]
    h = 1.3 * dx * (1 + 0.1 * rng.random(len(X)))
    return X, h, body


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_bonds_equal_brute_force(dim):
    rng = np.random.default_rng(dim)
    X, h, body = _two_bodies(dim, rng)
    t = bonds.build_bonds(X, h, body, kappa=2.0)
    got = {(i, int(j)) for i in range(len(X)) for j, m in zip(t.nbr[i], t.mask[i]) if m}
    assert got == bonds.brute_force_bonds(X, h, body, 2.0)
    # partner copy: row partner_row, slot partner_slot points back at i
    for i in range(len(X)):
        for k in np.nonzero(t.mask[i])[0]:
            assert t.nbr[t.partner_row[i, k], t.partner_slot[i, k]] == i


def _random_with_ghosts(dim, seed, planes):
    rng = np.random.default_rng(seed)
    dx = 0.1
    X = builder.lattice_block([0.0] * dim, [0.6] * dim, dx, dim)
    X = np.abs(X + rng.normal(0, 0.02, X.shape))
    h = 1.3 * dx * (1 + 0.2 * rng.random(len(X)))
    body = (X[:, 0] > 0.3).astype(int)  # two bodies: no bonds across x = 0.3
    g = ghosts.make_ghosts(X, tuple(ghosts.SymmetryPlane(a, 0.0) for a in planes), band=2.0 * h.max() * 1.0001)
    return X, h, body, g


@pytest.mark.parametrize("dim,planes", [(1, ()), (1, (0,)), (2, (1,)), (2, (0, 1)), (3, (2,)), (3, (0, 1, 2))])
def test_bonds_equal_brute_force_with_ghosts(dim, planes):
    """Random sets (two bodies, scattered h) with and without mirror ghosts:
    the bond set is the all-pairs one over the extended particles, and each
    row lists its partners in ascending extended index."""
    X, h, body, g = _random_with_ghosts(dim, 7 * dim + len(planes), planes)
    t = bonds.build_bonds(X, h, body, 2.0, g)
    got = {(i, int(j)) for i in range(len(X)) for j, m in zip(t.nbr[i], t.mask[i]) if m}
    assert got == bonds.brute_force_bonds(X, h, body, 2.0, g)
    for i in range(len(X)):
        row = t.nbr[i][t.mask[i]]
        assert np.all(np.diff(row) > 0) and np.all(t.mask[i][: len(row)])
        assert np.all(t.nbr[i][~t.mask[i]] == i)  # padding points at i


@pytest.mark.parametrize("dim,planes", [(2, (0, 1)), (3, (0, 1, 2)), (3, ())])
def test_partner_copy_invariant(dim, planes):
    """Bond ``(i, e = (s, R))`` has its partner copy in row ``s`` at
    ``(i, R⁻¹)``: the copy points at a copy of ``i``, its vector is
    ``-R dX``, and the partner of the partner is the bond itself."""
    X, h, body, g = _random_with_ghosts(dim, 3 + dim, planes)
    t = bonds.build_bonds(X, h, body, 2.0, g)
    n = len(X)
    src_e = np.concatenate([np.arange(n), g.src])
    sign_e = np.concatenate([np.ones((n, dim)), g.sign])
    i, k = np.nonzero(t.mask)
    e = t.nbr[i, k]
    r, s = t.partner_row[i, k], t.partner_slot[i, k]
    assert np.all(r == src_e[e]) and np.all(t.mask[r, s])
    assert np.all(src_e[t.nbr[r, s]] == i)
    np.testing.assert_allclose(t.dX[r, s], -sign_e[e] * t.dX[i, k], atol=1e-12)
    assert np.all(t.partner_row[r, s] == i) and np.all(t.partner_slot[r, s] == k)


def test_ghost_partners_are_mirror_bonds():
    dx = 0.1
    X = builder.lattice_block([0, 0], [0.6, 0.6], dx, 2)
    planes = (ghosts.SymmetryPlane(1, 0.0), ghosts.SymmetryPlane(1, 0.6))
    g = ghosts.make_ghosts(X, planes, band=2 * 1.3 * dx)
    t = bonds.build_bonds(X, np.full(len(X), 1.3 * dx), np.zeros(len(X), int), 2.0, g)
    assert g.n > 0
    # a ghost's reference position is the reflection of its source
    np.testing.assert_allclose(g.X, g.sign * X[g.src] + g.offset)
    # the partner copy of bond (i, e) has the same length and mirrored direction
    for i in range(len(X)):
        for k in np.nonzero(t.mask[i])[0]:
            r, s = t.partner_row[i, k], t.partner_slot[i, k]
            assert t.mask[r, s]
            np.testing.assert_allclose(np.linalg.norm(t.dX[r, s]), np.linalg.norm(t.dX[i, k]), rtol=1e-12)
    # with mirror ghosts the planes y = 0, 0.6 are not surfaces: every particle of
    # an x-column has the same bond count (only the x faces are free)
    counts = t.mask.sum(1).reshape(6, 6)  # [ix, iy]
    assert np.all(counts == counts[:, :1])


def test_no_bonds_is_a_clear_error():
    X = builder.lattice_block([0.0], [1.0], 0.1, 1)
    with pytest.raises(ValueError, match="has no bonds"):
        bonds.build_bonds(X, np.full(len(X), 0.04), np.zeros(len(X), int), 2.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_contact_list_equals_brute_force(dim):
    rng = np.random.default_rng(10 + dim)
    n = 300 if dim == 2 else 400
    x = rng.random((n, dim)) * (n ** (1 / dim)) * 0.1
    nbr = np.tile(np.arange(n)[:, None], (1, 1))
    mask = np.zeros((n, 1), bool)
    r = 0.15
    cl = neighbours.build_contact_list(jnp.asarray(x), n, jnp.asarray(nbr), jnp.asarray(mask), r,
                                       capacity=64, cell_capacity=32, table_size=1024)
    assert not bool(cl.overflow)
    got = {(i, int(j)) for i in range(n) for j, v in zip(np.asarray(cl.idx[i]), np.asarray(cl.valid[i])) if v}
    assert got == neighbours.brute_force_pairs(x, n, r)
    small = neighbours.build_contact_list(jnp.asarray(x), n, jnp.asarray(nbr), jnp.asarray(mask), r,
                                          capacity=2, cell_capacity=32, table_size=1024)
    assert bool(small.overflow)  # never silently drops pairs


def test_driver_regrows_overflowing_contact_list_and_reruns():
    """Start the Panov run with a contact list far too small: the driver sees
    the overflow flag after the chunk, re-allocates, re-runs the chunk, and
    the trace equals the run that never overflowed (no pair dropped)."""
    import dataclasses

    from jaxsph import api
    from jaxsph.time.driver import run
    from jaxsph.time.step import initial_contact_list

    cfg = api.config_for("panov", dim=1, run__t_end=1.5)
    ref = run(api.build(cfg), 1.5, 0.01)
    sim = api.build(cfg)
    static = dataclasses.replace(sim.static, contact_capacity=1)
    carry = dataclasses.replace(sim.carry, clist=initial_contact_list(sim.state, sim.geom, static))
    small = dataclasses.replace(sim, static=static, carry=carry)
    res = run(small, 1.5, 0.01)
    assert res.n_rebuild_reallocs >= 1
    assert res.sim.static.contact_capacity > 1
    np.testing.assert_allclose(res.gauges["target_mid"], ref.gauges["target_mid"], rtol=0, atol=1e-12)
