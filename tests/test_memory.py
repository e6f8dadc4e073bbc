"""Memory of the carry: a fracture model that keeps no per-bond history
(``NoDamage``) carries ``D``, ``flag``, ``S``, ``t_break`` and ``l_touch``
with width 0 (``jaxsph.damage.base.bond_values``; issue #31, memory per
particle), and so does ``l_touch`` wherever contact does not read it
(``contact.rest_length = spacing``); everything that reads them sees the
undamaged ``[N, K]`` values."""

import numpy as np
import pytest

from jaxsph import api
from jaxsph.damage.base import BOND_HISTORY_FILL, bond_values
from jaxsph.time import driver

FIELDS = tuple(BOND_HISTORY_FILL)


@pytest.fixture(scope="module")
def pair():
    """The 1-D Panov shot at 0.5 mm without damage, with the default law, and
    with it and the at-damage contact rest length."""
    cfg = api.config_for("panov", dim=1, sph__spacing="0.5 mm", run__t_end="2 us")
    return (api.build(api.set_config(cfg, "damage.model", "none")), api.build(cfg),
            api.build(api.set_config(cfg, "contact.rest_length", "at-damage")))


def test_no_damage_carries_no_bond_history(pair):
    """Width 0 without damage; with it the bond slots, ``l_touch`` only where
    contact reads it: the carry is smaller by exactly five ``[N, K]`` arrays
    without damage (5 K × 8 bytes per particle in float64) and one without
    the at-damage rest length."""
    none, dmg, touch = pair
    n, K = none.static.n, int(none.geom.mask.shape[1])
    for f in FIELDS:
        assert getattr(none.carry.state, f).shape == (n, 0)
        assert getattr(dmg.carry.state, f).shape == ((n, 0) if f == "l_touch" else (n, K))
        assert getattr(touch.carry.state, f).shape == (n, K)
    size = lambda st: sum(getattr(st, f).nbytes for f in FIELDS)  # noqa: E731
    assert size(touch.carry.state) - size(dmg.carry.state) == n * K * 8
    assert size(touch.carry.state) - size(none.carry.state) == 5 * n * K * 8


def test_bond_values_is_the_undamaged_view(pair):
    """The ``[N, K]`` view of a width-0 field is its undamaged value (D, flag,
    S: 0; t_break, l_touch: +inf), numpy on the host; a full-width field is
    returned as it is; any other width is refused."""
    none, _, dmg = pair
    mask = np.asarray(none.geom.mask)
    for f, fill in BOND_HISTORY_FILL.items():
        v = bond_values(np.asarray(getattr(none.carry.state, f)), mask, f)
        assert isinstance(v, np.ndarray) and v.shape == mask.shape and np.all(v == fill)
        full = getattr(dmg.carry.state, f)
        assert bond_values(full, dmg.geom.mask, f) is full
    with pytest.raises(ValueError, match="slots"):
        bond_values(np.zeros((mask.shape[0], 3)), mask, "D")


def test_undamaged_run_keeps_width_zero_and_its_pieces_are_the_bodies(pair):
    """A run without damage keeps the width-0 history, and the fragment
    search reads it as intact bonds: the pieces are the bodies (Panov: flyer,
    target, PMMA window; no bond joins two bodies)."""
    from jaxsph.damage.fragments import fragments_of

    none = pair[0]
    r = driver.run(none, 2.0, 0.5)
    assert r.sim.carry.state.D.shape[1] == 0
    assert fragments_of(r.sim).n == len(none.static.body_slices) == 3


def test_rest_length_at_damage_keeps_the_length_a_bond_first_took_damage():
    """With ``contact.rest_length = at-damage`` the spalling shot records each
    damaged bond's length (finite ``l_touch`` exactly where ``D > 0``, equal on
    both copies of a bond, within a bond length of the spacing); without it
    ``l_touch`` stays width 0 through the spall."""
    cfg = api.config_for("panov", dim=1, sph__spacing="0.5 mm", run__t_end="7 us")
    r = driver.run(api.build(api.set_config(cfg, "contact.rest_length", "at-damage")), 7.0, 0.5)
    st, g = r.sim.carry.state, r.sim.geom
    D, lt, mask = np.asarray(st.D), np.asarray(st.l_touch), np.asarray(g.mask)
    assert (D > 0).any() and np.array_equal(np.isfinite(lt) & mask, (D > 0) & mask)
    pr, ps = np.asarray(g.partner_row), np.asarray(g.partner_slot)
    assert np.array_equal(np.where(mask, lt, 0.0), np.where(mask, lt[pr, ps], 0.0))
    R = np.linalg.norm(np.asarray(g.dX), axis=-1)
    assert np.all(np.abs(lt - R)[(D > 0) & mask] < R[(D > 0) & mask])
    assert driver.run(api.build(cfg), 7.0, 0.5).sim.carry.state.l_touch.shape[1] == 0
