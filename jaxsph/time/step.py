"""The pure time step (theory §3, thesis Table 7.4-1).

One step, ``n -> n+1`` (central difference / leapfrog; velocities at half
steps, positions at whole steps), as named sub-steps::

    bw   = params.damage.bond_weights(...)   # bond weights, correction      theory §2, §5
    f    = forces(...)                       # TL-SPH, contact, walls, HG    theory §2, §6
    lf   = leapfrog(...)                     # v^{n+1/2}, u^{n+1}, BC work   theory §3
    kin  = kinematics(...)                   # F^{n+1}, Ḟ, d, w              theory §2
    dmg  = params.damage.update(...)         # from σⁿ, d^{n-1/2}            theory §5
    con  = constitutive(...)                 # Jaumann, return, q, E, EOS    theory §3, §4
    err  = check(...)                        # CFL, finiteness               theory §3

Damage is updated from the *previous* step's fields (``σⁿ`` without ``q``,
``d^{n-1/2}``), before the constitutive update, where the thesis puts it.
After a failed check the state is frozen at the last good step, so the rest
of the chunk cannot overwrite it (the driver writes that state).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from ..boundaries import contact as _contact
from ..boundaries.contact import contact_possible, contact_search_radius, contact_weights
from ..boundaries.walls import wall_force
from ..collectives import contact_forces as _halo_contact_forces
from ..collectives import global_errors, gsum
from ..damage.base import broken
from ..materials.eos.base import eos_bulk_modulus
from ..materials.material import body_material, per_body
from ..materials.plasticity import radial_return
from ..materials.point import MaterialPoint
from ..materials.thermal import plastic_work
from ..solvers import tlsph
from ..sph import neighbours as _nb
from ..sph.ghosts import extend_scalar, extend_vector, extended_positions, halo_of
from ..sph.linalg import det, deviator, inv, von_mises
from ..state import Carry
from .checks import check

__all__ = ["Carry", "step", "forces", "leapfrog", "kinematics", "constitutive", "initial_contact_list"]


def step(carry: Carry, params, geom, static, f_ext=None):
    """Advance one time step (pure).  Returns ``(carry, (pe, ke))``: the
    contact potential at the force evaluation and the kinetic energy (mean of
    the half-step values around it).  ``f_ext [N, d]`` (optional): an external
    force at step n added to the total (the interface force of a coupled
    step, :mod:`jaxsph.solvers.coupling`); its work is booked by the caller."""
    st, dt = carry.state, params.dt
    bw = params.damage.bond_weights(st, geom, static)
    f, clist = forces(st, bw, carry.clist, params, geom, static)
    if f_ext is not None:
        f = f._replace(total=f.total + f_ext)
    lf = leapfrog(st, f, params, geom, static)
    kin = kinematics(st, lf, bw, f.J, geom)
    D, flag, S, l_touch = params.damage.update(st, geom, params, static, f.xe, f.x, f.J)
    con = constitutive(st, kin, f, bw.lost, params, geom, static)
    new = type(st)(
        t=st.t + dt, u=lf.u, v=lf.v, s=con.s, p=con.p, q=con.q, E=con.E, eps_p=con.eps_p,
        F=kin.F, d=kin.d, D=D, flag=flag, S=S,
        # a model that leaves D as it was (NoDamage) breaks no bond: t_break is
        # passed through, not rewritten ([N, K] per step)
        t_break=st.t_break if D is st.D else jnp.where((D >= 1.0) & ~bw.broken, st.t + dt, st.t_break),
        l_touch=l_touch if params.contact.rest_at_damage else st.l_touch,
        ledger=type(st.ledger)(boundary_work=st.ledger.boundary_work + lf.w_bc,
                               contact_dissipated=st.ledger.contact_dissipated + lf.w_diss,
                               hourglass_work=st.ledger.hourglass_work + lf.w_hg,
                               damage_work=st.ledger.damage_work if D is st.D else
                               _damage_ledger(st, kin, f, lf, con, clist, D, l_touch, geom, params, static)),
        history={**con.history, **params.damage.advance_history(st, dt)},
    )
    errors = check(carry.errors, carry.step, dt, con.dt_stable, (lf.u, lf.v, con.s, con.p, con.E), static.n)
    if getattr(static, "axis_name", None) is not None:  # one shard (jaxsph.halo): the first violation of all
        errors = global_errors(carry.errors, errors, static)
    ke = gsum(0.25 * jnp.sum(geom.mass[:, None] * (st.v**2 + lf.v**2)), static)
    new = jax.tree_util.tree_map(lambda a, b: a if a is b else jnp.where(errors.failed, a, b), st, new)
    return Carry(state=new, clist=clist, errors=errors, step=carry.step + 1), (f.pe, ke)


def _damage_ledger(st, kin, f, lf, con, clist, D, l_touch, geom, params, static):
    """The ledger's ``damage_work`` after this step: the last plus
    :func:`damage_work`, less :func:`contact_activation`, plus
    :func:`softening_work` where the force is softened (summed in this order,
    so the ledger of an unsoftened run is what it was before that term)."""
    w = (st.ledger.damage_work + damage_work(st, kin, f, con, geom, static, params.dt)
         - contact_activation(f, clist, D, st.l_touch, l_touch, geom, params, static))
    return w if lf.w_soft is None else w + lf.w_soft


# ---- forces at n (theory §2 momentum, §6 contact) ---------------------------

class Forces(NamedTuple):
    total: jax.Array  # [N, d]
    damp: jax.Array  # [N, d] contact and wall dampers (dissipative)
    hourglass: jax.Array  # [N, d]
    pe: jax.Array  # contact and wall spring potential
    J: jax.Array  # [N] det Fⁿ
    x: jax.Array  # [N, d] positions xⁿ
    xe: jax.Array  # [Ne, d]
    K_s: jax.Array  # [N] bulk modulus
    G: jax.Array  # [N] shear modulus
    rho0: jax.Array  # [N]
    active: jax.Array | None = None  # [N, C] contact weights at n (None without particle contact)
    pair_pe: jax.Array | None = None  # [N, C] each listed pair's spring potential at full weight
    # [N, d] internal force of the bond weight that the softening takes out of the force (weights
    # wb - force_weight; None where the force weight is wb): not applied, its work is booked
    # (softening_work)
    softened: jax.Array | None = None
    # particle contact computed at n (contact_possible; None without particle contact)
    contact_on: jax.Array | None = None


def forces(st, bw, clist, params, geom, static):
    """Forces at step n from ``σⁿ`` (with ``q^{n-1/2}``) and ``xⁿ``: the TL-SPH
    internal force ``Σ_j w_ij V0_i V0_j (P_i g̃_ij - P_j g̃_ji)`` (PK1
    ``P = J σ F^{-T}``), contact between particles that share no intact bond,
    walls and hourglass control.  Returns ``(Forces, contact list)``."""
    dim = static.dim
    J = det(st.F)
    sigma = st.cauchy(with_q=True)
    if geom.F0 is None:
        P = J[:, None, None] * jnp.einsum("nab,ncb->nac", sigma, inv(st.F))  # J σ F^{-T}
    else:  # updated reference: PK1 relative to it, F_rel = F F0^{-1}
        F_rel = relative_F(st.F, geom)
        P = det(F_rel)[:, None, None] * jnp.einsum("nab,ncb->nac", sigma, inv(F_rel))
    wf = params.damage.force_weight(bw, st.D)
    fint = tlsph.internal_force(P, bw.L, geom, wf)
    # the part of the bond force that the softening removed (damage.softening = stress): a
    # ledger term only (softening_work); a model whose force weight is the bond weight itself
    # (connectivity, reference, no damage) returns bw.wb, and then nothing is computed
    f_soft = None if wf is bw.wb else tlsph.internal_force(P, bw.L, geom, bw.wb - wf)

    x = geom.X + st.u
    xe = extended_positions(x, geom)
    f_spring = jnp.zeros_like(x)
    f_damp = jnp.zeros_like(x)
    pe = jnp.zeros((), st.u.dtype)
    active = pair_pe = contact_on = None
    if static.contact and halo_of(geom) is not None:  # one shard (jaxsph.halo)
        fs, fd, pe_c, clist, active, pair_pe, contact_on = _halo_contact_forces(st, bw, clist, params, geom, static, x)
        f_spring, f_damp, pe = f_spring + fs, f_damp + fd, pe + pe_c
    elif static.contact:
        clist = _rebuilt_contact_list(xe, clist, geom, static)
        contact_on = contact_possible(clist, st.D, geom)
        fs, fd, pe_c, active, pair_pe = _contact_forces(st, bw, xe, clist, contact_on, params, geom, dim)
        f_spring, f_damp, pe = f_spring + fs, f_damp + fd, pe + pe_c
    fs, fd, pe_w = wall_force(x, st.v, geom, params.contact, dim, st.F)
    f_spring, f_damp, pe = f_spring + fs, f_damp + fd, pe + gsum(pe_w, static)

    K_s, G, rho0 = _material_moduli(params, static, st, J, body_material(geom))
    f_hg = jnp.zeros_like(x) if params.hourglass is None else _hourglass(st, bw, params, geom, x, xe, K_s, G, J, rho0)
    total = fint + f_spring + f_damp + f_hg
    return Forces(total, f_damp, f_hg, pe, J, x, xe, K_s, G, rho0, active, pair_pe, f_soft, contact_on), clist


def _contact_forces(st, bw, xe, clist, contact_on, params, geom, dim):
    """Particle contact (theory §6) where some listed pair shares no bond or
    some bond is damaged (``contact_on``, :func:`contact_possible`); exactly
    zero force and potential otherwise (every listed pair held by an intact
    bond, as in one undamaged body), without the weights or the pair loop.
    Returns ``(f_spring, f_damp, pe, active [N, C], e [N, C])`` (``active``
    the pairs' weights, ``e``: ``contact_force(..., pair_energy=True)``; both
    zero when skipped)."""
    def on(_):
        active = contact_weights(clist, bw.broken, st.D, geom, params)
        rest = _contact.rest_lengths(clist, st.l_touch, geom, params.contact)
        out = _contact.contact_force(xe, extend_vector(st.v, geom), clist, active, geom, params.contact, dim,
                                     params.damage.smooth_width, rest=rest, pair_energy=True)
        return out[:3] + (active, out[3])

    def off(_):
        z, zc = jnp.zeros_like(st.u), jnp.zeros(clist.idx.shape, st.u.dtype)
        return z, z, jnp.zeros((), st.u.dtype), zc, zc
    return lax.cond(contact_on, on, off, None)


def _rebuilt_contact_list(xe, clist, geom, static):
    """The contact list, rebuilt when a particle has moved half the skin."""
    r_s, skin = contact_search_radius(geom, static)
    return lax.cond(
        _nb.needs_rebuild(xe, clist, skin),
        lambda c: _nb.build_contact_list(
            xe, static.n, geom.nbr, geom.mask, r_s, capacity=c.idx.shape[1],
            cell_capacity=static.cell_capacity, table_size=static.hash_size, prev=c),
        lambda c: c,
        clist,
    )


def _hourglass(st, bw, params, geom, x, xe, K_s, G, J, rho0):
    young = 9.0 * K_s * G / jnp.maximum(3.0 * K_s + G, 1e-30)
    young = jnp.where(G > 0, young, K_s)
    hg = params.hourglass
    dX = None
    if geom.F0 is None:
        F = st.F
    elif hg.original:  # the error against the original configuration, never reset by an update
        F, dX = st.F, geom.dX00
    else:
        F = relative_F(st.F, geom)
    f = tlsph.hourglass_force(F, xe, x, geom, bw.wb, young, extend_scalar(young, geom), hg.alpha, dX)
    if hg.viscous is not None:
        # Ḟ relative to the bonds' reference from v^{n-1/2}, as F from the displacements
        ve = extend_vector(st.v, geom)
        Fdot = tlsph.gradient_sum(ve, st.v, bw.gt, geom, bw.wb)
        rho = rho0 / J
        Z = jnp.sqrt((K_s + 4.0 / 3.0 * G) * rho)  # ρ c
        f = f + tlsph.hourglass_viscous_force(Fdot, ve, st.v, xe, x, geom, bw.wb, Z, extend_scalar(Z, geom),
                                              hg.viscous)
    return f


def relative_F(F, geom):
    """``F F0^{-1}``: the deformation gradient relative to the updated reference."""
    return jnp.einsum("nab,nbc->nac", F, inv(geom.F0))


# ---- leapfrog (theory §3) -----------------------------------------------------

class Leapfrog(NamedTuple):
    v: jax.Array  # [N, d] v^{n+1/2}
    u: jax.Array  # [N, d] u^{n+1}
    w_bc: jax.Array  # work of the velocity constraints
    w_diss: jax.Array  # energy removed by dampers
    w_hg: jax.Array  # energy removed by hourglass control
    w_soft: jax.Array | None = None  # softening_work (None without a softened force)


def leapfrog(st, f: Forces, params, geom, static):
    """``v^{n+1/2} = v^{n-1/2} + Δt a`` with the prescribed velocity
    components, ``u^{n+1} = uⁿ + Δt v^{n+1/2}``; the ledger's work terms."""
    dt = params.dt
    v_free = st.v + dt * f.total / geom.mass[:, None]
    v_new = jnp.where(geom.bc_mask, geom.bc_value, v_free)
    if static.lock_transverse and static.dim > 1:
        v_new = v_new.at[:, 1:].set(0.0)
    v_mid = 0.5 * (st.v + v_new)
    # work of the constraint impulse m (v_new - v_free) at the mid-step velocity
    # (first order in Δt; ½ m (v_new² - v_free²) would add a spurious ½ m (Δt a)²)
    w_bc = gsum(jnp.sum(geom.mass[:, None] * (v_new - v_free) * v_mid), static)
    w_diss = gsum(-dt * jnp.sum(f.damp * v_mid), static)
    w_hg = gsum(-dt * jnp.sum(f.hourglass * v_mid), static)
    w_soft = None if f.softened is None else softening_work(f.softened, v_mid, dt, static)
    return Leapfrog(v_new, st.u + dt * v_new, w_bc, w_diss, w_hg, w_soft)


