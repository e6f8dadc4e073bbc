"""Inter-particle bond damage (theory §5, thesis §7–8): :class:`BondDamage`.

State per bond copy: ``D [N, K]`` damage in [0, 1], ``flag [N, K]``
initiation flag (history, never reset), ``S [N, K]`` accumulated void-opening
length, ``l_touch [N, K]`` the bond's length when it first took damage (the
contact rest length with ``contact.rest_length = at-damage``).  Both copies of
a bond always carry the same values (``max`` over the pair at the end of
every update).  A bond with ``D >= 1`` leaves every sum.

The update runs *before* the constitutive update, from the previous step's
fields (thesis Table 7.4-1): the bond traction from ``σⁿ`` without artificial
viscosity, the volume change from ``d^{n-1/2}``.

A :class:`BondDamage` is composed of one part per choice, each a final class
(``jaxsph.registry`` maps the config strings to them): the traction
(:mod:`.initiation`), the growth gate, the growth law (:mod:`.growth`), the
normalising area (:mod:`.area`), the break criterion (:mod:`.breaks`) and the
softening (:mod:`.softening`).  ``width`` is the relative width of the
differentiable mode (``None``: the hard model): the flag becomes a sigmoid of
``(T - Σ)/(width·Σ)``, the 2/3 power gets a finite slope at 0, a broken bond
keeps the weight floor ``0.05·width`` and contact switches on smoothly.
``overstress = r`` (``damage.overstress``, hard mode only): the initiation is
the ramp ``clip((T - Σ)/(rΣ), 0, 1)`` instead of the step ``T > Σ`` (the flag
its running max; with the traction gate the present value gates the growth),
so damage starts continuously from zero at ``T = Σ``.  Parts that need
set-up data from the reference configuration (the nonlocal law and traction,
:mod:`.averaging`) get it in :meth:`BondDamage.prepare`.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from ..solvers.tlsph import at_bonds, partner_values
from ..sph.ghosts import extend_scalar, extend_vector, halo_of
from .area import AbstractArea, NormalisedArea
from .base import AbstractDamage, BondWeights, broken, lost_particles
from .averaging import CochranBannerNonlocal
from .ductile import JohnsonCookDuctile
from .breaks import AbstractBreakCriterion, NoBreak
from .growth import AbstractGrowthLaw, BondFields
from .initiation import AbstractGate, AbstractTraction, FlagGate, NormalTraction
from .softening import AbstractSoftening, Connectivity

__all__ = ["BondDamage", "WEIGHT_FLOOR", "connectivity", "isolate"]

WEIGHT_FLOOR = 0.05  # a broken bond's weight in the differentiable mode, times the width


class BondDamage(AbstractDamage):
    """Bond damage: flag on ``T_ij > Σ``, growth by ``law`` (see module docstring)."""

    spall_strength: jax.Array  # Σ, Mbar
    law: AbstractGrowthLaw
    traction: AbstractTraction = NormalTraction()
    gate: AbstractGate = FlagGate()
    area: AbstractArea = NormalisedArea()
    breaking: AbstractBreakCriterion = NoBreak()
    softening: AbstractSoftening = Connectivity()
    width: jax.Array | None = None  # differentiable mode (None: hard)
    overstress: jax.Array | None = None  # ramp r: initiation clip((T - Σ)/(rΣ), 0, 1) (None: the hard flag)
    isolate_below: jax.Array | None = None  # connectivity fraction below which a particle loses all bonds (None: off)
    ductile: JohnsonCookDuctile | None = None  # ductile failure beside spall (None: off; .ductile)

    def prepare(self, X, V0, body):
        out = eqx.tree_at(lambda m: (m.law, m.traction), self,
                          (self.law.prepare(X, V0, body), self.traction.prepare(X, V0, body)))
        if self.ductile is not None:
            # the nonlocal spall law's rows, where they average over the same ℓ_c (one copy, not two)
            law = out.law
            same = isinstance(law, CochranBannerNonlocal) and float(law.length) == float(self.ductile.length)
            out = dataclasses.replace(out, ductile=self.ductile.prepare(X, V0, body, (law.idx, law.w) if same else None))
        return out

    @property
    def history_names(self):
        return () if self.ductile is None else self.ductile.history_names

    def advance_history(self, state, dt):
        return {} if self.ductile is None else self.ductile.advance(state, dt)

    def check(self, dim: int) -> None:
        self.breaking.check(dim)

    @property
    def contact_damage(self) -> bool:
        return True

    @property
    def smooth_width(self):
        return self.width

    # ---- weights of the sums (theory §2, §5) --------------------------------
    def bond_weights(self, state, geom, static) -> BondWeights:
        dtype = state.u.dtype
        br = broken(state.D, geom.mask)
        # a particle that has lost every bond keeps its last F and carries no
        # strength or tension (theory §2) — also in the differentiable mode: with
        # the weight floor alone such a particle keeps an F measured against
        # neighbours that have flown away (measured: a CFL stop at 7.6 µs at
        # width 1e-5)
        lost = lost_particles(br, geom.mask)
        # (1 - D) in every sum keeps the corrected gradient exact for linear
        # fields and tends continuously to "the bond leaves every sum" (tlsph)
        wb = geom.mask.astype(dtype) * (1.0 - state.D)
        if self.width is not None:
            # differentiable mode: a broken bond keeps the weight floor, so the
            # correction matrix of a particle with few bonds left never
            # switches to its fallback in a jump; not for a particle that has
            # lost every bond, nor its partners (the correction would scale
            # the floor back up to a full bond — measured: 20 % off the hard
            # trace at width 0.02)
            floor = WEIGHT_FLOOR * self.width
            lost_e = extend_scalar(lost, geom)
            keep = ~(lost[:, None] | at_bonds(lost_e, geom))
            wb = geom.mask.astype(dtype) * jnp.where(keep, floor + (1.0 - floor) * (1.0 - state.D), 0.0)
        L, gt = self.softening.correction(geom, wb, static)
        return BondWeights(wb, L, gt, br, lost)

    def force_weight(self, bw, D):
        return self.softening.force_weight(bw.wb, D)

    # ---- history update (theory §5) ----------------------------------------
    def _above(self, T, sig, dtype):
        if self.width is not None:  # relative width: the flag rises over ±width·Σ around T = Σ
            return jax.nn.sigmoid((T - sig) / (self.width * sig))
        if self.overstress is not None:
            # overstress ramp: 0 at T = Σ, 1 at T = (1 + r) Σ, continuous in Σ
            return jnp.clip((T - sig) / (self.overstress * sig), 0.0, 1.0)
        return (T > sig).astype(dtype)

    def update(self, state, geom, params, static, x_ext, x, J):
        """``(D, flag, S, l_touch)`` for the next step; ``J = det F`` of ``state``."""
        st = state
        dt = params.dt
        mask = geom.mask
        fm = mask.astype(st.D.dtype)
        xij = at_bonds(x_ext, geom) - x[:, None, :]
        l2 = jnp.sum(xij**2, -1)
        l = jnp.sqrt(jnp.where(l2 > 0, l2, 1.0))
        nvec = xij / l[..., None]

        Ti, Tj = self.traction.bond_ends(st, geom, nvec)
        T = 0.5 * (Ti + Tj)
        sig = self.spall_strength * geom.strength_scale
        above = lambda Tb: self._above(Tb, sig, st.D.dtype)  # noqa: E731
        fr = fm * geom.damage_region.astype(fm.dtype)  # (a bool per bond: 0/1 exactly)
        flag = jnp.maximum(st.flag, above(T) * fr)
        g = self.gate.open(flag, Ti, Tj, above, fr)
        if self.ductile is not None:
            # ductile failure initiates a bond whose regularised index reached 1; its growth law then
            # runs as for a spall-initiated bond, whatever the traction (the gate is open for it)
            fd = self.ductile.bond_flag(st, geom, self.width) * fr
            flag, g = jnp.maximum(flag, fd), jnp.maximum(g, fd * self.ductile.gate(Ti, Tj, st.D.dtype))

        D, S = self.law.grow(g, st.D, st.S, self._bond_fields(st, geom, static, dt, xij, l, J), self.width)
        D = jnp.clip(D, 0.0, 1.0) * fm
        D = self.breaking.apply(D, geom, nvec)
        if self.isolate_below is not None:
            D = isolate(D, geom, self.isolate_below)
        # both copies of a bond end the step equal (max over the pair)
        pair = lambda a: jnp.maximum(a, partner_values(a, geom)) * fm  # noqa: E731
        D = pair(D)
        l_touch = st.l_touch  # (width 0 unless contact reads it: contact.rest_length = at-damage)
        if l_touch.shape[1]:
            l_touch = jnp.where((D > 0) & ~jnp.isfinite(l_touch) & mask, l, l_touch)
        return D, pair(flag), pair(S), l_touch

    def _bond_fields(self, st, geom, static, dt, xij, l, J):
        V = geom.V0[: static.n] * J
        trd = jnp.trace(st.d, axis1=-2, axis2=-1)
        # l^{n-1}: x^{n-1} = x^n - Δt v^{n-1/2}
        vij = at_bonds(extend_vector(st.v, geom), geom) - st.v[:, None, :]
        xprev = xij - dt * vij
        lprev = jnp.sqrt(jnp.maximum(jnp.sum(xprev**2, -1), 1e-300))
        c = 0.5 * (geom.c_c[: static.n, None] + at_bonds(geom.c_c, geom))
        return BondFields(l=l, lprev=lprev, dl=jnp.maximum(l - lprev, 0.0), dt=dt, V=V, Ve=extend_scalar(V, geom),
                          trd=trd, trde=extend_scalar(trd, geom), A=self.area.of(geom, st.D.shape), c=c,
                          nbr=geom.nbr, mask=geom.mask, w0=geom.w0, V0e=geom.V0, spacing=geom.spacing[: static.n],
                          ghost_src=geom.ghost_src, halo=halo_of(geom))


def connectivity(D, geom):
    """``[N]`` a particle's intact connectivity ``Σ_k w0 (1 - D) / Σ_k w0``
    over its bonds (kernel weights ``w0`` of the reference configuration;
    1 undamaged, 0 with every bond broken)."""
    w = jnp.where(geom.mask, geom.w0, 0.0)
    return jnp.sum(w * (1.0 - D), axis=1) / jnp.maximum(jnp.sum(w, axis=1), 1e-300)


def isolate(D, geom, fraction):
    """``damage.isolate_below``: every bond of a particle whose intact
    connectivity (:func:`connectivity`) is below ``fraction`` breaks
    (``D = 1``; the partner's copy follows through the max over the pair).

    A particle held by a few weakened bonds has a deformation gradient
    measured from those bonds alone; in the Mock–Holt break-up such
    particles were crushed and stretched (J 0.73–1.30) until the CFL check
    stopped the 1 mm run (docs/problems.md, *Mock–Holt*).  Isolating them makes them
    lost particles (no strength, no tension, their last F kept) that
    interact by contact only — the particle analogue of a hydrocode's
    element erosion, but without removing mass or energy: the weights'
    change is booked as damage work and contact activation like any other."""
    iso = connectivity(D, geom) < fraction
    return jnp.where(iso[:, None] & geom.mask, 1.0, D)
