"""Contact between particles that share no intact bond, and rigid walls.

Pairs are "close particles that share no intact bond" (different bodies, or a
bond broken by damage), not pairs of body ids, so fracture gets contact for
free.  Two particles touch when their *surfaces* meet: centre distance
``r < r_c = (ℓ_i + ℓ_j)/2`` (ℓ the lattice spacing), the same rule used for
gaps and ``impact_time_us``.

The force is built so that a contact interface behaves like a continuation of
the material, which is what keeps the gauge plateau clean (the thesis'
repulsive contact, Annex 2, rang):

- a one-sided linear spring equal to the two half-spacings of material in
  series, ``k = 2 / (ℓ_i/K_i + ℓ_j/K_j)`` per unit area, acting on the
  contact area ``A = (ℓ_i ℓ_j)^{(d-1)/2}``, so that an interface between
  like particles is as stiff as the bulk (``K`` = the material's
  longitudinal modulus at the reference state), and
- a von Neumann–Richtmyer damper on the closing speed ``s``, the pressure
  ``q_c = ρ̄ (Q1² s² + Q2 c̄ s)``, the bulk viscosity carried across the gap.

It is purely repulsive (``δ = r_c - r > 0``): bodies separate freely in
tension.  The spring stores potential energy ``½ k A δ²``; the damper's work
is booked in the ledger (the integrator takes the damper's work as
``-Σ f_damp · v_mid Δt``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..damage.base import bond_values

__all__ = ["Contact", "active_pairs", "contact_force", "pair_bond_values", "contact_weights",
           "contact_possible", "contact_search_radius", "rest_lengths"]


class Contact(eqx.Module):
    """Penalty contact constants (particle contact and walls).

    ``stiffness`` multiplies the impedance-matched spring; ``q1``, ``q2`` are
    the quadratic and linear damper coefficients (as bulk viscosity);
    ``rest_at_damage``: a bonded pair's contact distance is the bond's length
    when it first took damage (``contact.rest_length = at-damage``) instead
    of the spacing; ``wall_deformed``: a particle touches a wall when its
    deformed half-extent along the normal, ``½ ℓ |Fᵀ n|``, reaches it
    (``contact.wall_standoff = deformed``) instead of half a spacing."""

    stiffness: jax.Array
    q1: jax.Array
    q2: jax.Array
    rest_at_damage: bool = eqx.field(static=True, default=False)
    wall_deformed: bool = eqx.field(static=True, default=False)


def active_pairs(clist, broken, damage=None):
    """``[N, C]`` contact weight of the listed pairs: 1 with no bond between
    them (other body, a broken bond or no bond at all), 0 through an intact
    bond.

    ``broken [N, K]`` bool marks bonds that no longer hold.  With ``damage
    [N, K]`` a damaged bond gives the weight ``D`` instead: a pair whose bond
    is on its way to breaking already resists interpenetration in proportion
    to the bond's loss (without it, weakly held particles of a damaged zone
    can pair up and cross each other through the TL-SPH zero-energy mode —
    measured in 1-D Panov at 2× resolution)."""
    w = pair_bond_values(clist, broken).astype(clist.x_build.dtype)
    if damage is not None:
        w = jnp.maximum(w, pair_bond_values(clist, damage))
    return jnp.where(clist.valid, jnp.where(clist.slot < 0, 1.0, w), 0.0)


def pair_bond_values(clist, a, fill=None):
    """``[N, C]``: the value of the per-bond array ``a [N, K]`` for each listed
    pair's bond slot; ``fill`` (if given) for pairs that share no bond."""
    n = clist.idx.shape[0]
    v = a[jnp.arange(n)[:, None], jnp.clip(clist.slot, 0, None)]
    return v if fill is None else jnp.where(clist.slot >= 0, v, fill)


