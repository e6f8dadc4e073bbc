"""The JWL and ideal-gas EOS, reached from a config (``materials.NAME.eos``):
pressures at a few states against hand values, and the Chapman–Jouguet state
of the Comp B JWL set (theory §8) against its published P_CJ and D."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import api, materials
from jaxsph.config import ConfigError
from jaxsph.materials.eos import JWL, IdealGas

# theory §8 (thesis §6.2), Mbar / g/cc / cm/µs
COMP_B = dict(rho0=1.717, P_CJ=0.295, D=0.798, E0=0.085, A=5.242, B=0.07678, R1=4.20, R2=1.10, omega=0.34)


def _material_from_config(name, **keys):
    """Build the Panov problem with ``materials.NAME.*`` set and return the
    built ``Material`` (params.materials, internal units)."""
    cfg = api.config_for("panov", sph__spacing="0.2 mm", damage__model="none")
    for k, v in keys.items():
        cfg = api.set_config(cfg, f"materials.{name}.{k}", v)
    sim = api.build(cfg)
    mats = {m.name: m for m in sim.params.materials}
    return mats[name]


def _jwl_hand(V, E, c=COMP_B):
    return (c["A"] * (1 - c["omega"] / (c["R1"] * V)) * np.exp(-c["R1"] * V)
            + c["B"] * (1 - c["omega"] / (c["R2"] * V)) * np.exp(-c["R2"] * V) + c["omega"] * E / V)


@pytest.fixture(scope="module")
def comp_b_from_config():
    c = COMP_B
    return _material_from_config(
        "pmma", eos="jwl", strength="fluid", rho0=c["rho0"], jwl_A=f"{c['A']} Mbar", jwl_B=f"{c['B']} Mbar",
        jwl_R1=c["R1"], jwl_R2=c["R2"], jwl_omega=c["omega"], E0=f"{c['E0']} Mbar")


def test_jwl_from_config_pressure_at_states(comp_b_from_config):
    """``materials.pmma.eos = jwl`` with the Comp B constants given in Mbar:
    the built EOS is JWL and its pressure at (V, E) = (1, E0), (0.5, 0.2),
    (2, 0.01) Mbar equals the theory §4 formula evaluated by hand (numpy, float64)
    to 1e-13 relative (round-off)."""
    eos = comp_b_from_config.eos
    assert isinstance(eos, JWL)
    assert float(eos.A) == pytest.approx(COMP_B["A"], rel=1e-15)  # Mbar: the unit was converted
    for V, E in ((1.0, COMP_B["E0"]), (0.5, 0.2), (2.0, 0.01)):
        p = float(eos.pressure(jnp.asarray(V), jnp.asarray(E)))
        assert p == pytest.approx(_jwl_hand(V, E), rel=1e-13)
    # library entry (documented units, GPa) gives the same EOS
    lib = materials.make_material("comp_b", materials.LIBRARY["comp_b"]).eos
    assert float(lib.pressure(jnp.asarray(0.7), jnp.asarray(0.1))) == pytest.approx(_jwl_hand(0.7, 0.1), rel=1e-13)


def test_jwl_comp_b_chapman_jouguet_state(comp_b_from_config):
    """CJ state of Comp B from the jaxsph JWL.  (1) On the Rayleigh line of
    the published D and P_CJ, V_CJ = 1 − P_CJ/(ρ0 D²) = 0.7302 and the
    Hugoniot energy E_CJ = E0 + P_CJ (1 − V_CJ)/2 (per reference volume):
    p_JWL(V_CJ, E_CJ) = P_CJ within 1e-4 relative (measured 3.5e-5; the
    constants are published to 3–4 digits).  (2) The CJ condition itself:
    the products' Hugoniot (p linear in E, so p_H(V) = (A + B E0)/(1 − B (1 −
    V)/2) with p = A + B E) is tangent to the Rayleigh line at the minimum of
    p_H/(1 − V) = ρ0 D²: that D is 0.798 cm/µs and that p is P_CJ, both within
    2e-4 relative (measured 1.9e-5 and 4.3e-5)."""
    c, eos = COMP_B, comp_b_from_config.eos
    V_cj = 1.0 - c["P_CJ"] / (c["rho0"] * c["D"] ** 2)
    E_cj = c["E0"] + 0.5 * c["P_CJ"] * (1.0 - V_cj)
    assert V_cj == pytest.approx(0.7302, abs=1e-4)
    p = float(eos.pressure(jnp.asarray(V_cj), jnp.asarray(E_cj)))
    assert p == pytest.approx(c["P_CJ"], rel=1e-4)
    V = jnp.linspace(0.6, 0.9, 300001)
    A, B = eos.coefficients(V)
    pH = (A + B * c["E0"]) / (1.0 - 0.5 * B * (1.0 - V))
    k = int(jnp.argmin(pH / (1.0 - V)))
    D = float(jnp.sqrt(pH[k] / (1.0 - V[k]) / c["rho0"]))
    assert D == pytest.approx(c["D"], rel=2e-4)
    assert float(pH[k]) == pytest.approx(c["P_CJ"], rel=2e-4)


def test_ideal_gas_from_config():
    """``eos = ideal-gas``: p = (γ − 1) E/V at a few states (hand values:
    γ = 1.4, E = 2.5 GPa = 0.025 Mbar at V = 0.5 gives 0.02 Mbar; at V = 2,
    0.005 Mbar) to 1e-14 relative; the reference bulk modulus is the ideal
    gas' adiabatic γ p0 = γ(γ − 1) E0 (closed form, 1e-14)."""
    m = _material_from_config("pmma", eos="ideal-gas", strength="fluid", gas_gamma=1.4, E0="2.5 GPa")
    eos = m.eos
    assert isinstance(eos, IdealGas)
    for V, E, p_hand in ((0.5, 0.025, 0.02), (2.0, 0.025, 0.005), (1.0, 0.01, 0.004)):
        assert float(eos.pressure(jnp.asarray(V), jnp.asarray(E))) == pytest.approx(p_hand, rel=1e-14)
    assert float(eos.reference_bulk_modulus()) == pytest.approx(1.4 * 0.4 * 0.025, rel=1e-14)


@pytest.mark.parametrize("keys,match", [
    (dict(eos="jwl", jwl_A=0.0), "JWL constants must be positive"),
    (dict(eos="ideal-gas", gas_gamma=1.0, E0=1.0), "γ > 1"),
    (dict(eos="ideal-gas", E0=0.0), "positive reference energy"),
])
def test_bad_eos_constants_refused(keys, match):
    """A JWL with a zero constant or an ideal gas with γ ≤ 1 or E0 = 0 is a
    one-line config error, not a NaN time step."""
    with pytest.raises(ConfigError, match=match):
        _material_from_config("pmma", **keys)
