"""The radial return (von Mises plasticity) for any strength model.

A strength model gives the shear modulus ``G`` and the flow stress ``σ_y``;
plasticity is von Mises with radial return (thesis §4.1, theory §4).  The return
solves ``σ_trial - 3 G Δε_p - σ_y(ε_p + Δε_p, Δε_p/Δt) = 0`` with a fixed
number of Newton steps (exact in one step for linear hardening), so it is
jittable and differentiable (after the first step the iterate is kept inside a
bracket of the root, so models with an infinite hardening or rate slope at
Δε_p = 0, or with max/min branches, converge instead of cycling) and later models (Johnson–Cook, Steinberg–Guinan,
MTS, PTW) only have to provide ``flow_stress``.

Deviatoric stress is stored as a ``dim × dim`` block; in 1-D (uniaxial
strain) and 2-D (plane strain) the missing components are implied by
``tr s = 0`` (1-D: ``s_yy = s_zz = -s_xx/2``; 2-D: ``s_zz = -(s_xx + s_yy)``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..sph.linalg import von_mises
from .point import MaterialPoint
from .strength.base import AbstractStrength

__all__ = ["radial_return"]


def radial_return(model: AbstractStrength, s_trial, pt: MaterialPoint, dt):
    """Return ``(s, eps_p_new, dep)`` after von Mises radial return.

    ``s_trial [N, d, d]``; ``pt`` the material point (``[N]`` fields) at the
    start of the return.  Newton on
    ``f(Δ) = σ_eq_trial - 3GΔ - σ_y(ε_p + Δ, Δ/Δt)``.
    """
    eps_p = pt.eps_p
    G = model.shear_modulus(pt)
    seq = von_mises(s_trial)
    y0 = model.flow_stress(pt.with_plastic(eps_p, jnp.zeros_like(eps_p)))
    plastic = seq > y0

    f = _residual(model, pt, seq, G, dt)

    # Newton from 0 kept inside the bracket [lo, hi] of the root that the signs of f give
    # (f(0) > 0 when plastic; f(σ_eq_trial/3G) = -σ_y ≤ 0).  The first step is plain Newton
    # (exact for linear hardening, the only step of a 1-step model).  Later steps that leave the
    # bracket — a σ_y with an infinite slope at Δ = 0 (ε_p^n, n < 1; Johnson–Cook's ln ε̇*)
    # overshoots, a σ_y with max/min branches (PTW) makes plain Newton cycle — are replaced by
    # bisection: a tenth of hi while lo = 0 (the root may lie decades below hi), then halving
    # (tests/test_strength_jc_sg.py, tests/test_strength_mts_ptw.py).
    dep = jnp.zeros_like(eps_p)
    lo = dep  # bracket of the root: f(lo) >= 0 >= f(hi), f(σ_eq_trial/3G) = -σ_y <= 0
    hi = jnp.where(plastic, seq, 0.0) / (3.0 * jnp.where(plastic, G, 1.0))

    # the first step: within [0, hi] for linear hardening, then exactly the Newton step
    _, new = _newton(f, dep)
    dep = jnp.where(new < hi, jnp.maximum(new, 0.0), 0.1 * hi)

    if model.newton_steps > 1:
        # steps 2..n: their iterate is held constant below (only the polishing step carries the
        # derivative), so they run on stop_gradient inputs, in a loop with a fixed trip count (the
        # arithmetic of unrolled steps, one traced body instead of n: compile time)
        f_iter = _residual(*_no_grad((model, pt, seq, G, dt)))

        def safeguarded(_, carry):
            dep, lo, hi = carry
            val, new = _newton(f_iter, dep)
            lo = jnp.where(val >= 0, jnp.maximum(lo, dep), lo)
            hi = jnp.where(val <= 0, jnp.minimum(hi, dep), hi)
            fallback = jnp.where(lo > 0, 0.5 * (lo + hi), 0.1 * hi)
            return jnp.where((new > lo) & (new < hi), new, fallback), lo, hi

        dep, lo, hi = jax.lax.fori_loop(1, model.newton_steps, safeguarded, _no_grad((dep, lo, hi)))
        # one more Newton step from the iterate held constant: it polishes the value, and its
        # derivative is the implicit function's of f(Δ; θ) = 0, -∂f/∂θ / ∂f/∂Δ, whatever branch
        # of the safeguard the iterations took; a step that does not reduce |f| (a
        # round-off-level slope in float32) keeps the iterate's value with that derivative
        dep = jax.lax.stop_gradient(dep)
        val, slope = jax.jvp(f, (dep,), (jnp.ones_like(dep),))
        slope = jnp.where(slope < 0, slope, -1.0)
        polished = jnp.maximum(dep - val / slope, 0.0)  # one more Newton step, kept if it improves f
        better = jax.lax.stop_gradient(jnp.abs(f(polished)) <= jnp.abs(val))
        dep = jnp.where(better, polished, dep - (val - jax.lax.stop_gradient(val)) / slope)
    dep = jnp.where(plastic, dep, 0.0)
    y1 = model.flow_stress(pt.with_plastic(eps_p + dep, dep / dt))
    safe_seq = jnp.where(plastic, seq, 1.0)
    scale = jnp.where(plastic, jnp.clip(y1 / safe_seq, 0.0, 1.0), 1.0)
    return s_trial * scale[..., None, None], eps_p + dep, dep


def _residual(model, pt, seq, G, dt):
    """``f(Δ) = σ_eq_trial - 3GΔ - σ_y(ε_p + Δ, Δ/Δt)``."""

    def f(dep):
        return seq - 3.0 * G * dep - model.flow_stress(pt.with_plastic(pt.eps_p + dep, dep / dt))

    return f


def _newton(f, dep):
    """``(f(Δ), Δ - f/f')``, a non-negative slope replaced by -1."""
    val, slope = jax.jvp(f, (dep,), (jnp.ones_like(dep),))
    slope = jnp.where(slope < 0, slope, -1.0)
    return val, dep - val / slope


def _no_grad(tree):
    """``tree`` with ``stop_gradient`` on its array leaves."""
    return jax.tree_util.tree_map(lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, tree)
