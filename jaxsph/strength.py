"""Strength (deviatoric) models and the radial return.

A strength model gives the shear modulus ``G`` and the flow stress ``σ_y``;
plasticity is von Mises with radial return (thesis §4.1, SPEC §4).  The return
solves ``σ_trial - 3 G Δε_p - σ_y(ε_p + Δε_p, Δε_p/Δt) = 0`` with a fixed
number of Newton steps (exact in one step for linear hardening), so it is
jittable and differentiable and later models (Johnson–Cook, Steinberg–Guinan,
MTS, PTW) only have to provide ``flow_stress``.

Deviatoric stress is stored as a ``dim × dim`` block; in 1-D (uniaxial
strain) and 2-D (plane strain) the missing components are implied by
``tr s = 0`` (1-D: ``s_yy = s_zz = -s_xx/2``; 2-D: ``s_zz = -(s_xx + s_yy)``).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = [
    "AbstractStrength",
    "ElasticPlastic",
    "Fluid",
    "deviator",
    "s_double_dot",
    "von_mises",
    "radial_return",
]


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


class ElasticPlastic(AbstractStrength):
    """Isotropic elastic-plastic with linear hardening: ``σ_y = σ0 + E_p ε_p``
    (the plate-impact model of thesis Tables 8.1-1/8.1-2)."""

    G: jax.Array
    sigma0: jax.Array
    Ep: jax.Array

    def shear_modulus(self, eps_p, J):
        return jnp.broadcast_to(self.G, jnp.shape(eps_p))

    def flow_stress(self, eps_p, eps_rate, J):
        return self.sigma0 + self.Ep * eps_p


class Fluid(AbstractStrength):
    """No strength: ``G = 0``, ``σ_y = 0`` (deviatoric stress stays zero)."""

    def shear_modulus(self, eps_p, J):
        return jnp.zeros_like(eps_p)

    def flow_stress(self, eps_p, eps_rate, J):
        return jnp.zeros_like(eps_p)


def deviator(a):
    """3-D-consistent deviator of a ``[..., d, d]`` rate with zero implied
    out-of-plane components (uniaxial / plane strain): ``a - tr(a)/3 I``."""
    d = a.shape[-1]
    tr = jnp.trace(a, axis1=-2, axis2=-1)
    return a - (tr / 3.0)[..., None, None] * jnp.eye(d, dtype=a.dtype)


def s_double_dot(s):
    """``s : s`` including the implied out-of-plane deviatoric components."""
    d = s.shape[-1]
    inplane = jnp.sum(s * s, axis=(-2, -1))
    if d == 1:
        return inplane + 0.5 * s[..., 0, 0] ** 2
    if d == 2:
        return inplane + (s[..., 0, 0] + s[..., 1, 1]) ** 2
    return inplane


def von_mises(s):
    """``σ_eq = sqrt(3/2 s:s)`` (safe gradient at 0)."""
    ss = s_double_dot(s)
    safe = jnp.where(ss > 0, ss, 1.0)
    return jnp.where(ss > 0, jnp.sqrt(1.5 * safe), 0.0)


def radial_return(model: AbstractStrength, s_trial, eps_p, J, dt):
    """Return ``(s, eps_p_new, dep)`` after von Mises radial return.

    ``s_trial [N, d, d]``; ``eps_p, J [N]``.  Newton on
    ``f(Δ) = σ_eq_trial - 3GΔ - σ_y(ε_p + Δ, Δ/Δt)``.
    """
    G = model.shear_modulus(eps_p, J)
    seq = von_mises(s_trial)
    y0 = model.flow_stress(eps_p, jnp.zeros_like(eps_p), J)
    plastic = seq > y0

    def f(dep):
        return seq - 3.0 * G * dep - model.flow_stress(eps_p + dep, dep / dt, J)

    dep = jnp.zeros_like(eps_p)
    for _ in range(model.newton_steps):
        val, slope = jax.jvp(f, (dep,), (jnp.ones_like(dep),))
        slope = jnp.where(slope < 0, slope, -1.0)
        dep = jnp.maximum(dep - val / slope, 0.0)
    dep = jnp.where(plastic, dep, 0.0)
    y1 = model.flow_stress(eps_p + dep, dep / dt, J)
    safe_seq = jnp.where(plastic, seq, 1.0)
    scale = jnp.where(plastic, jnp.clip(y1 / safe_seq, 0.0, 1.0), 1.0)
    return s_trial * scale[..., None, None], eps_p + dep, dep
