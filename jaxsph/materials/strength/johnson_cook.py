"""Johnson–Cook flow stress (thesis §4.2; theory §4; Johnson & Cook 1983).

    σ_y = (A + B ε_p^n) (1 + C ln ε̇*) (1 - T*^m)

- ``ε̇* = max(ε̇_p / ε̇_0, 1)``: below the reference rate the flow stress is the
  quasi-static one (the clamp of DYNA3D material 15 and LS-DYNA *MAT_015;
  without it ``ln ε̇*`` is -∞ at the start of every radial return, where
  ``ε̇_p = 0``).  ``ε̇_0`` defaults to 1/s = 1e-6 /µs (theory §4).
- ``T* = (T - T_r)/(T_m - T_r)`` clipped to [0, 1]; at and above the melt
  temperature the material has no strength (``σ_y = 0``).  ``T`` is the
  particle temperature (``State.history["temperature"]``,
  :mod:`jaxsph.materials.thermal`), so the material needs ``cp > 0``.
- The shear modulus is constant (the key ``G``, as in elastic-plastic).

``ε_p^n`` (n < 1) and ``T*^m`` (m < 1) have infinite slope at 0: they are
evaluated with a masked base so that ``jax.grad`` and the Newton slope of the
radial return are finite there (zero) instead of NaN/∞ — the return still
converges (see ``newton_steps`` and tests/test_strength_jc_sg.py).
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractStrength

__all__ = ["JohnsonCook", "safe_power"]


def safe_power(x, e):
    """``x**e`` for ``x >= 0`` with a zero (not infinite or NaN) derivative at
    ``x = 0`` in both ``x`` and ``e``."""
    pos = x > 0
    return jnp.where(pos, jnp.where(pos, x, 1.0) ** e, 0.0)


class JohnsonCook(AbstractStrength):
    """Johnson–Cook flow stress with constant shear modulus (units: Mbar, K, 1/µs)."""

    needs_temperature: ClassVar[bool] = True
    PARAMS: ClassVar[dict] = {
        "G": ("GPa", "stress", "shear modulus"),
        "jc_A": ("MPa", "stress", "Johnson–Cook A: yield stress at ε_p = 0, reference rate, room temperature"),
        "jc_B": ("MPa", "stress", "Johnson–Cook B: strain-hardening coefficient"),
        "jc_n": ("", "dimensionless", "Johnson–Cook n: strain-hardening exponent"),
        "jc_C": ("", "dimensionless", "Johnson–Cook C: strain-rate coefficient (of ln ε̇*)"),
        "jc_m": ("", "dimensionless", "Johnson–Cook m: thermal-softening exponent"),
        "jc_T_melt": ("K", "temperature", "Johnson–Cook melt temperature T_m (σ_y = 0 at and above)"),
        "jc_T_room": ("K", "temperature", "Johnson–Cook room (reference) temperature T_r"),
        "jc_rate0": ("1/s", "rate", "Johnson–Cook reference plastic strain rate ε̇_0 (ε̇* = max(ε̇_p/ε̇_0, 1))"),
    }

    G: jax.Array
    A: jax.Array
    B: jax.Array
    n: jax.Array
    C: jax.Array
    m: jax.Array
    T_melt: jax.Array
    T_room: jax.Array
    rate0: jax.Array

    @classmethod
    def from_config(cls, q, name):
        v = {k: float(q(k)) for k in cls.PARAMS}
        where = f"materials.{name}"
        if v["G"] < 0 or v["jc_A"] < 0 or v["jc_B"] < 0 or v["jc_C"] < 0:
            raise ValueError(f"{where}: G, jc_A, jc_B and jc_C must be non-negative "
                             f"(got {v['G']}, {v['jc_A']}, {v['jc_B']}, {v['jc_C']} in internal units)")
        if not (v["jc_n"] > 0 and v["jc_m"] > 0):
            raise ValueError(f"{where}: jc_n and jc_m must be positive (got {v['jc_n']}, {v['jc_m']})")
        if not 0 < v["jc_T_room"] < v["jc_T_melt"]:
            raise ValueError(f"{where}: need 0 < jc_T_room < jc_T_melt (K), got {v['jc_T_room']} and "
                             f"{v['jc_T_melt']}")
        if not v["jc_rate0"] > 0:
            raise ValueError(f"{where}: jc_rate0 must be positive (e.g. \"1 1/s\"), got {v['jc_rate0']} 1/us")
        return cls(G=q("G"), A=q("jc_A"), B=q("jc_B"), n=q("jc_n"), C=q("jc_C"), m=q("jc_m"),
                   T_melt=q("jc_T_melt"), T_room=q("jc_T_room"), rate0=q("jc_rate0"))

    @property
    def newton_steps(self) -> int:
        # the product of the hardening and rate terms is not concave in Δ, so Newton can overshoot and
        # the bracket of the return then shrinks geometrically: 20 steps bring a trial 20× the yield
        # stress at ε_p = 0 to the 1e-10 of tests/test_strength_jc_sg.py (test_return_is_consistent)
        return 20

    def shear_modulus(self, pt):
        return jnp.broadcast_to(self.G, jnp.shape(pt.eps_p))

    def homologous_temperature(self, T):
        """``T* = (T - T_r)/(T_m - T_r)`` clipped to [0, 1]."""
        return jnp.clip((T - self.T_room) / (self.T_melt - self.T_room), 0.0, 1.0)

    def flow_stress(self, pt):
        hardening = self.A + self.B * safe_power(pt.eps_p, self.n)
        rate_star = jnp.maximum(pt.rate / self.rate0, 1.0)
        rate = 1.0 + self.C * jnp.log(rate_star)
        T = pt.T
        thermal = 1.0 - safe_power(self.homologous_temperature(T), self.m)
        return jnp.where(T < self.T_melt, hardening * rate * thermal, 0.0)
