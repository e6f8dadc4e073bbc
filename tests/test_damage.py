"""Bond-damage laws: one step against a hand calculation (theory §5)."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxsph import builder, materials, registry
from jaxsph.builder import Body
from jaxsph.sph.ghosts import extended_positions
from jaxsph.sph.linalg import det


def _bar(law, dim=1, n=6, dx=0.005, **choices):
    """An ``n``-particle copper bar (spacing ``dx`` cm) with the damage model
    ``law`` and config-named choices (``area="interaction"``,
    ``growth="traction"``, ``length=0.1``, ...; internal units)."""
    cu = materials.make_material("ofhc_copper", materials.LIBRARY["ofhc_copper"])
    X = builder.lattice_block([0.0] * dim, [n * dx] * dim, dx, dim)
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


def test_nonlocal_law_uniform_stretch_is_spacing_and_step_free():
    """cochran-banner-nonlocal under a uniform stretch rate ε̇ (v = ε̇ X), hand
    calculation: every bond has l̇/l = ε̇/(1 - ε̇Δt) over the last step, the
    ℓ_c-average is the same (rows normalised), ẇ = ℓ_c l̇/l and
    ΔD = Δt (ẇ/c)^{2/3} c/D_crit on every bond (rtol 1e-10), the same at two
    spacings (ℓ_c fixed, 0.1 cm); two half steps give the full step (exactly
    the same formula with Δt/2 in the backward difference, rtol 1e-10; the
    two differ only by its O(ε̇Δt) ≈ 3e-5 change, checked at rtol 1e-4)."""
    rate, lc = 0.01, 0.1
    Ds = []
    for dx in (0.01, 0.005):
        sim = _bar("cochran-banner-nonlocal", n=40, dx=dx, length=lc)
        g = sim.geom
        X = np.asarray(g.X[:, 0])
        st = dataclasses.replace(_loaded(sim, -0.02, 0.0), v=jnp.asarray((rate * X)[:, None]))
        D, flag, S = _update(sim, st)
        m = np.asarray(g.mask)
        dt = float(sim.params.dt)
        c = float(g.c_c[0])
        d_crit = float(sim.params.damage.law.d_crit)
        wdot = lc * rate / (1.0 - rate * dt)
        expect = dt * (wdot / c) ** (2 / 3) * c / d_crit
        np.testing.assert_allclose(np.asarray(D)[m], expect, rtol=1e-10)
        Ds.append(float(np.asarray(D)[m][0]) / dt)
        half = dataclasses.replace(sim, params=dataclasses.replace(sim.params, dt=sim.params.dt / 2))
        st_h = dataclasses.replace(_loaded(half, -0.02, 0.0), v=jnp.asarray((rate * X)[:, None]))
        D1, f1, S1 = _update(half, st_h)
        st_h2 = dataclasses.replace(st_h, D=D1, flag=f1, S=S1)
        D2 = _update(half, st_h2)[0]
        wh = lc * rate / (1.0 - rate * dt / 2)
        np.testing.assert_allclose(np.asarray(D2)[m], dt * (wh / c) ** (2 / 3) * c / d_crit, rtol=1e-10)
        np.testing.assert_allclose(np.asarray(D2)[m], np.asarray(D)[m], rtol=1e-4)
    np.testing.assert_allclose(Ds[0], Ds[1], rtol=1e-4)  # the damage rate: no spacing in it


def test_nonlocal_opening_rate_of_a_crack_is_its_opening_rate():
    """One plane opening at δ̇ (left half at rest, right half at δ̇): the
    particles' mean bond stretch rates integrate to δ̇ (Σ ℓ e_i = δ̇, 1-D,
    exact up to the backward difference, δ̇Δt/ℓ ≈ 6e-5: rtol 1e-4), and the ℓ_c-averaged
    ẇ = ℓ_c ē of the two particles at the crack is δ̇ within 1 % for
    ℓ_c = 20 ℓ (Gaussian s = ℓ_c/sqrt(2π); their offsets ±ℓ/2 … ±3ℓ/2 from the
    plane cost exp(-(ℓ/s)²/8)-type factors, < 1 %), at two spacings."""
    for dx in (0.01, 0.005):
        n = 160
        sim = _bar("cochran-banner-nonlocal", n=n, dx=dx, length=20 * dx)
        g = sim.geom
        v = np.where(np.arange(n) >= n // 2, 1e-4, 0.0)
        st = dataclasses.replace(_loaded(sim, -0.02, 0.0), v=jnp.asarray(v[:, None]))
        x = g.X + st.u
        xe = extended_positions(x, g)
        xij = xe[g.nbr] - x[:, None, :]
        l = jnp.sqrt(jnp.sum(xij**2, -1))
        vij = st.v[g.nbr] - st.v[:, None, :]
        lprev = jnp.sqrt(jnp.sum((xij - sim.params.dt * vij) ** 2, -1))
        rate = (l - lprev) / (lprev * sim.params.dt)
        wt = jnp.where(g.mask, g.w0 * g.V0[g.nbr], 0.0)
        e = np.asarray(jnp.sum(wt * jnp.where(g.mask, rate, 0.0), 1) / jnp.sum(wt, 1))
        np.testing.assert_allclose(np.sum(e * dx), 1e-4, rtol=1e-4)
        dm = sim.params.damage
        b = dm._bond_fields(st, g, sim.static, sim.params.dt, xij, l, det(st.F))
        w = np.asarray(dm.law.opening_rate(b))
        np.testing.assert_allclose(w[n // 2 - 1: n // 2 + 1], 1e-4, rtol=1e-2)


def test_nonlocal_rows_are_the_normalised_gaussian():
    """The averaging rows of a long 1-D bar: each sums to 1, and an interior
    row's centre weight is the 1-D marginal of the Gaussian (s = ℓ_c/sqrt(2π))
    at 0 times ℓ over the part of it the 3 s cut keeps, the cells out to
    L = (⌊3s/ℓ⌋ + ½)ℓ: ℓ/(ℓ_c erf(L/(s√2))) (midpoint rule of a Gaussian with
    s = 8 ℓ, measured 2e-5 off: rtol 1e-4; without the cut 0.05, 3e-3 off)."""
    import math

    dx, lc = 0.005, 0.1
    sim = _bar("cochran-banner-nonlocal", n=200, dx=dx, length=lc)
    w = np.asarray(sim.params.damage.law.w)
    idx = np.asarray(sim.params.damage.law.idx)
    np.testing.assert_allclose(w.sum(1), 1.0, rtol=1e-12)
    i = 100
    centre = w[i][idx[i] == i].sum()
    s = lc / math.sqrt(2 * math.pi)
    L = (math.floor(3 * s / dx) + 0.5) * dx
    np.testing.assert_allclose(centre, dx / (lc * math.erf(L / (s * math.sqrt(2)))), rtol=1e-4)


def test_nonlocal_traction_of_a_uniform_stress_is_the_local_one():
    """``nonlocal_traction``: the averaged stress of a uniform stress is that
    stress (rows normalised), so the flags equal the local traction's on
    both sides of Σ (exactly)."""
    for p in (-0.99, -1.01):
        out = []
        for nl in (False, True):
            sim = _bar("cochran-banner", n=40, nonlocal_traction=nl, length=0.05)
            st = _loaded(sim, p * float(sim.params.damage.spall_strength), 0.01)
            out.append(np.asarray(_update(sim, st)[1]))
        np.testing.assert_array_equal(out[0], out[1])
        assert out[1][np.asarray(sim.geom.mask)].min() == (1.0 if p < -1 else 0.0)


def test_overstress_ramp_is_continuous_at_the_spall_strength():
    """``overstress = r``: at uniform tension T = Σ(1 + ε) the initiation
    (flag) is clip(ε/r, 0, 1) and, with the flag gate and the particles'
    tr d, the damage of the step is ε/r times that at full initiation
    (closed form; rtol 1e-8, round-off of T - Σ at ε = 1e-6): both → 0 as
    ε → 0, where the hard flag (r = 0) jumps to 1 at any ε > 0."""
    r = 0.5
    ramp = _bar("cochran-banner", overstress=r, volume="particles")
    hard = _bar("cochran-banner", volume="particles")
    m = np.asarray(ramp.geom.mask)
    sig = float(ramp.params.damage.spall_strength)
    D_full = np.asarray(_update(ramp, _loaded(ramp, -sig * (1 + 2 * r), 0.02))[0])[m]
    assert D_full.min() > 0
    for eps in (0.3, 1e-2, 1e-4, 1e-6):
        D, flag, _ = _update(ramp, _loaded(ramp, -sig * (1 + eps), 0.02))
        np.testing.assert_allclose(np.asarray(flag)[m], eps / r, rtol=1e-8)
        np.testing.assert_allclose(np.asarray(D)[m], eps / r * D_full, rtol=1e-8)
        assert np.all(np.asarray(_update(hard, _loaded(hard, -sig * (1 + eps), 0.02))[1])[m] == 1.0)
    D0, flag0, _ = _update(ramp, _loaded(ramp, -sig, 0.02))
    assert np.all(np.asarray(flag0) == 0.0) and np.all(np.asarray(D0) == 0.0)
