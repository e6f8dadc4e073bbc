"""Isotropic elastic-plastic with linear hardening (thesis Tables 8.1-1/8.1-2).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .base import AbstractStrength

__all__ = ["ElasticPlastic"]


class ElasticPlastic(AbstractStrength):
    """Isotropic elastic-plastic with linear hardening: ``σ_y = σ0 + E_p ε_p``
    (the plate-impact model of thesis Tables 8.1-1/8.1-2)."""

    G: jax.Array
    sigma0: jax.Array
    Ep: jax.Array

    def shear_modulus(self, pt):
        return jnp.broadcast_to(self.G, jnp.shape(pt.eps_p))

    def flow_stress(self, pt):
        return self.sigma0 + self.Ep * pt.eps_p
