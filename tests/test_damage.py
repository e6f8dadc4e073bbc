"""Bond-damage laws: one step against a hand calculation (SPEC §5)."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxsph import builder, damage, materials
from jaxsph.builder import Body
from jaxsph.integrate import extended_positions


def _bar(law, **kw):
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"])
    dx = 0.005
    X = builder.lattice_block([0.0], [6 * dx], dx, 1)
    return builder.assemble([Body("bar", X, dx, 0)], (cu,), dim=1, damage=law, **kw)


def _loaded(sim, p, trd, D=0.0, S=0.0, flag=0.0):
    """Uniform tension ``-p`` (Mbar) and volumetric rate ``trd`` (1/µs)."""
    st = sim.state
    n, K = st.D.shape
    st = dataclasses.replace(st, p=jnp.full(n, p), d=jnp.full((n, 1, 1), trd),
                             D=jnp.where(sim.geom.mask, D, 0.0), S=jnp.where(sim.geom.mask, S, 0.0),
                             flag=jnp.where(sim.geom.mask, flag, 0.0))
    return st


def _update(sim, st):
    x = sim.geom.X + st.u
    return damage.update(st, sim.geom, sim.params, sim.static, extended_positions(x, sim.geom), x)


def test_flag_only_above_spall_strength():
    sim = _bar("cochran-banner-thesis", damage_area="interaction")
    sig = float(sim.params.damage.spall_strength)
    for p, expect in ((-0.99 * sig, 0.0), (-1.01 * sig, 1.0)):
        D, flag, S = _update(sim, _loaded(sim, p, 0.1))
        m = np.asarray(sim.geom.mask)
        assert np.all(np.asarray(flag)[m] == expect)
        if expect == 0.0:
            assert np.all(np.asarray(D) == 0.0)


def test_thesis_cochran_banner_one_step():
    """ΔD = (dV/|A| / D_crit)^{2/3}, dV = Δt/2 (V_i + V_j) tr d (flagged bond)."""
    sim = _bar("cochran-banner-thesis", damage_area="interaction")
    trd = 0.05
    st = _loaded(sim, -0.02, trd)
    D, flag, S = _update(sim, st)
    g = sim.geom
    dt = float(sim.params.dt)
    V = float(g.V0[0])
    A = np.where(np.asarray(g.mask), np.asarray(g.area0), 1.0)
    expect = ((dt * V * trd) / A / float(sim.params.damage.d_crit)) ** (2 / 3)
    m = np.asarray(g.mask)
    np.testing.assert_allclose(np.asarray(D)[m], np.minimum(expect[m], 1.0), rtol=1e-12)


def test_accumulated_cochran_banner_is_step_invariant():
    """Two half steps of the accumulated form give the same D as one full step
    (S is an integral of the rate); the thesis per-step form does not
    (it gives 2^{1/3} times more)."""
    trd = 0.02
    out = {}
    for law in ("cochran-banner", "cochran-banner-thesis"):
        sim = _bar(law, damage_area="interaction")
        full = _update(sim, _loaded(sim, -0.02, trd))[0]
        half = dataclasses.replace(sim, params=dataclasses.replace(sim.params, dt=sim.params.dt / 2))
        D1, f1, S1 = _update(half, _loaded(half, -0.02, trd))
        D2 = _update(half, _loaded(half, -0.02, trd, D=D1, S=S1, flag=f1))[0]
        m = np.asarray(sim.geom.mask)
        out[law] = np.asarray(D2)[m] / np.asarray(full)[m]
    np.testing.assert_allclose(out["cochran-banner"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(out["cochran-banner-thesis"], 2 ** (1 / 3), rtol=1e-12)


def test_linear_law_and_copies_equal():
    sim = _bar("linear")
    D, flag, S = _update(sim, _loaded(sim, -0.02, 0.0))
    m = np.asarray(sim.geom.mask)
    np.testing.assert_allclose(np.asarray(D)[m], 1.0 / 20.0)
    g = sim.geom
    Dn = np.asarray(D)
    assert np.all(Dn[np.asarray(g.partner_row), np.asarray(g.partner_slot)][m] == Dn[m])


def test_damage_never_decreases_in_compression():
    sim = _bar("cochran-banner-thesis", damage_area="interaction")
    D0 = 0.3
    D, flag, S = _update(sim, _loaded(sim, 0.05, -0.1, D=D0, flag=1.0))
    m = np.asarray(sim.geom.mask)
    np.testing.assert_allclose(np.asarray(D)[m], D0)


def test_normalised_area_equals_interaction_area_in_1d():
    sim = _bar("cochran-banner")
    m = np.asarray(sim.geom.mask)
    np.testing.assert_allclose(np.asarray(sim.geom.area_norm)[m], np.asarray(sim.geom.area0)[m], rtol=1e-12)
