"""Every EOS reachable from a config (Mie–Grüneisen, linear, JWL, ideal gas):
pressure and isentropic sound speed ``c² = K_s/ρ`` (``eos_bulk_modulus``)
at compressed, stretched and energetic states against hand values computed
here in numpy from the theory §4 / DYNA3D formulas; the Chapman–Jouguet state
of the Comp B and TNT JWL sets; bodies of JWL / ideal-gas material start with
E = E0."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import api, materials
from jaxsph.materials.eos import JWL, IdealGas, LinearPolynomial, MieGruneisen, eos_bulk_modulus
from jaxsph.materials.library import LIBRARY

# theory §8 (thesis §6.2): P_CJ Mbar, D cm/µs, rho0 g/cc
CJ = {"comp_b": dict(rho0=1.717, P_CJ=0.295, D=0.798), "tnt": dict(rho0=1.630, P_CJ=0.210, D=0.693)}


def _eos(name, **over):
    """The EOS of library entry ``name`` (documented units), keys overridden."""
    return materials.make_material(name, {**LIBRARY[name], **over}).eos


def _p_K_c(eos, rho0, J, E):
    """jaxsph's pressure, K_s and c = sqrt(K_s/ρ) at (J, E)."""
    J, E = jnp.asarray(J), jnp.asarray(E)
    p = eos.pressure(J, E)
    K = eos_bulk_modulus(eos, J, E, p)
    return float(p), float(K), float(jnp.sqrt(K / (rho0 / J)))


def _K_hand(p_of, J, E, h=1e-6):
    """K_s = -J dp/dJ|_s by central differences of the numpy formula, with
    dE = -p dJ along the isentrope (E per reference volume):
    dp/dJ|_s = ∂p/∂J|_E - p ∂p/∂E."""
    p = p_of(J, E)
    dpdJ = (p_of(J + h, E) - p_of(J - h, E)) / (2 * h)
    dpdE = (p_of(J, E + h) - p_of(J, E - h)) / (2 * h)
    return -J * (dpdJ - p * dpdE)


# ---- Mie–Grüneisen (DYNA3D EOS 4, theory §4) ----------------------------------

def _gruneisen_hand(rho0, C, S1, S2, S3, g0, a):
    def p(J, E):
        mu = 1.0 / J - 1.0
        if mu > 0:
            num = rho0 * C**2 * mu * (1 + (1 - g0 / 2) * mu - a / 2 * mu**2)
            den = 1 - (S1 - 1) * mu - S2 * mu**2 / (mu + 1) - S3 * mu**3 / (mu + 1) ** 2
            return num / den**2 + (g0 + a * mu) * E
        return rho0 * C**2 * mu + (g0 + a * mu) * E
    return p


@pytest.mark.parametrize("name", ["ofhc_copper", "pmma", "aluminium"])
def test_gruneisen_pressure_and_sound_speed(name):
    """Library Grüneisen sets (C in m/s -> cm/µs): at μ = 0, E = 0 p = 0 and
    c = C exactly (1e-12); at compression J = 0.85 and 0.95, tension J = 1.05,
    each with E = 0 and E = 0.01 Mbar, p = formula (1e-12 rel) and K_s = -J
    dp/dJ|_s from central differences of the numpy formula (1e-7 rel: the
    difference step h = 1e-6 leaves an O(h²) error; tension and the
    compression branch are checked each side of μ = 0)."""
    e = LIBRARY[name]
    rho0, C = e["rho0"], e["C"] * 1e-4  # m/s -> cm/µs
    eos = _eos(name)
    assert isinstance(eos, MieGruneisen)
    hand = _gruneisen_hand(rho0, C, e["S1"], e["S2"], e["S3"], e["gamma0"], e["a"])
    p, K, c = _p_K_c(eos, rho0, 1.0, 0.0)
    assert p == 0.0 and c == pytest.approx(C, rel=1e-12) and K == pytest.approx(rho0 * C**2, rel=1e-12)
    for J in (0.85, 0.95, 1.05):
        for E in (0.0, 0.01):
            p, K, c = _p_K_c(eos, rho0, J, E)
            assert p == pytest.approx(hand(J, E), rel=1e-12, abs=1e-15)
            assert K == pytest.approx(_K_hand(hand, J, E), rel=1e-7)
            assert c == pytest.approx(np.sqrt(_K_hand(hand, J, E) * J / rho0), rel=1e-7)


