"""Architecture (issue #10): a new model is one class plus one registry
entry, per-material history rides in ``State.history``, and every damage
choice of the registry builds and runs through the same step."""

from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import api, builder, materials
from jaxsph.builder import Body
from jaxsph.materials import library
from jaxsph.materials.strength.base import AbstractStrength
from jaxsph.time.driver import run


class _HeatedPerfectPlastic(AbstractStrength):
    """Test model: perfect plasticity ``σ_y = Y`` with a temperature that
    rises by the plastic work, ``ΔT = Y Δε_p / C_v`` (``C_v = ρ c_p``, Mbar/K)."""

    history: ClassVar[tuple] = ("temperature",)
    PARAMS: ClassVar[dict] = {"G": ("GPa", "stress", "shear modulus"), "Y": ("MPa", "stress", "flow stress"),
                              "Cv": ("GPa", "stress", "heat capacity per volume, per K")}
    G: jax.Array
    Y: jax.Array
    Cv: jax.Array

    def shear_modulus(self, pt):
        return jnp.broadcast_to(self.G, pt.eps_p.shape)

    def flow_stress(self, pt):
        return jnp.broadcast_to(self.Y, pt.eps_p.shape)

    def initial_history(self, name, n, dtype):
        return jnp.full(n, 300.0, dtype)

    def advance_history(self, pt, dep, s_new, dt):
        return {"temperature": pt.history["temperature"] + self.Y * dep / self.Cv}


def test_a_new_strength_model_is_one_class_and_one_registry_entry(monkeypatch):
    """The toy model enters through ``STRENGTH_MODELS`` alone (its keys come
    from its ``PARAMS``); a 1-D copper bar driven into a wall at 100 m/s
    flows plastically, and the temperature each particle carries equals
    300 K + Y ε_p / C_v — the plastic work of a constant flow stress, exact
    to round-off (1e-9 relative)."""
    monkeypatch.setitem(library.STRENGTH_MODELS, "heated-perfect-plastic", _HeatedPerfectPlastic)
    cfg = dict(library.LIBRARY["ofhc_copper"], strength="heated-perfect-plastic", Y=150.0, Cv=3.45e-3)
    mat = materials.make_material("cu", cfg)
    assert isinstance(mat.strength, _HeatedPerfectPlastic)
    dx = 0.01
    X = builder.lattice_block([0.0], [0.2], dx, 1)
    sim = builder.assemble([Body("bar", X, dx, 0, (-0.01,))], (mat,), dim=1, walls=[([0.0], [1.0])])
    assert set(sim.state.history) == {"temperature"}
    res = run(sim, 1.0, 0.1)
    st = res.sim.carry.state
    eps_p = np.asarray(st.eps_p)
    assert eps_p.max() > 1e-3  # it did flow
    expect = 300.0 + float(mat.strength.Y) * eps_p / float(mat.strength.Cv)
    np.testing.assert_allclose(np.asarray(st.history["temperature"]), expect, rtol=1e-9)


@pytest.mark.parametrize("choices", [
    dict(damage__model="mod-a", damage__initiation="thesis", damage__break="maximum", damage__softening="stress"),
    dict(damage__model="mod-b", damage__break="angular", damage__theta=40.0, damage__softening="reference",
         damage__growth="traction"),
    dict(damage__model="cochran-banner-total", damage__area="interaction", damage__break="bond-break-3"),
    dict(damage__model="cochran-banner", damage__volume="particles", damage__smooth=True, damage__width=0.05,
         contact__rest_length="at-damage"),
])
def test_every_damage_choice_runs_and_conserves_momentum(choices):
    """Each registry choice builds into the same step: a coarse 1-D Panov
    shot (0.5 mm) to 7 µs spalls (some bond fully or partly damaged) and
    conserves linear momentum to round-off (1e-12 of the flyer's), with or
    without damage (theory §2: the pair force is antisymmetric)."""
    cfg = api.config_for("panov", sph__spacing="0.5 mm", run__t_end=7.0, run__output_dt=0.1, **choices)
    r = api.simulate(cfg)
    D = np.asarray(r.sim.carry.state.D)
    assert D.max() > 0.05
    p0 = r.momentum[0, 0]
    assert np.max(np.abs(r.momentum[:, 0] - p0)) < 1e-12 * abs(p0)
