"""Isotropic elastic-plastic with linear hardening (thesis Tables 8.1-1/8.1-2).
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractStrength

__all__ = ["ElasticPlastic"]


class ElasticPlastic(AbstractStrength):
    """Isotropic elastic-plastic with linear hardening: ``σ_y = σ0 + E_p ε_p``
    (the plate-impact model of thesis Tables 8.1-1/8.1-2)."""

    PARAMS: ClassVar[dict] = {
        "G": ("GPa", "stress", "shear modulus"),
        "sigma0": ("MPa", "stress", "initial yield stress"),
        "Ep": ("MPa", "stress", "linear plastic hardening modulus"),
    }

    G: jax.Array
    sigma0: jax.Array
    Ep: jax.Array

    @classmethod
    def from_config(cls, q, name):
        if float(q("G")) < 0 or float(q("sigma0")) < 0:
            raise ValueError(f"materials.{name}: G and sigma0 must be non-negative")
        return cls(G=q("G"), sigma0=q("sigma0"), Ep=q("Ep"))

    def shear_modulus(self, pt):
        return jnp.broadcast_to(self.G, jnp.shape(pt.eps_p))

    def flow_stress(self, pt):
        return self.sigma0 + self.Ep * pt.eps_p