# ---- kinematics (theory §2) ---------------------------------------------------

class Kinematics(NamedTuple):
    F: jax.Array  # [N, d, d] F^{n+1}
    d: jax.Array  # [N, d, d] rate of deformation d^{n+1/2}
    w: jax.Array  # [N, d, d] spin
    J_new: jax.Array  # [N]
    J_mid: jax.Array  # [N]


def kinematics(st, lf: Leapfrog, bw, J, geom):
    """``F^{n+1} = I + Σ_j w V0_j (u_j - u_i) ⊗ g̃_ij`` (a particle that has
    lost every bond keeps its last ``F``), ``Ḟ`` likewise from velocities,
    ``l = Ḟ F_mid^{-1}``, ``d = sym l``, ``w = skew l``."""
    eye = jnp.eye(st.F.shape[-1], dtype=st.u.dtype)
    u = lf.u if geom.u_ref is None else lf.u - geom.u_ref
    F_new = eye + tlsph.gradient_sum(extend_vector(u, geom), u, bw.gt, geom, bw.wb)
    Fdot = tlsph.gradient_sum(extend_vector(lf.v, geom), lf.v, bw.gt, geom, bw.wb)
    if geom.F0 is not None:  # updated reference: F = F_rel F0, Ḟ = Ḟ_rel F0
        F_new = jnp.einsum("nab,nbc->nac", F_new, geom.F0)
        Fdot = jnp.einsum("nab,nbc->nac", Fdot, geom.F0)
    F_new = jnp.where(bw.lost[:, None, None], st.F, F_new)
    F_mid = 0.5 * (st.F + F_new)
    lgrad = jnp.einsum("nab,nbc->nac", Fdot, inv(F_mid))
    dr = 0.5 * (lgrad + jnp.swapaxes(lgrad, -1, -2))
    wr = 0.5 * (lgrad - jnp.swapaxes(lgrad, -1, -2))
    J_new = det(F_new)
    return Kinematics(F_new, dr, wr, J_new, 0.5 * (J + J_new))


