"""The energy ledger of the ``cochran-banner-nonlocal`` fracture model
(traction gate, stress softening, ℓ_c 1 mm, overstress 0.5: the settings of
``benchmarks/fracture_convergence.py``, issue #11).

With ``damage.softening = stress`` a bond's force has the weight
``(1 - D)²`` while ``F``, ``Ḟ`` and the energy equation keep ``1 - D``; the
work of the part of the force that the softening removed is booked by
``time.step.softening_work`` in the ``damage_work`` column.  Without it the
1-D Panov balance was off by 2.45 % / 2.59 % of the initial energy at
0.05 / 0.025 mm (10 µs), with it 0.225 % / 0.110 %: the impact's scheme
error, before any damage, the same as with ``cochran-banner``.

The run here is 0.05 mm to 6 µs: the spall (4.5 µs) and the jump of the
unbooked balance (+2.18 % of its +2.24 % at 10 µs by 5 µs) are inside it;
the full 10 µs runs at 0.05 and 0.025 mm were measured with the CLI (numbers
above).  0.1 mm is cheaper but its impact error alone is 0.43 %, too close
to the bound to test it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import api
from jaxsph.time import step as S

NONLOCAL = dict(damage__model="cochran-banner-nonlocal", damage__growth="traction", damage__softening="stress",
                damage__length="1.0 mm", damage__overstress=0.5)
# Tolerance of the balance, relative to the initial energy: 0.5 %, twice the
# largest error of this run with the term booked (0.225 %, at the impact at
# 0.68 µs, before any damage; the scheme's own error, equal to that of the
# cochran-banner law and of damage off at this spacing, and halving with it:
# 0.110 % at 0.025 mm).  The unbooked softening work is 2.2 % (measured), so
# the bound fails without the term (asserted below).
TOL = 0.005
UNBOOKED_MIN = 0.015  # the balance with the term ignored: measured 2.18 % at 5 µs (a bound that it is missed)


def _config():
    return api.config_for("panov", dim=1, sph__spacing="0.05 mm", run__t_end="6 us", **NONLOCAL)


def _without_softened_force(forces):
    """``forces`` with ``Forces.softened`` dropped: the step with the
    softening work not booked (what the code did before the term)."""
    def wrapped(*a, **k):
        f, clist = forces(*a, **k)
        return f._replace(softened=None), clist
    return wrapped


@pytest.fixture(scope="module")
def runs():
    """``(booked, ignored)``: the nonlocal run with the ledger term, and the
    same run with the term ignored (``step.forces`` patched; the jit caches
    cleared before and after, so the patched trace is made and not reused by
    another test)."""
    booked = api.simulate(_config())
    orig = S.forces
    try:
        S.forces = _without_softened_force(orig)
        jax.clear_caches()
        ignored = api.simulate(_config())
    finally:
        S.forces = orig
        jax.clear_caches()
    return booked, ignored


def test_nonlocal_energy_balance_closes(runs):
    """Energy is conserved (a conservation law of the scheme, up to its
    time-integration error): with the softening work booked the largest
    |balance error| over the run is at most 0.5 % of the initial energy
    (measured 0.225 %); with it ignored the same run is off by more than
    1.5 % (measured 2.2 %), so the bound tests the term; and the spall has
    happened (bonds broken) inside the run."""
    booked, ignored = runs
    e0 = booked.initial_energy
    assert e0 > 0
    assert np.max(np.abs(booked.energy_balance)) <= TOL * e0
    assert np.max(np.abs(ignored.energy_balance)) > UNBOOKED_MIN * e0
    st = booked.sim.carry.state
    assert int(np.sum(np.asarray(st.D)[np.asarray(booked.sim.geom.mask)] >= 1.0)) > 0


def test_booking_leaves_the_trajectory_unchanged(runs):
    """The ledger term is a diagnostic: the gauges of the run with it and of
    the run with it ignored are bit-identical, and so is every field of the
    final state but the ledger's ``damage_work`` (which differs: the term is
    booked)."""
    booked, ignored = runs
    assert set(booked.gauges) == set(ignored.gauges)
    for k in booked.gauges:
        assert booked.gauges[k].tobytes() == ignored.gauges[k].tobytes(), k
    np.testing.assert_array_equal(booked.time, ignored.time)
    a, b = booked.sim.carry.state, ignored.sim.carry.state
    la = jax.tree_util.tree_flatten_with_path(a)[0]
    lb = dict((jax.tree_util.keystr(p), v) for p, v in jax.tree_util.tree_flatten_with_path(b)[0])
    differ = [jax.tree_util.keystr(p) for p, v in la
              if np.asarray(v).tobytes() != np.asarray(lb[jax.tree_util.keystr(p)]).tobytes()]
    assert differ == [".ledger.damage_work"]
    np.testing.assert_array_equal(booked.energy[:, :5], ignored.energy[:, :5])


def test_softened_force_is_the_force_the_softening_removed():
    """``Forces.softened`` (whose work ``softening_work`` books) is the
    internal force of the weights ``wb - wf``: at one state with damaged
    bonds, the total force of the connectivity model (force weight ``wb``)
    less that of the stress softening (``wb (1 - D)``) — walls and
    hourglass are the same — equals it to 1e-12 relative; with the
    connectivity model it is not computed (``None``), nor its work."""
    import equinox as eqx

    from jaxsph.damage import Connectivity

    # contact off: it does not depend on the force weight, and it would double the compile time
    sim = api.build(api.config_for("panov", dim=1, sph__spacing="0.2 mm", damage__softening="stress",
                                   contact__enabled=False))
    g, static = sim.geom, sim.static
    n = static.n
    X = g.X[:n]
    mask = np.asarray(g.mask)
    target = np.asarray(g.body_e)[:n] == 1
    rng = np.random.default_rng(0)
    D = np.where(mask & target[:, None], rng.uniform(0.0, 0.9, mask.shape), 0.0)
    D = np.maximum(D, D[np.asarray(g.partner_row), np.asarray(g.partner_slot)]) * mask
    # stretched by 1 % under a tension, so the force is not zero
    st = eqx.tree_at(lambda q: (q.u, q.p, q.D), sim.carry.state,
                     (0.01 * (X - X.mean()), jnp.asarray(-0.001 * np.ones(n)), jnp.asarray(D)))
    models = {"stress": sim.params,
              "connectivity": eqx.tree_at(lambda p: p.damage.softening, sim.params, Connectivity())}

    @eqx.filter_jit
    def forces(st, params):
        return S.forces(st, params.damage.bond_weights(st, g, static), sim.carry.clist, params, g, static)[0]
    out = {s: forces(st, params) for s, params in models.items()}
    assert out["connectivity"].softened is None
    removed = np.asarray(out["connectivity"].total - out["stress"].total)
    soft = np.asarray(out["stress"].softened)
    assert np.max(np.abs(soft)) > 0
    np.testing.assert_allclose(soft, removed, rtol=0, atol=1e-12 * np.max(np.abs(removed)))
