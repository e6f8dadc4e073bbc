"""Jones–Wilkins–Lee EOS for detonation products (thesis §4.7.2).
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractEOS, eos_bulk_modulus

__all__ = ["JWL"]


class JWL(AbstractEOS):
    """Jones–Wilkins–Lee EOS for detonation products (thesis §4.7.2).

    ``p = A(1 - ω/(R1 V)) e^{-R1 V} + B(1 - ω/(R2 V)) e^{-R2 V} + ω E / V``.
    """

    PARAMS: ClassVar[dict] = {
        "jwl_A": ("GPa", "stress", "JWL A"),
        "jwl_B": ("GPa", "stress", "JWL B"),
        "jwl_R1": ("", "dimensionless", "JWL R1"),
        "jwl_R2": ("", "dimensionless", "JWL R2"),
        "jwl_omega": ("", "dimensionless", "JWL ω (also the Grüneisen-like coefficient of E/V)"),
        "E0": ("GPa", "stress", 'reference internal energy per reference volume of "jwl" / "ideal-gas": a body '
               'of this material starts with E = E0, which also sets the reference sound speed, hence Δt'),
        "det_velocity": ("m/s", "velocity", "explosive: detonation velocity D of the programmed burn (0 = not an "
                         "explosive; theory §4 Explosives)"),
        "p_cj": ("GPa", "stress", "explosive: Chapman–Jouguet pressure P_CJ (burn-fraction β = ρ0 D²/P_CJ)"),
    }

    A: jax.Array
    B: jax.Array
    R1: jax.Array
    R2: jax.Array
    omega: jax.Array
    E0: jax.Array  # initial energy per reference volume (Mbar)
    # programmed burn (theory §4; jaxsph/materials/explosive.py); 0 = not given
    D_cj: jax.Array | float = 0.0  # detonation velocity, cm/µs
    P_cj: jax.Array | float = 0.0  # CJ pressure, Mbar

    def coefficients(self, J):
        V = J
        a = self.A * (1.0 - self.omega / (self.R1 * V)) * jnp.exp(-self.R1 * V) + self.B * (
            1.0 - self.omega / (self.R2 * V)
        ) * jnp.exp(-self.R2 * V)
        return a, self.omega / V

    @classmethod
    def from_config(cls, q, rho0, name):
        for k in ("jwl_A", "jwl_B", "jwl_R1", "jwl_R2", "jwl_omega", "E0"):
            if not float(q(k)) > 0:
                raise ValueError(f"materials.{name}.{k}: the JWL constants must be positive")
        D, P = q("det_velocity"), q("p_cj")
        if (float(D) > 0) != (float(P) > 0) or float(D) < 0 or float(P) < 0:
            raise ValueError(f"materials.{name}: an explosive needs both det_velocity and p_cj positive "
                             "(or both 0: products without a programmed burn)")
        return cls(A=q("jwl_A"), B=q("jwl_B"), R1=q("jwl_R1"), R2=q("jwl_R2"), omega=q("jwl_omega"), E0=q("E0"),
                   D_cj=D, P_cj=P)

    def initial_energy(self):
        return self.E0

    def reference_bulk_modulus(self):
        one = jnp.ones_like(self.A)
        return eos_bulk_modulus(self, one, self.E0, self.pressure(one, self.E0))