# ---- constitutive update (theory §3, §4) --------------------------------------

class Constitutive(NamedTuple):
    s: jax.Array
    eps_p: jax.Array
    E: jax.Array
    p: jax.Array
    q: jax.Array
    dt_stable: jax.Array  # [N] the CFL step with the bulk viscosity folded in (DYNA)
    history: dict


def constitutive(st, kin: Kinematics, f: Forces, lost, params, geom, static):
    """Jaumann rate and radial return of the deviatoric stress, bulk
    viscosity ``q^{n+1/2}``, the time-centred energy equation (closed form:
    every EOS is linear in E), the EOS; particles that have lost every bond
    carry no strength and no tension (theory §2)."""
    dt, dim, n = params.dt, static.dim, static.n
    s, wr, dr = st.s, kin.w, kin.d
    s_rot = s + dt * (jnp.einsum("nab,nbc->nac", wr, s) - jnp.einsum("nab,nbc->nac", s, wr))
    s_trial = s_rot + dt * 2.0 * f.G[:, None, None] * deviator(dr)
    trd = jnp.trace(dr, axis1=-2, axis2=-1)
    ell = geom.spacing[:n] * kin.J_mid ** (1.0 / dim)
    rho = f.rho0 / kin.J_mid
    c = jnp.sqrt((f.K_s + 4.0 / 3.0 * f.G) / rho)
    q_new = jnp.where(trd < 0, rho * ell * (params.q1**2 * ell * trd**2 - params.q2 * c * trd), 0.0)
    names = tuple(st.history)

    def one(mi, s_tr, ep, J_, Jn, Jm, E, p, q, d_, s_old, dJ_, *hist):
        mat = params.materials[mi]
        pt = MaterialPoint(eps_p=ep, rate=jnp.zeros_like(ep), J=Jn, E=E, p=p, history=dict(zip(names, hist)))
        s1, ep1, dep = radial_return(mat.strength, s_tr, pt, dt)
        w_dev = dt * Jm * 0.5 * jnp.sum((s_old + s1) * d_, axis=(-2, -1))
        A1, B1 = mat.eos.coefficients(Jn)
        E1 = (E + w_dev - (0.5 * p + q) * dJ_ - 0.5 * A1 * dJ_) / (1.0 + 0.5 * B1 * dJ_)
        h1 = dict(mat.strength.advance_history(pt, dep, s1, dt))
        if mat.thermal is not None:  # plastic work, shock (viscous) heating, isentropic change
            w_p = plastic_work(Jn, von_mises(s1), dep)
            h1["temperature"] = mat.thermal.advance(pt.T, w_p, -q * dJ_, B1 * Jn, dJ_, Jm, mat.rho0)
        return (s1, ep1, E1, A1 + B1 * E1, *(h1.get(k, pt.history[k]) for k in names))

    out = per_body(static, one, s_trial, st.eps_p, f.J, kin.J_new, kin.J_mid, st.E, st.p, q_new, dr, s,
                    kin.J_new - f.J, *(st.history[k] for k in names), mat=body_material(geom))
    s_new, ep_new, E_new, p_new = out[:4]
    s_new = jnp.where(lost[:, None, None], 0.0, s_new)
    p_new = jnp.where(lost, jnp.maximum(p_new, 0.0), p_new)
    Qv = jnp.where(trd < 0, params.q2 * c + params.q1**2 * ell * jnp.abs(trd), 0.0)
    dt_stable = ell / (Qv + jnp.sqrt(Qv**2 + c**2))
    return Constitutive(s_new, ep_new, E_new, p_new, q_new, dt_stable, dict(zip(names, out[4:])))


