"""Equations of state.

Every EOS here is *linear in the internal energy*::

    p(J, E) = A(J) + B(J) * E

with ``J = V/V0 = rho0/rho`` the relative volume and ``E`` the internal energy
per unit **reference** volume (Mbar).  That is true of Mie–Grüneisen, the
linear polynomial, JWL and the ideal gas, and it lets the integrator solve the
time-centred energy equation in closed form (DYNA3D's approach; SPEC §2
"Energy"): ``E1 = E0 + W_dev - (p0/2 + q) dJ - (A1 + B1 E1) dJ / 2``.

Units: cm, g, µs (stress in Mbar).  Sources: DYNA3D user manual EOS 1, 2 (JWL),
4 (Grüneisen); thesis §4.7–4.8; SPEC §4.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = [
    "AbstractEOS",
    "MieGruneisen",
    "LinearPolynomial",
    "JWL",
    "IdealGas",
    "eos_bulk_modulus",
]


class AbstractEOS(eqx.Module):
    """Interface: pressure coefficients ``(A, B)`` with ``p = A + B E``."""

    @abc.abstractmethod
    def coefficients(self, J):
        """Return ``(A(J), B(J))``; ``J`` relative volume ``[...]``."""

    @abc.abstractmethod
    def reference_bulk_modulus(self):
        """Isentropic bulk modulus at ``J = 1, E = E0`` (Mbar); sets ``Δt``."""

    def pressure(self, J, E):
        A, B = self.coefficients(J)
        return A + B * E


def eos_bulk_modulus(eos: AbstractEOS, J, E, p):
    """Isentropic bulk modulus ``K_s = -J dp/dJ|_s`` (Mbar), per particle.

    Along an isentrope ``dE = -p dJ`` (E per reference volume), hence
    ``dp/dJ|_s = A'(J) + B'(J) E - B(J) p``.  Derivatives by forward-mode AD,
    so every EOS gets a sound speed without hand-written tangents.
    """
    (A, B), (dA, dB) = jax.jvp(eos.coefficients, (J,), (jnp.ones_like(J),))
    return jnp.maximum(-J * (dA + dB * E - B * p), 0.0)


class MieGruneisen(AbstractEOS):
    """Mie–Grüneisen EOS, DYNA3D EOS 4 form (thesis §4.8, SPEC §4).

    ``μ = 1/J - 1``.  Compression (μ > 0)::

        p = ρ0 C² μ [1 + (1 - γ0/2) μ - (a/2) μ²]
            / [1 - (S1-1) μ - S2 μ²/(μ+1) - S3 μ³/(μ+1)²]²  + (γ0 + a μ) E

    tension (μ < 0): ``p = ρ0 C² μ + (γ0 + a μ) E``.
    """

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

    def reference_bulk_modulus(self):
        return self.rho0 * self.C**2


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


class IdealGas(AbstractEOS):
    """``p = (γ - 1) E / J`` (E per reference volume)."""

    gamma: jax.Array
    E0: jax.Array

    def coefficients(self, J):
        return jnp.zeros_like(J), (self.gamma - 1.0) / J

    def reference_bulk_modulus(self):
        return self.gamma * (self.gamma - 1.0) * self.E0
