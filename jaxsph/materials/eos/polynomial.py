"""DYNA3D EOS 1: ``p = C0 + C1 μ + C2 μ² + C3 μ³ + (C4 + C5 μ + C6 μ²) E``.
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractEOS

__all__ = ["LinearPolynomial"]


class LinearPolynomial(AbstractEOS):
    """DYNA3D EOS 1: ``p = C0 + C1 μ + C2 μ² + C3 μ³ + (C4 + C5 μ + C6 μ²) E``.

    ``C2 μ²`` is applied in compression only (as in DYNA3D).
    """

    PARAMS: ClassVar[dict] = {"K": ("GPa", "stress", 'bulk modulus of the "linear" EOS (C1); p = K mu')}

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

    @classmethod
    def from_config(cls, q, rho0, name):
        """The config's "linear" EOS: ``p = K μ`` (C1 = K, the rest 0)."""
        if float(q("K")) <= 0:
            raise ValueError(f"materials.{name}.K = {float(q('K')) * 100:g} GPa: bulk modulus must be positive")
        z = jnp.zeros_like(q("K"))
        return cls(C0=z, C1=q("K"), C2=z, C3=z, C4=z, C5=z, C6=z)

    def reference_bulk_modulus(self):
        return self.C1