# ---- linear polynomial (DYNA3D EOS 1 with C1 = K) ---------------------------

def test_linear_polynomial_pressure_and_sound_speed():
    """``eos = linear``, K = 100 GPa on PMMA's ρ0: p = K μ (1e-14 rel), and
    since K_s = -J dp/dJ = K/J and ρ = ρ0/J, c² = K/ρ0 at every state (the
    Swegle test's fluid): J = 0.9, 1, 1.1 (1e-12 rel)."""
    eos = _eos("pmma", eos="linear", K=100.0)
    assert isinstance(eos, LinearPolynomial)
    rho0, K = LIBRARY["pmma"]["rho0"], 1.0  # 100 GPa = 1 Mbar
    for J in (0.9, 1.0, 1.1):
        p, Ks, c = _p_K_c(eos, rho0, J, 0.0)
        assert p == pytest.approx(K * (1 / J - 1), rel=1e-14, abs=1e-16)
        assert Ks == pytest.approx(K / J, rel=1e-12)
        assert c == pytest.approx(np.sqrt(K / rho0), rel=1e-12)


# ---- JWL (thesis §4.7.2) -----------------------------------------------------

def _jwl_hand(name):
    e = LIBRARY[name]
    A, B, R1, R2, w = e["jwl_A"] / 100, e["jwl_B"] / 100, e["jwl_R1"], e["jwl_R2"], e["jwl_omega"]  # GPa -> Mbar

    def p(V, E):
        return (A * (1 - w / (R1 * V)) * np.exp(-R1 * V) + B * (1 - w / (R2 * V)) * np.exp(-R2 * V)
                + w * E / V)
    return p, e["E0"] / 100


@pytest.mark.parametrize("name", ["comp_b", "tnt"])
def test_jwl_pressure_and_sound_speed(name):
    """JWL from the library (A, B, E0 in GPa -> Mbar) at V = 0.6, 1, 2.5 and
    E = E0, 2 E0: p = formula (1e-12 rel), K_s = central differences of the
    formula along the isentrope (1e-7 rel)."""
    hand, E0 = _jwl_hand(name)
    eos = _eos(name)
    assert isinstance(eos, JWL)
    for V in (0.6, 1.0, 2.5):
        for E in (E0, 2 * E0):
            p, K, _ = _p_K_c(eos, LIBRARY[name]["rho0"], V, E)
            assert p == pytest.approx(hand(V, E), rel=1e-12)
            assert K == pytest.approx(_K_hand(hand, V, E), rel=1e-7)


@pytest.mark.parametrize("name", ["comp_b", "tnt"])
def test_jwl_chapman_jouguet_state(name):
    """The CJ point of the published D and P_CJ (theory §8, thesis §6.2; the
    thesis' sets; a secondary listing of Dobratz & Crawford's LLNL
    Explosives Handbook (1985) has the same Comp B A, B, R1, R2, E0 with
    ω = 0.35, which misses P_CJ by +1.6e-3 — outside the tolerance below, so
    ω = 0.34 is the set consistent with its CJ point): V_CJ = 1 − P_CJ/(ρ0 D²) on the Rayleigh line and the
    Hugoniot energy E_CJ = E0 + P_CJ (1 − V_CJ)/2 (per reference volume).

    - p_JWL(V_CJ, E_CJ) = P_CJ within 1e-3 relative.  Measured: Comp B
      −3.5e-5, TNT −1.8e-4.  1e-3 is below half a unit of P_CJ's last
      published digit (1.7e-3 / 2.4e-3), so it tests that the set is fitted
      to its own CJ point, not merely the rounding.
    - The CJ sound speed: there the isentrope is tangent to the Rayleigh
      line, so c_CJ = D − u_CJ = D V_CJ; jaxsph's c = sqrt(K_s/ρ_CJ) from
      ``eos_bulk_modulus`` matches within 1e-3 relative (measured: Comp B
      −1.6e-5, TNT −1.9e-4), which checks the AD sound speed at a state
      far from the reference one."""
    c = CJ[name]
    V = 1.0 - c["P_CJ"] / (c["rho0"] * c["D"] ** 2)
    E0 = LIBRARY[name]["E0"] / 100
    E = E0 + 0.5 * c["P_CJ"] * (1.0 - V)
    p, K, snd = _p_K_c(_eos(name), c["rho0"], V, E)
    assert p == pytest.approx(c["P_CJ"], rel=1e-3)
    assert snd == pytest.approx(c["D"] * V, rel=1e-3)


