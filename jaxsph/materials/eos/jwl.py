"""Jones–Wilkins–Lee EOS for detonation products (thesis §4.7.2).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .base import AbstractEOS, eos_bulk_modulus

__all__ = ["JWL"]


class JWL(AbstractEOS):
    """Jones–Wilkins–Lee EOS for detonation products (thesis §4.7.2).

    ``p = A(1 - ω/(R1 V)) e^{-R1 V} + B(1 - ω/(R2 V)) e^{-R2 V} + ω E / V``.
    """

    A: jax.Array
    B: jax.Array
    R1: jax.Array
    R2: jax.Array
    omega: jax.Array
    E0: jax.Array  # initial energy per reference volume (Mbar)

    def coefficients(self, J):
        V = J
        a = self.A * (1.0 - self.omega / (self.R1 * V)) * jnp.exp(-self.R1 * V) + self.B * (
            1.0 - self.omega / (self.R2 * V)
        ) * jnp.exp(-self.R2 * V)
        return a, self.omega / V

    def reference_bulk_modulus(self):
        one = jnp.ones_like(self.A)
        return eos_bulk_modulus(self, one, self.E0, self.pressure(one, self.E0))
