"""Damage growth laws for flagged bonds (``damage.model``; theory §5 *Growth
models*).  Each law is a final class with its own constants as array leaves,
``grow(g, D, S, b, width) -> (D, S)``, where ``g [N, K]`` is the growth gate
(0..1), ``D, S [N, K]`` the damage and accumulated opening, ``b`` the
:class:`BondFields` of this step and ``width`` the differentiable mode's
relative width (``None``: hard).

- :class:`Linear`: ``D += 1/N_f`` per step;
- :class:`CochranBannerThesis`: ``dV = Δt/2 (V_i tr d_i + V_j tr d_j)``,
  ``D_CB = dV/|A_ij|``, ``ΔD = (max(D_CB, 0)/D_crit)^{2/3}`` per step
  (depends on Δt: total damage ∝ Δt^{-1/3});
- :class:`CochranBannerTotal`: ``D ← (D + max(D_CB, 0)/D_crit)^{2/3}``
  (thesis §8.4.1.3), never decreasing;
- :class:`ModA`: the thesis form with ``dV = ½(V_i+V_j) max(0, Δl/l)``;
- :class:`ModB`: ``ΔD = (max(0, Δl)/D_crit)^{2/3}`` (no area);
- :class:`CochranBannerVolume`: the accumulated form as Cochran and Banner
  wrote it, ``S += max(D_CB, 0)``, ``D = min((S/D_crit)^{2/3}, 1)``
  (time-step invariant; with ``D_crit = 0.007 cm`` a bond never fails in
  the Panov case: the elastic opening before softening is ~1 µm, measured
  max D = 0.9 at 10 µs);
- :class:`CochranBanner` (**default**): the rate form, dimension-consistent
  and convergent in Δt::

      ẇ_ij = max(dV_ij/dt, 0) / A_ij            (void-opening rate, cm/µs)
      dD_ij/dt = (ẇ_ij / c̄_ij)^{2/3} · c̄_ij / D_crit

  with ``dV_ij/dt = ½(V_i + V_j) l̇_ij / l_ij`` (the bond's own opening) or,
  in :class:`CochranBannerParticles`, ``½(V_i tr d_i + V_j tr d_j)`` (the thesis' dV),
  ``A_ij`` the normalised area and ``c̄`` the bond's mean longitudinal sound
  speed.

  *Why this form.* The thesis' increment ``ΔD = (ẇ Δt / D_crit)^{2/3}`` per
  step is a rate ``(ẇ/D_crit)^{2/3} Δt^{-1/3}``: it grows without bound as Δt
  shrinks (halving Δt gives 2^{1/3} = 1.26× the damage rate).  Replacing the
  step Δt by the one time scale the material offers for an opening of size
  ``D_crit``, ``τ = D_crit / c̄``, gives the rate above: it *is* the thesis'
  per-step increment for a step of length τ (0.018 µs for copper at
  0.007 cm), keeps ``D_crit`` a void-opening length, and contains no Δt.
  The bond's own opening rate (rather than the particles' ``tr d``) sees the
  crack open even after ``(1 - D)`` has removed the bond from its
  particles' ``F``, which is what localises failure.
- :class:`~.averaging.CochranBannerNonlocal`: the rate form with
  the void-opening rate over a fixed gauge length ``ℓ_c`` (see
  :mod:`.averaging`).
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["BondFields", "AbstractGrowthLaw", "Linear", "CochranBanner", "CochranBannerParticles",
           "CochranBannerVolume", "CochranBannerThesis", "CochranBannerTotal", "ModA", "ModB", "POW_SCALE", "pow23"]

POW_SCALE = 1e-3  # the smooth 2/3 power's offset is POW_SCALE * width


def pow23(x, width):
    """``x^{2/3}`` for ``x >= 0`` (0 and a zero gradient at ``x = 0``); with a
    ``width`` (differentiable mode) ``(x + a)^{2/3} - a^{2/3}``,
    ``a = POW_SCALE · width``, whose slope at 0 is finite; → the hard form as
    ``width → 0``."""
    if width is None:
        safe = jnp.where(x > 0, x, 1.0)
        return jnp.where(x > 0, safe ** (2.0 / 3.0), 0.0)
    a = POW_SCALE * width
    return (jnp.maximum(x, 0.0) + a) ** (2.0 / 3.0) - a ** (2.0 / 3.0)


class BondFields(NamedTuple):
    """Per-bond quantities of one damage update (``[N, K]`` unless noted):
    current length ``l``, the length one step earlier ``lprev``, its
    increase ``dl = max(l - lprev, 0)``, the step ``dt``, current volumes
    ``V [N]`` and ``Ve [Ne]``, ``tr d`` as ``trd [N]`` and ``trde [Ne]``, the
    normalising area ``A``, the bond's mean sound speed ``c``, ``nbr``; the
    reference bond ``mask`` and kernel ``w0 [N, K]``, reference volumes
    ``V0e [Ne]``, spacings ``spacing [N]`` and ``ghost_src [Ng]`` (a ghost's
    real particle, to extend a per-particle field).
    Laws use what they need; XLA drops the rest."""

    l: jax.Array
    lprev: jax.Array
    dl: jax.Array
    dt: jax.Array
    V: jax.Array
    Ve: jax.Array
    trd: jax.Array
    trde: jax.Array
    A: jax.Array
    c: jax.Array
    nbr: jax.Array
    mask: jax.Array
    w0: jax.Array
    V0e: jax.Array
    spacing: jax.Array
    ghost_src: jax.Array
    halo: object = None  # one shard of an explicit-halo run (jaxsph.halo): extend through it

    def dcb(self):
        """Thesis opening ``D_CB = max(dV/A, 0)``, ``dV = Δt/2 (V_i tr d_i + V_j tr d_j)``."""
        dV = 0.5 * self.dt * (self.V[:, None] * self.trd[:, None] + self.Ve[self.nbr] * self.trde[self.nbr])
        return jnp.maximum(dV / self.A, 0.0)


class AbstractGrowthLaw(eqx.Module):
    def prepare(self, X, V0, body):
        """The law with its set-up data for reference positions ``X [N, d]``,
        volumes ``V0 [N]``, body ids ``body [N]`` (numpy; called once by
        ``builder.assemble``).  Default: none needed."""
        return self

    @abc.abstractmethod
    def grow(self, g, D, S, b: BondFields, width):
        """``(D, S)`` after one step (before clipping and the pair max)."""


class Linear(AbstractGrowthLaw):
    steps_to_failure: jax.Array

    def grow(self, g, D, S, b, width):
        return D + g * (1.0 / self.steps_to_failure), S


class _CochranBannerRate(AbstractGrowthLaw):
    """The rate form of Cochran–Banner; a subclass gives the bond's volume
    rate ``dV/dt`` (:meth:`volume_rate`) and the field ``d_crit`` (cm)."""

    @abc.abstractmethod
    def volume_rate(self, b):
        """``dV/dt [N, K]`` of every bond."""

    def grow(self, g, D, S, b, width):
        # rate form: dD/dt = (w'/c)^{2/3} c / D_crit with w' = dV/dt / A the
        # void-opening rate; = the thesis' per-step increment taken over the
        # fixed time τ = D_crit / c instead of Δt (see module docstring)
        dVr = self.volume_rate(b)
        wdot = jnp.maximum(dVr / b.A, 0.0)
        S = S + g * wdot * b.dt
        D = D + g * b.dt * pow23(wdot / b.c, width) * b.c / self.d_crit
        return D, S


class CochranBanner(_CochranBannerRate):
    """``damage.volume = "bond"`` (default): ``dV/dt`` from the bond's stretch rate."""

    d_crit: jax.Array  # cm

    def volume_rate(self, b):
        return 0.5 * (b.V[:, None] + b.Ve[b.nbr]) * b.dl / (b.lprev * b.dt)