# ---- ideal gas ---------------------------------------------------------------

def test_ideal_gas_pressure_and_sound_speed():
    """``eos = ideal-gas`` (γ = 5/3, E0 = 1 GPa): p = (γ − 1) E / J (1e-14)
    and c² = γ p / ρ (1e-12) at J = 0.5, 1, 3 and E = 0.01, 0.05 Mbar."""
    eos = _eos("comp_b", eos="ideal-gas", gas_gamma=5 / 3, E0=1.0)
    assert isinstance(eos, IdealGas)
    rho0, g = LIBRARY["comp_b"]["rho0"], 5 / 3
    for J in (0.5, 1.0, 3.0):
        for E in (0.01, 0.05):
            p, K, c = _p_K_c(eos, rho0, J, E)
            assert p == pytest.approx((g - 1) * E / J, rel=1e-14)
            assert c**2 == pytest.approx(g * p / (rho0 / J), rel=1e-12)


# ---- initial energy ------------------------------------------------------------

def _built(**sets):
    cfg = api.config_for("panov", sph__spacing="0.2 mm", damage__model="none", **sets)
    sim = api.build(cfg)
    return sim, {sim.params.materials[mi].name: (a, b) for a, b, mi in sim.static.body_slices}


def test_jwl_and_ideal_gas_bodies_start_with_E0():
    """A body whose material is JWL (Comp B constants) or an ideal gas starts
    with E = E0 and p = p(J = 1, E0) (exact, the EOS's own value), and the
    recorded initial energy includes Σ V0 E0; the copper bodies (Grüneisen,
    E0 = 0) start at E = p = 0 exactly.  The default Panov build is all
    zeros, as before."""
    cb = LIBRARY["comp_b"]
    jwl = {f"materials__pmma__{k}": cb[k] for k in ("jwl_A", "jwl_B", "jwl_R1", "jwl_R2", "jwl_omega", "E0")}
    for sets, E0 in ((dict(materials__pmma__eos="jwl", materials__pmma__strength="fluid",
                           materials__pmma__rho0=cb["rho0"], **jwl), cb["E0"] / 100),
                     (dict(materials__pmma__eos="ideal-gas", materials__pmma__gas_gamma=1.4,
                           materials__pmma__E0=2.0), 0.02)):
        sim, sl = _built(**sets)
        st, (a, b) = sim.state, sl["pmma"]
        eos = next(m.eos for m in sim.params.materials if m.name == "pmma")
        p0 = float(eos.pressure(jnp.asarray(1.0), jnp.asarray(E0)))
        assert p0 > 0
        np.testing.assert_array_equal(np.asarray(st.E[a:b]), E0)
        np.testing.assert_allclose(np.asarray(st.p[a:b]), p0, rtol=1e-15)
        assert not np.any(np.asarray(st.E[:a])) and not np.any(np.asarray(st.p[:a]))
        V0 = np.asarray(sim.geom.V0[a:b])
        ke = 0.5 * float(np.sum(np.asarray(sim.geom.mass)[:, None] * np.asarray(st.v) ** 2))
        assert sim.meta["initial_energy"] == pytest.approx(ke + E0 * V0.sum(), rel=1e-12)
    sim, _ = _built()
    assert not np.any(np.asarray(sim.state.E)) and not np.any(np.asarray(sim.state.p))
