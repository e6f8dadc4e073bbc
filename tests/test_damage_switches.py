"""The damage switches that had no test (issue #10): ``damage.initiation =
thesis``, ``damage.area = constant``, ``damage.break = maximum | angular``,
``damage.model = mod-a | mod-b | cochran-banner-total``.  Each: one damage
step of a uniformly loaded Panov target, built through the config, against
the theory §5 formula evaluated here in numpy.

The simulation is built through ``api.build`` (the config keys stay); the one
internal call, the damage update, goes through :func:`_damage_step` so that
a change of its signature is one edit here."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import api
from jaxsph.sph.ghosts import extended_positions
from jaxsph.sph.linalg import det

SIGMA = 0.012  # Mbar, Panov's default spall strength (1.2 GPa)


def _build(dim=1, **sets):
    """Panov (coarse, 0.2 mm: 50 target particles) with ``damage.*`` set."""
    extra = {"extrusion__n_transverse": 6} if dim > 1 else {}
    return api.build(api.config_for("panov", dim=dim, sph__spacing="0.2 mm", **extra,
                                    **{f"damage__{k}": v for k, v in sets.items()}))


def _damage_step(sim, st):
    """One damage update (theory §5) from state ``st``: ``(D, flag, S)`` as numpy."""
    x = sim.geom.X + st.u
    out = sim.params.damage.update(st, sim.geom, sim.params, sim.static, extended_positions(x, sim.geom), x,
                                   det(st.F))[:3]
    return tuple(np.asarray(a) for a in out)


def _loaded(sim, p=0.0, trd=0.0, rate=0.0, shear=0.0, D=0.0, flag=0.0):
    """Uniform state: pressure ``p`` (Mbar, negative = tension), ``tr d`` =
    ``trd`` (1/µs), velocity ``rate · X`` along x (a uniform stretch rate),
    deviatoric shear ``s_xy = shear``; damage ``D`` / flag on every bond."""
    st, g = sim.state, sim.geom
    n, d = st.v.shape
    dd = jnp.zeros((n, d, d), st.s.dtype).at[:, 0, 0].set(trd)
    s = jnp.zeros_like(st.s)
    if d > 1:
        s = s.at[:, 0, 1].set(shear).at[:, 1, 0].set(shear)
    v = jnp.zeros_like(st.v).at[:, 0].set(rate * g.X[:, 0])
    m = g.mask
    return dataclasses.replace(st, p=jnp.full(n, p, st.p.dtype), d=dd, s=s, v=v,
                               D=jnp.where(m, D, 0.0).astype(st.D.dtype),
                               flag=jnp.where(m, flag, 0.0).astype(st.flag.dtype))


def _target(sim):
    """``[N, K]`` bool: bonds that may take damage (the target's) — the others must stay 0."""
    return np.asarray(sim.geom.mask) & (np.asarray(sim.geom.damage_region) > 0)


def test_initiation_thesis_includes_shear():
    """2-D, uniform σ = −p I + τ (e_x e_y + e_y e_x) with tension −p = Σ/2
    and τ = Σ: per bond, ``normal`` flags when n·σ·n > Σ, ``thesis`` when
    |σn| sign(σn·n) > Σ, with T_ij = (T_i + T_j)/2 and T_j from −n (theory §5);
    a partner across a symmetry plane is a mirror ghost, whose stress is
    reflected (τ → −τ).  Along x the normal traction is Σ/2 (no flag) but
    |σn| = 1.118 Σ (thesis flags); along the diagonal both are 1.5 Σ.  Flags
    equal the numpy prediction bond by bond, and the two sets differ."""
    flags = {}
    for mode in ("normal", "thesis"):
        sim = _build(2, model="linear", initiation=mode)
        _, flag, _ = _damage_step(sim, _loaded(sim, p=-0.5 * SIGMA, shear=SIGMA))
        g = sim.geom
        n = np.asarray(g.dX) / np.linalg.norm(np.where(np.asarray(g.mask)[..., None], np.asarray(g.dX), 1.0),
                                               axis=-1, keepdims=True)
        sig = np.array([[0.5 * SIGMA, SIGMA], [SIGMA, 0.5 * SIGMA]])
        sgn = np.asarray(g.nbr_sign)  # [N, K, d] reflection of the partner
        sig_j = sig[None, None] * sgn[..., :, None] * sgn[..., None, :]

        def t(sn, nn):
            if mode == "normal":
                return np.sum(sn * nn, -1)
            return np.linalg.norm(sn, axis=-1) * np.sign(np.sum(sn * nn, -1))
        T = 0.5 * (t(n @ sig.T, n) + t(np.einsum("nkab,nkb->nka", sig_j, -n), -n))
        tgt = _target(sim)
        np.testing.assert_array_equal(flag[tgt] == 1.0, T[tgt] > SIGMA)
        assert np.all(flag[~tgt] == 0.0)
        flags[mode] = flag[tgt] == 1.0
    along_x_only_thesis = flags["thesis"] & ~flags["normal"]
    assert along_x_only_thesis.any() and not (flags["normal"] & ~flags["thesis"]).any()


def test_constant_area_cochran_banner_thesis_one_step():
    """``area = constant`` (A = damage.constant_area = 0.5 cm², theory §5
    [§8.4.2.2]): thesis law, flagged bond, ΔD = (dV/A / D_crit)^{2/3},
    dV = Δt/2 (V_i + V_j) tr d with V = V0 (J = 1); 1e-12 relative."""
    sim = _build(1, model="cochran-banner-thesis", area="constant", constant_area="0.5 cm^2")
    trd = 0.05
    D, _, _ = _damage_step(sim, _loaded(sim, p=-2 * SIGMA, trd=trd))
    g, tgt = sim.geom, _target(sim)
    V0 = np.asarray(g.V0)
    dV = 0.5 * float(sim.params.dt) * (V0[: sim.static.n, None] + V0[np.asarray(g.nbr)]) * trd
    expect = (dV / 0.5 / 0.007) ** (2 / 3)
    np.testing.assert_allclose(D[tgt], expect[tgt], rtol=1e-12)
    assert np.all(D[~tgt] == 0.0) and 0 < D[tgt].max() < 1


@pytest.fixture(scope="module")
def stretched():
    """Per law: (sim, D after one step) of the target stretched at ε̇ = 0.01/µs
    (x-velocity ε̇ X), flagged by a tension 2Σ, constant area 0.01 cm²
    (mod-b reads no area: setting one for it is refused)."""
    out = {}
    for law, D0 in (("mod-a", 0.0), ("mod-b", 0.0), ("cochran-banner-total", 0.1)):
        area = {} if law == "mod-b" else dict(area="constant", constant_area="0.01 cm^2")
        sim = _build(1, model=law, **area)
        out[law] = (sim, _damage_step(sim, _loaded(sim, p=-2 * SIGMA, trd=0.01, rate=0.01, D=D0))[0], D0)
    return out


def _stretch(sim, rate=0.01):
    """Bond length now (reference, u = 0) and one step earlier,
    l^{n-1} = |ΔX − Δt ΔV| = l (1 − ε̇ Δt) (theory §5, Modifications A/B)."""
    l = np.linalg.norm(np.asarray(sim.geom.dX), axis=-1)
    l = np.where(np.asarray(sim.geom.mask), l, 1.0)  # padding slots: any positive length
    return l, l * (1.0 - rate * float(sim.params.dt))


def test_mod_a_one_step(stretched):
    """Modification A [§8.4.1.4]: dV = ½(V_i + V_j) max(0, (lⁿ − lⁿ⁻¹)/lⁿ⁻¹),
    ΔD = (dV/A / D_crit)^{2/3}; A = 0.01 cm², 1e-10 relative (lⁿ⁻¹ is
    rebuilt from x − Δt v in the code: round-off of a difference of lengths)."""
    sim, D, _ = stretched["mod-a"]
    g, tgt = sim.geom, _target(sim)
    l, lp = _stretch(sim)
    V0 = np.asarray(g.V0)
    dV = 0.5 * (V0[: sim.static.n, None] + V0[np.asarray(g.nbr)]) * (l - lp) / lp
    np.testing.assert_allclose(D[tgt], ((dV / 0.01 / 0.007) ** (2 / 3))[tgt], rtol=1e-10)
    assert np.all(D[~tgt] == 0.0)


def test_mod_b_one_step_and_compression(stretched):
    """Modification B [§8.4.1.4]: ΔD = (max(0, lⁿ − lⁿ⁻¹)/D_crit)^{2/3}, no
    area (1e-10 relative); a shortening bond (ε̇ < 0) takes no damage."""
    sim, D, _ = stretched["mod-b"]
    tgt = _target(sim)
    l, lp = _stretch(sim)
    np.testing.assert_allclose(D[tgt], (((l - lp) / 0.007) ** (2 / 3))[tgt], rtol=1e-10)
    Dc = _damage_step(sim, _loaded(sim, p=-2 * SIGMA, rate=-0.01))[0]
    assert np.all(Dc == 0.0)


def test_cochran_banner_total_one_step(stretched):
    """"Total damage" form [§8.4.1.3]: D^{n+1} = (Dⁿ + D_CB/D_crit)^{2/3},
    D_CB = dV/A, dV = Δt/2 (V_i + V_j) tr d; from Dⁿ = 0.1 (1e-12 relative);
    D never decreases (here it rises: (0.1 + x)^{2/3} > 0.1)."""
    sim, D, D0 = stretched["cochran-banner-total"]
    g, tgt = sim.geom, _target(sim)
    V0 = np.asarray(g.V0)
    dV = 0.5 * float(sim.params.dt) * (V0[: sim.static.n, None] + V0[np.asarray(g.nbr)]) * 0.01
    expect = (D0 + dV / 0.01 / 0.007) ** (2 / 3)
    np.testing.assert_allclose(D[tgt], expect[tgt], rtol=1e-12)
    assert np.all(D[tgt] > D0)


def _pair_max(D, g):
    return np.maximum(D, D[np.asarray(g.partner_row), np.asarray(g.partner_slot)]) * np.asarray(g.mask)


def test_break_maximum_per_side():
    """Maximum Damage [§8.4.1.2]: every bond on one side of a particle (sign
    of n·x̂) takes that side's largest D, then the copies take the pair max.
    One bond (both copies) of a target particle at D = 0.6, no load (so no
    growth): the numpy rule applied by hand gives every bond's D exactly."""
    sim = _build(1, model="linear", **{"break": "maximum"})
    g = sim.geom
    tgt = _target(sim)
    i = int(np.nonzero(tgt.any(1))[0][10])
    k = int(np.nonzero(tgt[i] & (np.asarray(g.dX)[i, :, 0] > 0))[0][0])
    D0 = np.zeros(tgt.shape)
    D0[i, k] = 0.6
    D0 = _pair_max(D0, g)
    D, _, _ = _damage_step(sim, _loaded(sim, D=jnp.asarray(D0)))
    side = np.asarray(g.dX)[..., 0] > 0
    m = np.asarray(g.mask)
    mx_pos = np.max(np.where(side & m, D0, 0.0), axis=1, keepdims=True)
    mx_neg = np.max(np.where(~side & m, D0, 0.0), axis=1, keepdims=True)
    expect = _pair_max(np.where(m, np.where(side, mx_pos, mx_neg), 0.0), g)
    np.testing.assert_array_equal(D, expect)
    # by hand: particle i's + side and its +1 neighbour's − side are at 0.6
    assert np.all(D[i][side[i] & m[i]] == 0.6) and np.all(D[i][~side[i] & m[i]] == 0.0)
    assert 0 < np.sum(D == 0.6) < np.sum(m)


@pytest.mark.parametrize("theta,within", [(40.0, 20.0), (180.0, 90.0)])
def test_break_angular_cone(theta, within):
    """Angular criterion [§8.4.2.3], 2-D: a particle whose bond along +x is
    broken (D = 1, both copies) also breaks every bond within θ_D/2 of it
    (cos θ ≥ cos(θ_D/2)); each particle applies the rule once to the bonds
    broken at the start of the step, then the copies take the pair max.
    θ_D = 40°: the bonds at 0° break, the one at atan(1/2) = 26.6° does not;
    θ_D = 180°: every bond with n·x̂ > 0 breaks and none with n·x̂ < 0 (the
    bonds at exactly 90° sit on the boundary, where cos(π/2) = 6e-17 in
    float64 decides, and are not asserted)."""
    sim = _build(2, model="linear", theta=theta, **{"break": "angular"})
    g = sim.geom
    tgt, m = _target(sim), np.asarray(g.mask)
    dX = np.asarray(g.dX)
    nrm = dX / np.linalg.norm(np.where(m[..., None], dX, 1.0), axis=-1, keepdims=True)
    # a target particle in the middle of the bar with a real +x neighbour
    X = np.asarray(g.X)
    xs = X[: sim.static.n, 0]
    cand = np.nonzero(tgt.any(1) & (np.abs(xs - np.median(xs[tgt.any(1)])) < 0.011))[0]
    i = int(cand[0])
    k = int(np.nonzero(m[i] & (np.abs(nrm[i, :, 1]) < 1e-12) & (nrm[i, :, 0] > 0))[0][0])
    D0 = np.zeros(m.shape)
    D0[i, k] = 1.0
    D0 = _pair_max(D0, g)
    D, _, _ = _damage_step(sim, _loaded(sim, D=jnp.asarray(D0)))
    # numpy rule
    b = (D0 >= 1.0) & m
    cos = np.einsum("nka,nja->nkj", nrm, nrm)
    hit = np.any((cos >= np.cos(np.radians(0.5 * theta))) & b[:, None, :], axis=-1)
    expect = _pair_max(np.where(hit & m, 1.0, D0), g)
    ang = np.degrees(np.arctan2(nrm[i, :, 1], nrm[i, :, 0]))
    off_90 = np.abs(np.abs(ang) - 90.0) > 1e-9
    np.testing.assert_array_equal(D[i][m[i] & off_90], expect[i][m[i] & off_90])
    broke = m[i] & off_90 & (D[i] >= 1.0)
    kept = m[i] & off_90 & (D[i] < 1.0)
    assert np.all(np.abs(ang[broke]) < within) and np.all(np.abs(ang[kept]) > within)
    if theta == 40.0:
        assert set(np.round(np.abs(ang[broke]), 6)) == {0.0}  # bonds to x ± Δx, ± 2Δx (same row)
        assert np.any(np.abs(np.abs(ang[kept]) - np.degrees(np.arctan(0.5))) < 1e-6)
    else:
        assert np.all(nrm[i, broke, 0] > 0) and np.all(nrm[i, kept, 0] < 0) and kept.any()


def test_initiation_mean_stress_ignores_deviator():
    """``damage.initiation = mean``: T_i = −p_i, so T_ij = −(p_i + p_j)/2
    (theory §5 with the mean stress as the end traction), whatever the bond's
    direction and the deviatoric stress.  2-D: with shear τ = 2Σ and
    tension −p = 0.9 Σ no bond flags (``normal`` flags the diagonals at
    2.9 Σ); with a pressure varying along x from −0.5 Σ to −1.5 Σ the flags
    equal ``−(p_i + p_j)/2 > Σ`` bond by bond (the partner's p through the
    ghost map), and some bonds flag and some do not."""
    sim = _build(2, model="linear", initiation="mean")
    tgt = _target(sim)
    _, flag, _ = _damage_step(sim, _loaded(sim, p=-0.9 * SIGMA, shear=2 * SIGMA))
    assert np.all(flag == 0.0)
    sim_n = _build(2, model="linear", initiation="normal")
    _, flag_n, _ = _damage_step(sim_n, _loaded(sim_n, p=-0.9 * SIGMA, shear=2 * SIGMA))
    assert (flag_n[tgt] == 1.0).any()

    st = _loaded(sim)
    X = np.asarray(sim.geom.X)[:, 0]
    p = -SIGMA * (0.5 + (X - X.min()) / (X.max() - X.min()))
    st = dataclasses.replace(st, p=jnp.asarray(p, st.p.dtype))
    _, flag, _ = _damage_step(sim, st)
    g = sim.geom
    src = np.concatenate([np.arange(len(p)), np.asarray(g.ghost_src)])
    pj = p[src][np.asarray(g.nbr)]
    T = -0.5 * (p[:, None] + pj)
    np.testing.assert_array_equal(flag[tgt] == 1.0, T[tgt] > SIGMA)
    assert (flag[tgt] == 1.0).any() and (flag[tgt] == 0.0).any()
    assert np.all(flag[~tgt] == 0.0)


def test_initiation_mean_refuses_nonlocal_traction():
    """``mean`` takes each end's own pressure; with the nonlocal stress
    average it would have no stress tensor to average: a clear config error."""
    from jaxsph.config import ConfigError
    with pytest.raises(ConfigError, match="nonlocal_traction"):
        _build(1, initiation="mean", nonlocal_traction=True)
