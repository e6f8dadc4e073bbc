"""A material: reference density, equation of state and strength model.
"""

from __future__ import annotations

import equinox as eqx
import jax

from .eos.base import AbstractEOS
from .strength.base import AbstractStrength

__all__ = ["Material"]


class Material(eqx.Module):
    """A material: reference density, EOS and strength model."""

    rho0: jax.Array  # g/cm³
    eos: AbstractEOS
    strength: AbstractStrength
    name: str = eqx.field(static=True, default="material")
