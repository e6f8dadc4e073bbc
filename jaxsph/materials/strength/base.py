"""Interface of a strength (deviatoric) model.
"""

from __future__ import annotations

import abc

import equinox as eqx

__all__ = ["AbstractStrength"]


class AbstractStrength(eqx.Module):
    """Interface of a strength model (units: Mbar)."""

    @abc.abstractmethod
    def shear_modulus(self, eps_p, J):
        """Shear modulus ``G`` (Mbar) ``[...]``."""

    @abc.abstractmethod
    def flow_stress(self, eps_p, eps_rate, J):
        """Flow stress ``σ_y`` (Mbar) at plastic strain ``eps_p`` and plastic
        strain rate ``eps_rate`` (1/µs)."""

    @property
    def newton_steps(self) -> int:
        return 1
