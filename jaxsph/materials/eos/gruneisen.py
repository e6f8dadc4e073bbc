"""Mie–Grüneisen EOS, DYNA3D EOS 4 form (thesis §4.8, theory §4).
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractEOS

__all__ = ["MieGruneisen"]


class MieGruneisen(AbstractEOS):
    """Mie–Grüneisen EOS, DYNA3D EOS 4 form (thesis §4.8, theory §4).

    ``μ = 1/J - 1``.  Compression (μ > 0)::

        p = ρ0 C² μ [1 + (1 - γ0/2) μ - (a/2) μ²]
            / [1 - (S1-1) μ - S2 μ²/(μ+1) - S3 μ³/(μ+1)²]²  + (γ0 + a μ) E

    tension (μ < 0): ``p = ρ0 C² μ + (γ0 + a μ) E``.
    """

    PARAMS: ClassVar[dict] = {
        "C": ("m/s", "velocity", "Grüneisen bulk sound speed"),
        "S1": ("", "dimensionless", "Grüneisen Us-up slope S1"),
        "S2": ("", "dimensionless", "Grüneisen S2"),
        "S3": ("", "dimensionless", "Grüneisen S3"),
        "gamma0": ("", "dimensionless", "Grüneisen gamma0"),
        "a": ("", "dimensionless", "Grüneisen volume correction a"),
    }

    rho0: jax.Array  # g/cm³
    C: jax.Array  # bulk sound speed, cm/µs
    S1: jax.Array
    S2: jax.Array
    S3: jax.Array
    gamma0: jax.Array
    a: jax.Array

    def coefficients(self, J):
        mu = 1.0 / J - 1.0
        rc2 = self.rho0 * self.C**2
        # Evaluate the compression branch at max(mu, 0) so that its gradient
        # stays finite where the tension branch is selected.
        mc = jnp.maximum(mu, 0.0)
        num = rc2 * mc * (1.0 + (1.0 - 0.5 * self.gamma0) * mc - 0.5 * self.a * mc**2)
        den = 1.0 - (self.S1 - 1.0) * mc - self.S2 * mc**2 / (mc + 1.0) - self.S3 * mc**3 / (mc + 1.0) ** 2
        A = jnp.where(mu > 0, num / den**2, rc2 * mu)
        B = self.gamma0 + self.a * mu
        return A, B

    @classmethod
    def from_config(cls, q, rho0, name):
        if float(q("C")) <= 0:
            raise ValueError(f"materials.{name}.C = {float(q('C')) * 1e4:g} m/s: sound speed must be positive")
        return cls(rho0=rho0, C=q("C"), S1=q("S1"), S2=q("S2"), S3=q("S3"), gamma0=q("gamma0"), a=q("a"))

    def reference_bulk_modulus(self):
        return self.rho0 * self.C**2
