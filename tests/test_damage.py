"""Bond-damage laws: one step against a hand calculation (SPEC §5)."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxsph import builder, materials, registry
from jaxsph.builder import Body
from jaxsph.sph.ghosts import extended_positions
from jaxsph.sph.linalg import det


def _bar(law, dim=1, **choices):
    """A 6-particle copper bar with the damage model ``law`` and config-named
    choices (``area="interaction"``, ``growth="traction"``, ...)."""
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"])
    dx = 0.005
    X = builder.lattice_block([0.0] * dim, [6 * dx] * dim, dx, dim)
    return builder.assemble([Body("bar", X, dx, 0)], (cu,), dim=dim, damage=registry.damage_from(law, **choices))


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
    return sim.params.damage.update(st, sim.geom, sim.params, sim.static, extended_positions(x, sim.geom), x,
                                    det(st.F))[:3]


def test_flag_only_above_spall_strength():
    sim = _bar("cochran-banner-thesis", area="interaction")
    sig = float(sim.params.damage.spall_strength)
    for p, expect in ((-0.99 * sig, 0.0), (-1.01 * sig, 1.0)):
        D, flag, S = _update(sim, _loaded(sim, p, 0.1))
        m = np.asarray(sim.geom.mask)
        assert np.all(np.asarray(flag)[m] == expect)
        if expect == 0.0:
            assert np.all(np.asarray(D) == 0.0)


def test_thesis_cochran_banner_one_step():
    """ΔD = (dV/|A| / D_crit)^{2/3}, dV = Δt/2 (V_i + V_j) tr d (flagged bond)."""
    sim = _bar("cochran-banner-thesis", area="interaction")
    trd = 0.05
    st = _loaded(sim, -0.02, trd)
    D, flag, S = _update(sim, st)
    g = sim.geom
    dt = float(sim.params.dt)
    V = float(g.V0[0])
    A = np.where(np.asarray(g.mask), np.asarray(g.area0), 1.0)
    expect = ((dt * V * trd) / A / float(sim.params.damage.law.d_crit)) ** (2 / 3)
    m = np.asarray(g.mask)
    np.testing.assert_allclose(np.asarray(D)[m], np.minimum(expect[m], 1.0), rtol=1e-12)


def test_accumulated_cochran_banner_is_step_invariant():
    """Two half steps of the accumulated form give the same D as one full step
    (S is an integral of the rate); the thesis per-step form does not
    (it gives 2^{1/3} times more)."""
    trd = 0.02
    out = {}
    for law in ("cochran-banner-volume", "cochran-banner-thesis"):
        sim = _bar(law, area="interaction")
        full = _update(sim, _loaded(sim, -0.02, trd))[0]
        half = dataclasses.replace(sim, params=dataclasses.replace(sim.params, dt=sim.params.dt / 2))
        D1, f1, S1 = _update(half, _loaded(half, -0.02, trd))
        D2 = _update(half, _loaded(half, -0.02, trd, D=D1, S=S1, flag=f1))[0]
        m = np.asarray(sim.geom.mask)
        out[law] = np.asarray(D2)[m] / np.asarray(full)[m]
    np.testing.assert_allclose(out["cochran-banner-volume"], 1.0, rtol=1e-12)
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
    sim = _bar("cochran-banner-thesis", area="interaction")
    D0 = 0.3
    D, flag, S = _update(sim, _loaded(sim, 0.05, -0.1, D=D0, flag=1.0))
    m = np.asarray(sim.geom.mask)
    np.testing.assert_allclose(np.asarray(D)[m], D0)


def test_normalised_area_equals_interaction_area_in_1d():
    sim = _bar("cochran-banner")
    m = np.asarray(sim.geom.mask)
    np.testing.assert_allclose(np.asarray(sim.geom.area_norm)[m], np.asarray(sim.geom.area0)[m], rtol=1e-12)


def test_rate_cochran_banner_one_step_and_step_invariant():
    """Default rate form, hand calculation of one step:
    ΔD = Δt (ẇ/c̄)^{2/3} c̄/D_crit, ẇ = ½(V_i + V_j) tr d / A (particles' dV);
    two half steps give exactly the full step (no Δt in the rate)."""
    sim = _bar("cochran-banner", volume="particles")
    trd = 0.02
    st = _loaded(sim, -0.02, trd)
    D, flag, S = _update(sim, st)
    g = sim.geom
    dt = float(sim.params.dt)
    m = np.asarray(g.mask)
    A = np.where(m, np.asarray(g.area_norm), 1.0)
    c = float(g.c_c[0])
    wdot = float(g.V0[0]) * trd / A
    expect = dt * (wdot / c) ** (2 / 3) * c / float(sim.params.damage.law.d_crit)
    np.testing.assert_allclose(np.asarray(D)[m], expect[m], rtol=1e-12)
    half = dataclasses.replace(sim, params=dataclasses.replace(sim.params, dt=sim.params.dt / 2))
    D1, f1, S1 = _update(half, _loaded(half, -0.02, trd))
    D2 = _update(half, _loaded(half, -0.02, trd, D=D1, S=S1, flag=f1))[0]
    np.testing.assert_allclose(np.asarray(D2)[m], np.asarray(D)[m], rtol=1e-12)


def test_rate_cochran_banner_bond_opening():
    """``damage.volume = bond``: the void rate is ½(V_i+V_j) l̇/l from the
    bond's own opening (here a uniform stretch rate ε̇ of the bar, so
    l̇/l = ε̇/(1 + ε̇Δt) over the last step); compressing bonds never damage."""
    sim = _bar("cochran-banner")
    g = sim.geom
    X = np.asarray(g.X[:, 0])
    for rate, positive in ((0.01, True), (-0.01, False)):
        st = _loaded(sim, -0.02, 0.0)
        st = dataclasses.replace(st, v=jnp.asarray((rate * X)[:, None]))
        D, flag, S = _update(sim, st)
        m = np.asarray(g.mask)
        if not positive:
            assert np.all(np.asarray(D)[m] == 0.0)
            continue
        dt = float(sim.params.dt)
        ldot_over_l = rate / (1.0 - rate * dt)  # l^n = r, l^{n-1} = r (1 - ε̇ Δt)
        A = np.where(m, np.asarray(g.area_norm), 1.0)
        c = float(g.c_c[0])
        wdot = float(g.V0[0]) * ldot_over_l / A
        expect = dt * (wdot / c) ** (2 / 3) * c / float(sim.params.damage.law.d_crit)
        np.testing.assert_allclose(np.asarray(D)[m], expect[m], rtol=1e-10)


def test_bond_break_criteria_1d():
    """Thesis §8.4.1.2: BB1 (1st broken -> 2nd), BB2 (2nd -> 1st), BB3 (either -> both),
    per side; other bonds untouched; not allowed outside 1-D."""
    import pytest

    sims = {c: _bar("linear", **{"break": c}) for c in ("bond-break-1", "bond-break-2", "bond-break-3")}
    g = sims["bond-break-1"].geom
    i = 3  # an interior particle with two neighbours per side
    dx = np.asarray(g.dX[i, :, 0])
    m = np.asarray(g.mask[i])
    k1 = int(np.argmin(np.where(m & (dx > 0), np.abs(dx), np.inf)))
    k2 = int(np.argmin(np.where(m & (dx > 0) & (np.arange(len(dx)) != k1), np.abs(dx), np.inf)))
    for crit, start, expect in (("bond-break-1", k1, {k1, k2}), ("bond-break-2", k1, {k1}),
                                ("bond-break-2", k2, {k1, k2}), ("bond-break-3", k2, {k1, k2})):
        sim = sims[crit]
        D0 = np.zeros(g.mask.shape)
        D0[i, start] = 1.0
        out = np.asarray(sim.params.damage.breaking.apply(jnp.asarray(D0), sim.geom, None))
        assert set(np.nonzero(out[i] >= 1.0)[0]) == expect, crit
        assert out[np.arange(len(out)) != i].max() == 0.0
    with pytest.raises(ValueError, match="1-D only"):
        _bar("linear", dim=2, **{"break": "bond-break-1"})


def test_traction_gate_stops_growth_below_spall_strength():
    """``damage_gate = "traction"``: a flagged bond grows only while T > Σ now;
    with the history flag (default) it grows on (thesis linear law: 1/N_f per
    step, so the hand value is exact)."""
    sig = None
    for gate, expect in (("flag", 1.0 / 20.0), ("traction", 0.0)):
        sim = _bar("linear", growth=gate)
        sig = float(sim.params.damage.spall_strength)
        D, flag, S = _update(sim, _loaded(sim, -0.5 * sig, 0.0, flag=1.0))  # flagged earlier, T = Σ/2 now
        m = np.asarray(sim.geom.mask)
        np.testing.assert_allclose(np.asarray(D)[m], expect, rtol=1e-12)
        assert np.all(np.asarray(flag)[m] == 1.0)  # the flag stays history
    sim = _bar("linear", growth="traction")
    D, _, _ = _update(sim, _loaded(sim, -1.01 * sig, 0.0))  # above Σ: grows as the flag law does
    np.testing.assert_allclose(np.asarray(D)[np.asarray(sim.geom.mask)], 1.0 / 20.0, rtol=1e-12)


def test_stress_softening_scales_a_uniformly_damaged_bar_by_one_minus_d():
    """Uniform damage D on every bond of a uniformly stretched bar: with the
    weight in every sum the correction matrix cancels it (the end particle's
    force — the bar's stress times its area — is unchanged); with
    ``softening = "stress"`` it is (1 − D) times the undamaged force (nominal
    stress (1 − D) σ, continuum damage); with ``"reference"`` (the reference
    correction) the force and the measured strain ``F − I`` are both (1 − D)
    times the undamaged ones.  Exact ratios (round-off; F to the step's
    displacement increment)."""
    from jaxsph.time.step import step

    def end_force(softening, D):
        sim = _bar("linear", softening=softening)
        st = sim.state
        n = st.u.shape[0]
        eps = 1e-3
        F = jnp.full((n, 1, 1), 1.0 + eps)
        u = (sim.geom.X * eps)
        st = dataclasses.replace(st, u=u, F=F, s=jnp.zeros_like(st.s), p=jnp.full(n, -1e-3),
                                 D=jnp.where(sim.geom.mask, D, 0.0), v=jnp.zeros_like(st.v))
        c = step(dataclasses.replace(sim.carry, state=st), sim.params, sim.geom, sim.static)
        c = c[0] if isinstance(c, tuple) else c
        dt = float(sim.params.dt)
        mid = n // 2
        return float(c.state.v[0, 0]) * float(sim.geom.mass[0]) / dt, float(c.state.F[mid, 0, 0])

    f0 = end_force("connectivity", 0.0)[0]
    assert abs(f0) > 0
    for D in (0.3, 0.75):
        np.testing.assert_allclose(end_force("connectivity", D)[0], f0, rtol=1e-10)
        np.testing.assert_allclose(end_force("stress", D)[0], (1 - D) * f0, rtol=1e-10)
        # reference correction: the force and the measured strain F - I both
        # scale by (1 - D) (interior particle, uniform strain 1e-3)
        f_ref, F_ref = end_force("reference", D)
        np.testing.assert_allclose(f_ref, (1 - D) * f0, rtol=1e-10)
        # (to 0.5 %: the end particles move in the step and the short bar has no true interior)
        np.testing.assert_allclose(F_ref - 1.0, (1 - D) * 1e-3, rtol=5e-3)


def test_traction_gate_needs_both_ends_above_spall_strength():
    """A bond from a particle at 1.5 Σ to one at 0.6 Σ: the mean (1.05 Σ)
    flags it, and the history-flag law grows it by 1/N_f; the traction gate
    grows it only if *both* ends exceed Σ (a released particle next to a
    damaged zone is not eaten by the zone's effective stress)."""
    for gate, expect in (("flag", 1.0 / 20.0), ("traction", 0.0)):
        sim = _bar("linear", growth=gate)
        sig = float(sim.params.damage.spall_strength)
        st = _loaded(sim, 0.0, 0.0)
        n = st.p.shape[0]
        X = np.asarray(sim.geom.X[:, 0])
        hi = X < 0.5 * (X.min() + X.max())
        st = dataclasses.replace(st, p=jnp.asarray(np.where(hi, -1.5 * sig, -0.6 * sig)))
        D, flag, _ = _update(sim, st)
        nbr, m = np.asarray(sim.geom.nbr), np.asarray(sim.geom.mask)
        mixed = m & (hi[:, None] != hi[np.clip(nbr, 0, n - 1)])
        mean_above = mixed & (np.abs(X[:, None] - X[np.clip(nbr, 0, n - 1)]) < 0.0051)  # nearest neighbours
        assert mean_above.any()
        assert np.all(np.asarray(flag)[mean_above] == 1.0)
        np.testing.assert_allclose(np.asarray(D)[mean_above], expect, rtol=1e-12)
        both = m & hi[:, None] & hi[np.clip(nbr, 0, n - 1)]
        np.testing.assert_allclose(np.asarray(D)[both], 1.0 / 20.0, rtol=1e-12)
