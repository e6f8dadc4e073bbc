"""No strength (fluids, detonation products).
"""

from __future__ import annotations

import jax.numpy as jnp

from .base import AbstractStrength

__all__ = ["Fluid"]


class Fluid(AbstractStrength):
    """No strength: ``G = 0``, ``σ_y = 0`` (deviatoric stress stays zero)."""

    def shear_modulus(self, pt):
        return jnp.zeros_like(pt.eps_p)

    def flow_stress(self, pt):
        return jnp.zeros_like(pt.eps_p)