# ---- damage work (theory §5) ------------------------------------------------------

def damage_work(st, kin: Kinematics, f: Forces, con: Constitutive, geom, static, dt):
    """Energy released this step by the change of bond weights (the ledger's
    ``damage_work``).

    The energy equation books ``ΔE = w_dev - (p̄ + q) ΔJ`` (``p̄`` the mean of
    the old and new pressure) with ``ΔJ = det F^{n+1} - det Fⁿ``.  ``F`` is
    a weighted sum over the bonds, so ``ΔJ`` has a part from the motion,
    ``Δt J^{n+1/2} tr d`` (the rate the forces do work against), and a part
    from the bond weights that changed with the damage, which no force did
    work for: without this term the energy balance of a fracturing body
    drifts (measured: Mock–Holt 2-D, 4 mm, +5.3 % during the break-up,
    -0.6 % with it; docs/problems.md, *Mock–Holt*).  Booked for the particles with a
    bond whose weight may have changed since the last step (``0 < D`` and
    not broken before the last step), ``Σ V0 (p̄ + q) (ΔJ - Δt J tr d)``:
    positive when damage lets a loaded particle relax, negative when the
    changed weights compress a particle under pressure (the weakly held
    particles of Mock–Holt's damaged zones: about −6 % of the initial
    energy)."""
    n = static.n
    V0 = geom.V0[:n] if geom.V00 is None else geom.V00
    changing = jnp.any(geom.mask & (st.D > 0) & (st.t_break >= st.t), axis=1)
    dJ = kin.J_new - f.J
    dJ_motion = dt * kin.J_mid * jnp.trace(kin.d, axis1=-2, axis2=-1)
    pbar = 0.5 * (st.p + con.p) + con.q
    return gsum(jnp.sum(jnp.where(changing, V0 * pbar * (dJ - dJ_motion), 0.0)), static)


