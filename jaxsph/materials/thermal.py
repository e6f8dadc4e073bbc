"""Temperature as particle state: plastic work, shock heating, isentropic
compression (theory §4 "Adiabatic temperature").

A material with a :class:`Thermal` block carries ``State.history["temperature"]``
(K).  Each step, after the radial return and the energy equation,

    T¹ = T + (χ w_p + w_q) / (ρ0 c_p) - T Γ(J) ΔJ / J

per particle, with (all per unit **reference** volume, Mbar)

- ``w_p = J σ_eq Δε_p`` the plastic work of the step (σ_eq the returned von
  Mises stress), of which the Taylor–Quinney fraction ``χ`` becomes heat
  (theory §4: ``Ṫ = χ σ_eq ε̇_p / (ρ C_p)``);
- ``w_q = -q ΔJ ≥ 0`` the work of the bulk viscosity: the entropy a shock
  makes (the part of the EOS energy that is not recovered on release);
- ``-T Γ ΔJ / J`` the reversible, isentropic temperature change of
  ``dT/T = -Γ dV/V``, with the Grüneisen parameter of the EOS itself,
  ``Γ = J ∂p/∂E = J B(J)`` (every EOS here is ``p = A(J) + B(J) E``).

So the internal energy ``E`` and the temperature are two views of one
energy equation: plastic and viscous heating enter both, and ``E``
additionally stores the cold (elastic) compression energy that does not
heat.  Units: K, Mbar·cm³/(g·K) for ``c_p`` (1 J/(kg·K) = 1e-8).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["Thermal", "plastic_work"]


class Thermal(eqx.Module):
    """Initial temperature ``T0`` (K), specific heat ``cp``
    (Mbar·cm³/(g·K)) and Taylor–Quinney fraction ``chi``."""

    T0: jax.Array
    cp: jax.Array
    chi: jax.Array

    def initial(self, n, dtype):
        return jnp.full(n, self.T0, dtype)

    def advance(self, T, w_p, w_q, gamma, dJ, J, rho0):
        """Temperature after a step (see the module docstring); ``[N]`` each."""
        heat = (self.chi * w_p + w_q) / (rho0 * self.cp)
        return T * (1.0 - gamma * dJ / J) + heat


def plastic_work(J, seq, dep):
    """Plastic work per reference volume ``J σ_eq Δε_p`` (Mbar)."""
    return J * seq * dep
