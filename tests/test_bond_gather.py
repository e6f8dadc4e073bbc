"""The bond gathers' custom VJPs (jaxsph.sph.bond_gather) equal JAX's autodiff
VJPs of the plain gathers to round-off, with and without symmetry ghosts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder, materials
from jaxsph.sph import bond_gather as bg
from jaxsph.sph.ghosts import SymmetryPlane

CASES = [(1, False), (2, False), (3, False), (2, True), (3, True)]


def _geom(dim, planes):
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"], jnp.float64)
    dx = 0.01
    X = builder.lattice_block([0.0] * dim, [0.06 if dim < 3 else 0.04] * dim, dx, dim)
    # planes through the block's lower faces: particles bond to their own and their neighbours' mirrors
    sp = [SymmetryPlane(a, 0.0) for a in range(dim)] if planes else []
    body = builder.Body("b", X, dx, 0, (0.0,) * dim)
    return builder.assemble([body], (cu,), dim=dim, symmetry_planes=sp, dtype=jnp.float64).geom


def _shape(kind, n, d):
    return {"scalar": (n,), "vector": (n, d), "position": (n, d), "tensor": (n, d, d)}[kind]


@pytest.mark.parametrize("dim,planes", CASES)
def test_padding_points_at_the_row_and_partners_are_an_involution(dim, planes):
    """The conventions the VJPs rely on."""
    g = _geom(dim, planes)
    nbr, mask = np.asarray(g.nbr), np.asarray(g.mask)
    pr, ps = np.asarray(g.partner_row), np.asarray(g.partner_slot)
    n = nbr.shape[0]
    assert (g.ghost_src.shape[0] > 0) == planes
    rows = np.broadcast_to(np.arange(n)[:, None], nbr.shape)
    assert np.all(nbr[~mask] == rows[~mask])
    assert np.all(mask[pr[mask], ps[mask]])
    r2, s2 = pr[pr[mask], ps[mask]], ps[pr[mask], ps[mask]]
    assert np.all(r2 == rows[mask]) and np.all(s2 == np.nonzero(mask)[1])
    sign = np.asarray(g.nbr_sign)
    assert np.all(sign[pr[mask], ps[mask]] == sign[mask])


@pytest.mark.parametrize("dim,planes", CASES)
@pytest.mark.parametrize("kind", ["scalar", "vector", "position", "tensor"])
def test_bond_gather_vjp_equals_autodiff(dim, planes, kind):
    g = _geom(dim, planes)
    n, K = g.nbr.shape
    rng = np.random.default_rng(dim * 10 + planes)
    a = jnp.asarray(rng.normal(size=_shape(kind, n, dim)))
    ct = jnp.asarray(rng.normal(size=(n, K) + a.shape[1:]))  # padding slots too

    def plain(a):
        return bg._EXTEND[kind](a, g)[g.nbr]

    y_ref, vjp_ref = jax.vjp(plain, a)
    y, vjp = jax.vjp(lambda a: bg.bond_gather(a, g, kind), a)
    np.testing.assert_array_equal(np.asarray(y), np.asarray(y_ref))
    (ga_ref,), (ga,) = vjp_ref(ct), vjp(ct)
    np.testing.assert_allclose(np.asarray(ga), np.asarray(ga_ref), rtol=1e-13, atol=1e-13)
    # and under jit, inside grad of a scalar
    f = lambda fn: jax.jit(jax.grad(lambda a: jnp.sum(jnp.sin(fn(a)) * ct)))(a)  # noqa: E731
    np.testing.assert_allclose(np.asarray(f(lambda a: bg.bond_gather(a, g, kind))), np.asarray(f(plain)),
                               rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("dim,planes", CASES)
@pytest.mark.parametrize("with_sign", [False, True])
@pytest.mark.parametrize("trail", [(), (1,), (3,)])
def test_masked_partner_vjp_equals_autodiff(dim, planes, with_sign, trail):
    g = _geom(dim, planes)
    n, K = g.nbr.shape
    if with_sign and trail != (dim,):
        trail = (dim,)
    sign = g.nbr_sign if with_sign else None
    rng = np.random.default_rng(7)
    a = jnp.asarray(rng.normal(size=(n, K) + trail))
    ct = jnp.asarray(rng.normal(size=a.shape))
    flat = bg.partner_index(g)

    def plain(a):
        b = a.reshape((n * K,) + trail)[flat]
        if sign is not None:
            b = b * sign
        return jnp.where(g.mask.reshape(g.mask.shape + (1,) * len(trail)), b, 0.0)

    y_ref, vjp_ref = jax.vjp(plain, a)
    y, vjp = jax.vjp(lambda a: bg.masked_partner_values(a, g, sign), a)
    np.testing.assert_array_equal(np.asarray(y), np.asarray(y_ref))
    np.testing.assert_allclose(np.asarray(vjp(ct)[0]), np.asarray(vjp_ref(ct)[0]), rtol=1e-13, atol=1e-13)
