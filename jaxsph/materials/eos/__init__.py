"""Equations of state, each linear in the internal energy: ``p = A(J) + B(J) E``."""

from .base import AbstractEOS, eos_bulk_modulus
from .gruneisen import MieGruneisen
from .ideal_gas import IdealGas
from .jwl import JWL
from .polynomial import LinearPolynomial

__all__ = ["AbstractEOS", "eos_bulk_modulus", "MieGruneisen", "LinearPolynomial", "JWL", "IdealGas"]