def softening_work(f_soft, v_mid, dt, static):
    """Energy that the stress softening keeps out of the motion this step
    (booked in the ledger's ``damage_work``; ``damage.softening = stress``).

    With the stress softening a bond's force has the weight ``wf = wb (1 -
    D)`` (``StressSoftening.force_weight``: nominal stress ``(1 - D) σ``),
    but ``F``, ``Ḟ`` and so the energy equation keep the bond weight ``wb =
    1 - D``: the stress power ``Σ V0 P : Ḟ`` booked into ``E`` is the work
    against the force with weights ``wb``, of which the applied force,
    with weights ``wf``, takes only its part out of the kinetic energy.  The
    internal force is linear in the weights, so the difference is the force
    of the weights ``wb - wf = wb D`` (``Forces.softened``, not applied), and
    ``K + E`` gains ``-Δt Σ f_soft · v`` per step that no force paid for.
    This term books ``Δt Σ_i f_soft,i · v_i`` with the mid-step velocity of
    the leapfrog (``½ (v^{n-1/2} + v^{n+1/2})``, as the kinetic energy and
    the hourglass work are booked), so that the sum closes; it is negative
    while a softened zone opens (the energy equation books the effective
    stress' work on the opening).  Measured on Panov 1-D with
    ``cochran-banner-nonlocal`` (traction gate, stress softening, ℓ_c 1 mm,
    overstress 0.5, 10 µs): the largest |balance error| was 2.45 % / 2.59 %
    at 0.05 / 0.025 mm without it (+2.24 % / +2.20 % at the end), 0.225 % /
    0.110 % with it (the impact's, before any damage; the old law's are the
    same; +0.056 % / +0.029 % at the end; across the spall, 3 µs to the
    end, +0.078 % at 0.05 mm and +0.039 % at Δt/2: the integration's error;
    tests/test_energy_nonlocal.py).
    The contact weights that damage changes are booked already
    (:func:`contact_activation`).  The 2-D ring with the stress softening
    (which stops on the CFL check near 3 µs at Δt/4): 17.9 % → 0.47 % at
    Δt/4; at the default Δt 7.5 % → 5.0 % by 14.6 µs, a rest that falls
    with Δt (3.4 / 1.4 / 0.47 % at 2.75 µs at Δt, Δt/2, Δt/4), the
    integration's error in its crushed particles.  A diagnostic:
    nothing of the step reads it (``f_soft`` is computed only where the
    force weight differs from the bond weight: one more internal-force sum
    per step, about +15 % wall time per step of the 1-D Panov run, measured
    on a shared 2-core CPU)."""
    return gsum(dt * jnp.sum(f_soft * v_mid), static)


