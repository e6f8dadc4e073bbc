"""``p = (γ - 1) E / J`` (E per reference volume).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .base import AbstractEOS

__all__ = ["IdealGas"]


class IdealGas(AbstractEOS):
    """``p = (γ - 1) E / J`` (E per reference volume)."""

    gamma: jax.Array
    E0: jax.Array

    def coefficients(self, J):
        return jnp.zeros_like(J), (self.gamma - 1.0) / J

    def reference_bulk_modulus(self):
        return self.gamma * (self.gamma - 1.0) * self.E0
