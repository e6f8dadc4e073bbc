"""Steinberg–Guinan (Steinberg, Cochran & Guinan 1980), in the DYNA3D
material 11 form the thesis uses (§4.3; theory §4).  With ``η = ρ/ρ0 = 1/J``:

    G = G0 [1 + (G'_p/G0) p η^{-1/3} + (G'_T/G0)(T - 300 K)] · e
    Y = min(Y0 [1 + β(ε_p + ε_i)]^n, Y_max)
          · [1 + (Y'_p/Y0) p η^{-1/3} + (G'_T/G0)(T - 300 K)] · e

- Melt (the simplified GRAY model of Steinberg et al. 1980, thesis §4.3):
  ``T_m = T_m0 exp(2a(1 - 1/η)) η^{2(γ0 - a - 1/3)}``; at and above it
  ``G = Y = 0``.
- The DYNA3D energy factor ``e = exp(f E_i/(E_m - E_i))`` (f = -0.001 by
  default; f = 0 is the original model).  DYNA3D counts the internal energy
  from 0 K — its initial energy is ``E_0 = 3R'T_room`` (thesis §4.3) — with
  ``E_i - E_c = 3R'T`` and ``E_m = E_c + 3R'T_m`` (``E_c`` the cold
  compression energy, ``3R' = 3Rρ0/A`` the Dulong–Petit heat capacity per
  volume; Radioss LAW49 writes ``E_m = E_c + ρ c_p T_m``).  jaxsph carries the
  temperature itself (:mod:`jaxsph.materials.thermal`; its ``T`` is the
  thermal part, the cold energy stays in the EOS energy), so we take
  ``E_i = ρ0 c_p T`` and ``E_m = ρ0 c_p T_m(η)``, dropping ``E_c`` from the
  numerator (we do not carry it; it matters only with f ≠ 0 at strong
  compression).  ``ρ0 c_p`` cancels: ``e = exp(f T/(T_m - T))``, which goes
  smoothly to 0 at the melt.  At 300 K and f = -0.001, e ≈ 1 - 2e-4 for
  copper, so the reference state gives G0 and Y0 exactly only for f = 0.
- Tension: the pressure terms use ``max(p, 0)`` (as the IMPETUS Afea
  *MAT_STEINBERG_GUINAN manual writes it): the model's ``G'_p`` is a
  compression derivative, and a softening ``p < 0`` term would make the
  moduli of a spalling particle depend on a fit made for the shocked state.
  ``T - 300 K`` is not clipped (the linear fit extends below 300 K), and the
  brackets are clipped at 0 so that ``G, Y ≥ 0`` far outside the fit.
- Rate independent (Steinberg et al. 1980: valid above ~1e5 /s).

Units: Mbar, K; ``G'_p`` and ``Y'_p`` are dimensionless derivatives ``dG/dp``
and ``dY/dp``; ``G'_T`` is ``dG/dT`` (config: MPa/K).
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp

from .base import AbstractStrength

__all__ = ["SteinbergGuinan"]

T_REF = 300.0  # K, Steinberg's reference temperature of G0, Y0, G'_T


class SteinbergGuinan(AbstractStrength):
    """Steinberg–Guinan shear modulus and flow stress with melt and the
    DYNA3D energy factor (units: Mbar, K)."""

    needs_temperature: ClassVar[bool] = True
    PARAMS: ClassVar[dict] = {
        "sg_G0": ("GPa", "stress", "Steinberg–Guinan G0: shear modulus at 300 K, p = 0"),
        "sg_Y0": ("MPa", "stress", "Steinberg–Guinan Y0: yield stress at 300 K, p = 0, ε_p = 0"),
        "sg_Ymax": ("MPa", "stress", "Steinberg–Guinan Y_max: cap of the work-hardened Y0 [1 + β(ε_p + ε_i)]^n"),
        "sg_beta": ("", "dimensionless", "Steinberg–Guinan β: work-hardening coefficient"),
        "sg_n": ("", "dimensionless", "Steinberg–Guinan n: work-hardening exponent"),
        "sg_eps_i": ("", "dimensionless", "Steinberg–Guinan ε_i: initial plastic strain (normally 0)"),
        "sg_dGdp": ("", "dimensionless", "Steinberg–Guinan G'_p = dG/dp at the reference state"),
        "sg_dGdT": ("MPa/K", "stress_per_temperature", "Steinberg–Guinan G'_T = dG/dT at the reference state "
                    "(negative)"),
        "sg_dYdp": ("", "dimensionless", "Steinberg–Guinan Y'_p = dY/dp at the reference state"),
        "sg_Tm0": ("K", "temperature", "Steinberg–Guinan melt temperature at the reference density"),
        "sg_a": ("", "dimensionless", "Steinberg–Guinan melt-curve coefficient a (T_m = T_m0 e^{2a(1-1/η)} ...)"),
        "sg_gamma0": ("", "dimensionless", "Steinberg–Guinan γ0 of the melt curve (... η^{2(γ0-a-1/3)})"),
        "sg_f": ("", "dimensionless", "DYNA3D energy factor f of exp(f E_i/(E_m - E_i)) (≤ 0; 0: the original "
                 "model)"),
    }

    G0: jax.Array
    Y0: jax.Array
    Ymax: jax.Array
    beta: jax.Array
    n: jax.Array
    eps_i: jax.Array
    dGdp: jax.Array
    dGdT: jax.Array
    dYdp: jax.Array
    Tm0: jax.Array
    a: jax.Array
    gamma0: jax.Array
    f: jax.Array

    @classmethod
    def from_config(cls, q, name):
        v = {k: float(q(k)) for k in cls.PARAMS}
        where = f"materials.{name}"
        if not v["sg_G0"] > 0:
            raise ValueError(f"{where}: sg_G0 must be positive (e.g. \"47.7 GPa\"), got {v['sg_G0']} Mbar")
        if not 0 <= v["sg_Y0"] <= v["sg_Ymax"]:
            raise ValueError(f"{where}: need 0 <= sg_Y0 <= sg_Ymax, got {v['sg_Y0']} and {v['sg_Ymax']} Mbar")
        if v["sg_beta"] < 0 or v["sg_n"] < 0 or v["sg_eps_i"] < 0:
            raise ValueError(f"{where}: sg_beta, sg_n and sg_eps_i must be non-negative")
        if not v["sg_Tm0"] > T_REF:
            raise ValueError(f"{where}: sg_Tm0 = {v['sg_Tm0']} K must exceed the model's reference "
                             f"temperature {T_REF} K")
        if v["sg_f"] > 0:
            raise ValueError(f"{where}: sg_f = {v['sg_f']} must be <= 0 (f > 0 makes exp(f E_i/(E_m - E_i)) "
                             f"grow without bound at the melt; DYNA3D uses -0.001)")
        names = {"sg_G0": "G0", "sg_Y0": "Y0", "sg_Ymax": "Ymax", "sg_beta": "beta", "sg_n": "n",
                 "sg_eps_i": "eps_i", "sg_dGdp": "dGdp", "sg_dGdT": "dGdT", "sg_dYdp": "dYdp", "sg_Tm0": "Tm0",
                 "sg_a": "a", "sg_gamma0": "gamma0", "sg_f": "f"}
        return cls(**{field: q(key) for key, field in names.items()})

    @property
    def newton_steps(self) -> int:
        # rate independent and Y concave in ε_p: Newton converges from Δ = 0 in a few steps
        # (tests/test_strength_jc_sg.py, test_return_is_consistent)
        return 20

    def melt_temperature(self, J):
        """``T_m(η)`` (K) ``[N]``, ``η = 1/J``."""
        return self.Tm0 * jnp.exp(2.0 * self.a * (1.0 - J)) * J ** (-2.0 * (self.gamma0 - self.a - 1.0 / 3.0))

    def _factors(self, pt):
        """(pressure-temperature bracket of G, of Y, energy factor × solid mask) ``[N]`` each."""
        T, J = pt.T, pt.J
        Tm = self.melt_temperature(J)
        solid = T < Tm
        pe = jnp.maximum(pt.p, 0.0) * J ** (1.0 / 3.0)  # p η^{-1/3}
        dT = self.dGdT / self.G0 * (T - T_REF)
        bracket_G = jnp.maximum(1.0 + self.dGdp / self.G0 * pe + dT, 0.0)
        Y0 = jnp.where(self.Y0 > 0, self.Y0, 1.0)  # Y0 = 0 gives Y = 0 whatever the bracket
        bracket_Y = jnp.maximum(1.0 + self.dYdp / Y0 * pe + dT, 0.0)
        gap = jnp.where(solid, Tm - T, 1.0)
        energy = jnp.where(solid, jnp.exp(self.f * jnp.maximum(T, 0.0) / gap), 0.0)
        return bracket_G, bracket_Y, energy

    def shear_modulus(self, pt):
        bracket_G, _, energy = self._factors(pt)
        return self.G0 * bracket_G * energy

    def flow_stress(self, pt):
        _, bracket_Y, energy = self._factors(pt)
        hardened = jnp.minimum(self.Y0 * (1.0 + self.beta * (pt.eps_p + self.eps_i)) ** self.n, self.Ymax)
        return hardened * bracket_Y * energy