def contact_activation(f: Forces, clist, D, l_touch, l_touch_new, geom, params, static):
    """Energy put into the contact springs this step by the change of their
    weights (booked with the opposite sign in the ledger's ``damage_work``).

    A pair held by a damaged bond has the contact weight ``D``
    (:func:`contact_weights`).  When ``D`` rises while the pair overlaps, the
    spring's potential ``D · ¼ k A δ²`` rises at fixed positions, and no
    force does work for it (measured: 1-D Panov, +0.83 % of the initial
    energy of the +1.09 % by which the balance moved at the spall; +3.32 of
    +3.81 % at half the spacing — docs/validation.md, *Energy balance with damage*).  Booked as
    ``Σ (w(D^{n+1}) - w(Dⁿ)) e(xⁿ)`` over the listed pairs (``e`` the pair's
    potential at full weight at the force evaluation, ``Forces.pair_pe``);
    the same for a bond that breaks (weight 0 → 1) when contact is not
    weighted by ``D``.  Taken at ``xⁿ`` rather than ``x^{n+1}``: first order
    in Δt, as the integration.  With ``contact.rest_length = at-damage`` a
    bond whose damage begins this step gets its rest length, its length now
    (``l_touch``): its pair's overlap is then zero, and so is its activation
    (its ``e``, taken with the spacing as rest length, is not its potential)."""
    if f.pair_pe is None:
        return jnp.zeros((), f.pe.dtype)

    def on(_):
        w_new = contact_weights(clist, broken(D, geom.mask), D, geom, params)
        e = f.pair_pe
        if params.contact.rest_at_damage:
            fresh = jnp.isfinite(l_touch_new) & ~jnp.isfinite(l_touch)
            e = jnp.where(_contact.pair_bond_values(clist, fresh, False), 0.0, e)
        return gsum(jnp.sum((w_new - f.active) * e), static)
    # contact skipped at n: every pair's e is 0, and so is the activation
    return lax.cond(f.contact_on, on, lambda _: jnp.zeros((), f.pe.dtype), None)


# ---- helpers ------------------------------------------------------------------

def _material_moduli(params, static, state, J, mat=None):
    """Per-particle ``(K_s, G, rho0)``."""
    names = tuple(state.history)

    def f(mi, J_, E_, p_, ep_, *hist):
        mat = params.materials[mi]
        K = eos_bulk_modulus(mat.eos, J_, E_, p_)
        pt = MaterialPoint(eps_p=ep_, rate=jnp.zeros_like(ep_), J=J_, E=E_, p=p_, history=dict(zip(names, hist)))
        G = mat.strength.shear_modulus(pt)
        return K, G, jnp.broadcast_to(mat.rho0, J_.shape)
    return per_body(static, f, J, state.E, state.p, state.eps_p, *(state.history[k] for k in names), mat=mat)


def initial_contact_list(state, geom, static, capacity=None):
    x = geom.X + state.u
    xe = extended_positions(x, geom)
    r, _ = contact_search_radius(geom, static)
    return _nb.build_contact_list(
        xe, static.n, geom.nbr, geom.mask, r,
        capacity=capacity or static.contact_capacity, cell_capacity=static.cell_capacity,
        table_size=static.hash_size)