class CochranBannerParticles(_CochranBannerRate):
    """``damage.volume = "particles"``: ``dV/dt`` from the particles' ``tr d`` (the thesis' dV)."""

    d_crit: jax.Array  # cm

    def volume_rate(self, b):
        return 0.5 * (b.V[:, None] * b.trd[:, None] + b.Ve[b.nbr] * b.trde[b.nbr])


class CochranBannerVolume(AbstractGrowthLaw):
    d_crit: jax.Array

    def grow(self, g, D, S, b, width):
        S = S + g * b.dcb()
        return jnp.maximum(D, pow23(S / self.d_crit, width)), S


class CochranBannerThesis(AbstractGrowthLaw):
    d_crit: jax.Array

    def grow(self, g, D, S, b, width):
        return D + g * pow23(b.dcb() / self.d_crit, width), S


class CochranBannerTotal(AbstractGrowthLaw):
    d_crit: jax.Array

    def grow(self, g, D, S, b, width):
        return jnp.where(g > 0, jnp.maximum(D, pow23(D + b.dcb() / self.d_crit, width)), D), S


class ModA(AbstractGrowthLaw):
    d_crit: jax.Array

    def grow(self, g, D, S, b, width):
        dV = 0.5 * (b.V[:, None] + b.Ve[b.nbr]) * b.dl / b.lprev
        return D + g * pow23(jnp.maximum(dV / b.A, 0.0) / self.d_crit, width), S


class ModB(AbstractGrowthLaw):
    d_crit: jax.Array

    def grow(self, g, D, S, b, width):
        return D + g * pow23(b.dl / self.d_crit, width), S
