"""Equations of state.

Every EOS here is *linear in the internal energy*::

    p(J, E) = A(J) + B(J) * E

with ``J = V/V0 = rho0/rho`` the relative volume and ``E`` the internal energy
per unit **reference** volume (Mbar).  That is true of Mie–Grüneisen, the
linear polynomial, JWL and the ideal gas, and it lets the integrator solve the
time-centred energy equation in closed form (DYNA3D's approach; theory §2
"Energy"): ``E1 = E0 + W_dev - (p0/2 + q) dJ - (A1 + B1 E1) dJ / 2``.

Units: cm, g, µs (stress in Mbar).  Sources: DYNA3D user manual EOS 1, 2 (JWL),
4 (Grüneisen); thesis §4.7–4.8; theory §4.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["AbstractEOS", "eos_bulk_modulus"]


class AbstractEOS(eqx.Module):
    """Interface: pressure coefficients ``(A, B)`` with ``p = A + B E``.

    ``PARAMS`` maps the model's config keys to (documented unit, dimension,
    doc); :meth:`from_config` builds the model from them (``q(key)`` gives a
    key's value in internal units as an array).  Adding an EOS: a final
    subclass in its own file and one entry in
    ``jaxsph.materials.library.EOS_MODELS``."""

    PARAMS: ClassVar[dict] = {}

    @classmethod
    def from_config(cls, q, rho0, name):
        return cls(**{k: q(k) for k in cls.PARAMS})

    @abc.abstractmethod
    def coefficients(self, J):
        """Return ``(A(J), B(J))``; ``J`` relative volume ``[...]``."""

    @abc.abstractmethod
    def reference_bulk_modulus(self):
        """Isentropic bulk modulus at ``J = 1, E = E0`` (Mbar); sets ``Δt``."""

    def pressure(self, J, E):
        A, B = self.coefficients(J)
        return A + B * E

    def initial_energy(self):
        """Internal energy per reference volume (Mbar) a body of this material
        starts with at ``J = 1``: 0 for a solid at its reference state; the
        detonation products' ``E0`` for JWL and the ideal gas."""
        return 0.0


def eos_bulk_modulus(eos: AbstractEOS, J, E, p):
    """Isentropic bulk modulus ``K_s = -J dp/dJ|_s`` (Mbar), per particle.

    Along an isentrope ``dE = -p dJ`` (E per reference volume), hence
    ``dp/dJ|_s = A'(J) + B'(J) E - B(J) p``.  Derivatives by forward-mode AD,
    so every EOS gets a sound speed without hand-written tangents.
    """
    (A, B), (dA, dB) = jax.jvp(eos.coefficients, (J,), (jnp.ones_like(J),))
    return jnp.maximum(-J * (dA + dB * E - B * p), 0.0)
