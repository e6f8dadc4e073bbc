"""DYNA3D EOS 1: ``p = C0 + C1 μ + C2 μ² + C3 μ³ + (C4 + C5 μ + C6 μ²) E``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .base import AbstractEOS

__all__ = ["LinearPolynomial"]


class LinearPolynomial(AbstractEOS):
    """DYNA3D EOS 1: ``p = C0 + C1 μ + C2 μ² + C3 μ³ + (C4 + C5 μ + C6 μ²) E``.

    ``C2 μ²`` is applied in compression only (as in DYNA3D).
    """

    C0: jax.Array
    C1: jax.Array
    C2: jax.Array
    C3: jax.Array
    C4: jax.Array
    C5: jax.Array
    C6: jax.Array

    def coefficients(self, J):
        mu = 1.0 / J - 1.0
        A = self.C0 + self.C1 * mu + self.C2 * jnp.maximum(mu, 0.0) ** 2 + self.C3 * mu**3
        B = self.C4 + self.C5 * mu + self.C6 * mu**2
        return A, B

    def reference_bulk_modulus(self):
        return self.C1