def contact_force(x_ext, v_ext, clist, active, geom, contact: Contact, dim: int, smooth_width=None, rest=None,
                  pair_energy=False):
    """Return ``(f_spring [N, d], f_damp [N, d], potential)``; with
    ``pair_energy`` also ``e [N, C]``, each listed pair's spring potential at
    full weight, ``¼ k A δ²`` for every valid overlapping pair whatever its
    weight (``potential = Σ active · e``): what a change of the weights
    ``active`` adds to the potential at these positions
    (:func:`jaxsph.time.step.contact_activation`).

    ``smooth_width`` (differentiable mode): the overlap ``max(δ, 0)`` becomes
    a C¹ ramp (``δ²/2ε`` up to ``ε = smooth_width · r_c``, then
    ``δ - ε/2``) and the damper is switched on over the same ``ε``, so the
    contact force has a continuous slope and no force at ``δ ≤ 0``.
    ``rest [N, C]``: a per-pair rest length below ``r_c`` (or ``inf``)."""
    n = clist.idx.shape[0]
    j = clist.idx
    xij = x_ext[j] - x_ext[:n, None, :]
    r2 = jnp.sum(xij**2, axis=-1)
    pos = r2 > 0
    r = jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1.0)), 0.0)  # safe gradient at r = 0 (padding)
    rs = jnp.where(pos, r, 1.0)
    nhat = xij / rs[..., None]
    li = geom.spacing[:n, None]
    lj = geom.spacing[j]
    rc = 0.5 * (li + lj)
    if rest is not None:  # [N, C] per-pair rest length (bonded pairs: length when damage began)
        rc = jnp.minimum(rc, rest)
    delta = rc - r
    touching = clist.valid & (delta > 0)
    if smooth_width is None:
        switch = 1.0
        delta_all = jnp.where(touching, delta, 0.0)
    else:
        # C¹ ramp: 0 for δ ≤ 0, δ²/2ε up to ε, then δ - ε/2 (no force at touching)
        eps = smooth_width * rc
        dp_ = jnp.maximum(delta, 0.0)
        switch = jnp.clip(dp_ / eps, 0.0, 1.0)
        delta_all = jnp.where(touching, jnp.where(dp_ < eps, 0.5 * dp_**2 / eps, dp_ - 0.5 * eps), 0.0)
    on = (active > 0) & (delta > 0)
    delta = jnp.where(on, delta_all, 0.0)
    k = contact.stiffness * 2.0 / (li / geom.K_c[:n, None] + lj / geom.K_c[j])
    area = (li * lj) ** (0.5 * (dim - 1))
    vij = v_ext[j] - v_ext[:n, None, :]
    closing = jnp.maximum(-jnp.sum(vij * nhat, -1), 0.0)
    rho = 0.5 * (geom.rho_c[:n, None] + geom.rho_c[j])
    c = 0.5 * (geom.c_c[:n, None] + geom.c_c[j])
    qc = jnp.where(on, switch * rho * (contact.q1**2 * closing**2 + contact.q2 * c * closing), 0.0)
    area = area * active
    f_spring = -jnp.einsum("nc,nca->na", k * delta * area, nhat)
    f_damp = -jnp.einsum("nc,nca->na", qc * area, nhat)
    potential = 0.25 * jnp.sum(k * area * delta**2)  # each pair is listed twice
    if pair_energy:
        return f_spring, f_damp, potential, 0.25 * k * (li * lj) ** (0.5 * (dim - 1)) * delta_all**2
    return f_spring, f_damp, potential


def contact_weights(clist, br, D, geom, params):
    """``[N, C]`` contact weight of each listed pair (``active_pairs``): 1
    across no bond or a broken one, ``D`` across a damaged bond where the
    damage model weights contact by it, 0 across an intact one."""
    return active_pairs(clist, br | ~geom.mask, bond_values(D, geom.mask, "D") if params.damage.contact_damage else None)


def rest_lengths(clist, l_touch, geom, contact: Contact):
    """``[N, C]`` contact distance of each listed pair with
    ``contact.rest_length = at-damage`` (its bond's length when it first took
    damage, ``+inf`` for none or an undamaged bond), else ``None`` (the
    spacing)."""
    if not contact.rest_at_damage:
        return None
    return pair_bond_values(clist, bond_values(l_touch, geom.mask, "l_touch"), jnp.inf)


def contact_possible(clist, D, geom):
    """Whether the contact pass must run: some listed pair shares no bond
    (``slot < 0``, weight 1) or some bond is damaged (the weights of the
    bonded pairs are their bond's ``D`` or broken flag, both zero while
    ``D = 0``; a damaged pair's potential at full weight is needed by
    :func:`jaxsph.time.step.contact_activation` even before its weight is
    above 0).  Decided without computing the weights: the step skips the
    weights, the pair loop and the activation when this is False (one
    undamaged body)."""
    return jnp.any(clist.valid & (clist.slot < 0)) | jnp.any(geom.mask & (bond_values(D, geom.mask, "D") > 0))


def contact_search_radius(geom, static):
    lmax = jnp.max(geom.spacing)
    skin = static.contact_skin * lmax
    return lmax + skin, skin
