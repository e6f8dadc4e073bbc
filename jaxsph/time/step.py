"""The pure time step and chunked ``lax.scan`` (SPEC §3, thesis Table 7.4-1).

One step, ``n -> n+1`` (central difference / leapfrog; velocities at half
steps, positions at whole steps):

1. forces at ``n`` from ``σⁿ`` (with ``q^{n-1/2}``) and ``xⁿ``: TL-SPH
   internal force, contact, walls, hourglass control;
2. ``v^{n+1/2} = v^{n-1/2} + Δt a``, velocity boundary conditions;
3. ``u^{n+1} = uⁿ + Δt v^{n+1/2}``;
4. kinematics: ``F^{n+1}`` from displacements, ``Ḟ^{n+1/2}`` from
   velocities, ``l = Ḟ F_{mid}^{-1}``, ``d``, ``w``;
5. damage from the *previous* step's fields (``σⁿ`` without ``q``,
   ``d^{n-1/2}``) — before the constitutive update, where the thesis puts it;
6. constitutive update: Jaumann rate + radial return, bulk viscosity
   ``q^{n+1/2}``, energy (time-centred, closed form because ``p`` is linear
   in ``E``), EOS.

Each step checks the CFL condition and finiteness and records the *first*
violation (step, particle, field) in :class:`Errors`, which the driver reads
between chunks.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..boundaries import contact as _contact
from ..boundaries.walls import wall_force
from ..damage import bonds as _damage
from ..materials.eos.base import eos_bulk_modulus
from ..materials.plasticity import radial_return
from ..output.gauges import gauge_values
from ..solvers import tlsph
from ..sph import neighbours as _nb
from ..sph.ghosts import extend_scalar, extend_vector, extended_positions
from ..sph.linalg import det, deviator, inv

__all__ = ["Errors", "Carry", "step", "advance", "gauge_values", "energies", "NAN_FIELDS", "GAUGE_FIELDS"]

NAN_FIELDS = ("displacement", "velocity", "deviatoric stress", "pressure", "internal energy")


class Errors(eqx.Module):
    """First violation seen (``-1`` = none)."""

    cfl_step: jax.Array
    cfl_particle: jax.Array
    cfl_ratio: jax.Array  # Δt / Δt_stable at the violation
    nan_step: jax.Array
    nan_particle: jax.Array
    nan_field: jax.Array

    @staticmethod
    def none(dtype):
        m1 = jnp.asarray(-1, jnp.int32)
        return Errors(m1, m1, jnp.zeros((), dtype), m1, m1, m1)


class Carry(eqx.Module):
    state: object
    clist: object
    errors: Errors
    step: jax.Array  # int32 step counter


def contact_search_radius(geom, static):
    lmax = jnp.max(geom.spacing)
    skin = static.contact_skin * lmax
    return lmax + skin, skin


def initial_contact_list(state, geom, static, capacity=None):
    x = geom.X + state.u
    xe = extended_positions(x, geom)
    r, _ = contact_search_radius(geom, static)
    return _nb.build_contact_list(
        xe, static.n, geom.nbr, geom.mask, r,
        capacity=capacity or static.contact_capacity, cell_capacity=static.cell_capacity,
        table_size=static.hash_size)


def _per_body(static, fn, *arrays):
    """Apply ``fn(material_index, *slices)`` body by body and concatenate."""
    outs = []
    for start, stop, mi in static.body_slices:
        outs.append(fn(mi, *(a[start:stop] for a in arrays)))
    return tuple(jnp.concatenate(parts) for parts in zip(*outs))


def _material_moduli(params, static, state, J):
    """Per-particle ``(K_s, G, rho0)``."""
    def f(mi, J_, E_, p_, ep_):
        mat = params.materials[mi]
        K = eos_bulk_modulus(mat.eos, J_, E_, p_)
        G = mat.strength.shear_modulus(ep_, J_)
        return K, G, jnp.broadcast_to(mat.rho0, J_.shape)
    return _per_body(static, f, J, state.E, state.p, state.eps_p)


def step(carry: Carry, params, geom, static) -> Carry:
    """Advance one time step (pure)."""
    st = carry.state
    dt = params.dt
    n, dim = static.n, static.dim
    dtype = st.u.dtype
    eye = jnp.eye(dim, dtype=dtype)

    broken = _damage.broken(st.D, geom.mask)
    # a particle that has lost every bond keeps its last F and carries no
    # strength or tension (SPEC §2) — also in the differentiable mode: with the
    # weight floor alone such a particle keeps an F measured against neighbours
    # that have flown away (measured: a CFL stop at 7.6 µs at width 1e-5)
    lost = jnp.sum(geom.mask & ~broken, axis=1) == 0
    if static.damage == "none":  # bonds never change: reference correction
        wb = geom.mask.astype(dtype)
        L, gt = geom.L0, geom.gt0
    else:
        # a damaged bond counts with weight (1 - D) in *every* sum (force, F,
        # Ḟ, L): with the force alone scaled, a nearly broken bond still
        # strains its particles fully and crushes them (measured: J = 0.72 at
        # the spall plane, CFL stop); the consistent weight keeps the
        # corrected gradient exact for linear fields and tends continuously
        # to "the bond leaves every sum" as D -> 1.
        wb = geom.mask.astype(dtype) * (1.0 - st.D)
        if static.smooth:
            # differentiable mode: a broken bond keeps the weight floor
            # 0.05·width, so the correction matrix of a particle with few
            # bonds left never switches to its fallback in a jump; -> the
            # hard model as width -> 0
            # (not for a particle that has lost every bond, nor its partners:
            # the correction matrix would scale the floor back up to a full
            # bond — measured: 20 % off the hard trace at width 0.02)
            floor = 0.05 * params.damage.width
            lost_e = extend_scalar(lost, geom)
            keep = ~(lost[:, None] | lost_e[geom.nbr])
            wb = geom.mask.astype(dtype) * jnp.where(keep, floor + (1.0 - floor) * (1.0 - st.D), 0.0)
        # regularised where the intact bonds stop spanning the space (a
        # crack-face particle with a few bonds along one line): there M⁻¹
        # grows without bound and F jumps with every change of weight
        # (measured: J 1.007 -> 0.926 in one step, then a CFL stop in the
        # expanding ring); exact M⁻¹ while conditioning >= 0.3
        if static.softening == "reference":
            # the reference correction for every bond: damage scales F - I,
            # Ḟ and the force alike (no renormalisation of the weights, so a
            # particle held by a few damaged bonds does not measure the crack
            # opening as its own strain)
            L, gt = geom.L0, geom.gt0
        else:
            L = tlsph.correction_matrix(geom, wb, static.correction, regularise=dim > 1)
            gt = tlsph.corrected_gradient(geom, L)

    # ---- 1. forces at n --------------------------------------------------
    J = det(st.F)
    Finv = inv(st.F)
    sigma = st.cauchy(with_q=True)
    P = J[:, None, None] * jnp.einsum("nab,ncb->nac", sigma, Finv)  # J σ F^{-T}
    if static.damage != "none" and static.softening == "stress":
        # continuum-damage softening: the bond's force once more times (1 - D),
        # so a uniformly damaged particle transmits (1 - D) σ (with the weight
        # in L alone the correction cancels a uniform damage)
        fint = tlsph.internal_force(P, L, geom, wb * (1.0 - st.D))
    else:
        fint = tlsph.internal_force(P, L, geom, wb)

    x = geom.X + st.u
    xe = extended_positions(x, geom)
    ve = extend_vector(st.v, geom)
    clist = carry.clist
    f_spring = jnp.zeros_like(x)
    f_damp = jnp.zeros_like(x)
    pe = jnp.zeros((), dtype)
    if static.contact:
        r_s, skin = contact_search_radius(geom, static)
        clist = lax.cond(
            _nb.needs_rebuild(xe, clist, skin),
            lambda c: _nb.build_contact_list(
                xe, n, geom.nbr, geom.mask, r_s, capacity=c.idx.shape[1],
                cell_capacity=static.cell_capacity, table_size=static.hash_size, prev=c),
            lambda c: c,
            clist,
        )
        active = _contact.active_pairs(clist, broken | ~geom.mask,
                                        None if static.damage == "none" else st.D)
        rest = _contact.pair_bond_values(clist, st.l_touch, jnp.inf) if static.contact_rest == "at-damage" else None
        fs, fd, pe_c = _contact.contact_force(xe, ve, clist, active, geom, params, dim,
                                              params.damage.width if static.smooth else None, rest=rest)
        f_spring, f_damp, pe = f_spring + fs, f_damp + fd, pe + pe_c
    fs, fd, pe_w = wall_force(x, st.v, geom, params, dim)
    f_spring, f_damp, pe = f_spring + fs, f_damp + fd, pe + pe_w

    K_s, G, rho0 = _material_moduli(params, static, st, J)
    if static.hourglass:
        young = 9.0 * K_s * G / jnp.maximum(3.0 * K_s + G, 1e-30)
        young = jnp.where(G > 0, young, K_s)
        f_hg = tlsph.hourglass_force(st.F, xe, x, geom, wb, young, extend_scalar(young, geom),
                                     params.hourglass)
    else:
        f_hg = jnp.zeros_like(x)

    ftot = fint + f_spring + f_damp + f_hg

    # ---- 2-3. leapfrog ----------------------------------------------------
    v_free = st.v + dt * ftot / geom.mass[:, None]
    v_new = jnp.where(geom.bc_mask, geom.bc_value, v_free)
    if static.lock_transverse and dim > 1:
        v_new = v_new.at[:, 1:].set(0.0)
    v_mid = 0.5 * (st.v + v_new)
    # work of the constraint impulse m (v_new - v_free) at the mid-step velocity
    # (first order in Δt; ½ m (v_new² - v_free²) would add a spurious ½ m (Δt a)²)
    w_bc = jnp.sum(geom.mass[:, None] * (v_new - v_free) * v_mid)
    w_diss = -dt * jnp.sum(f_damp * v_mid)
    w_hg = -dt * jnp.sum(f_hg * v_mid)
    u_new = st.u + dt * v_new

    # ---- 4. kinematics ----------------------------------------------------
    ue = extend_vector(u_new, geom)
    vne = extend_vector(v_new, geom)
    F_new = jnp.where(lost[:, None, None], st.F, eye + tlsph.gradient_sum(ue, u_new, gt, geom, wb))
    Fdot = tlsph.gradient_sum(vne, v_new, gt, geom, wb)
    F_mid = 0.5 * (st.F + F_new)
    lgrad = jnp.einsum("nab,nbc->nac", Fdot, inv(F_mid))
    dr = 0.5 * (lgrad + jnp.swapaxes(lgrad, -1, -2))
    wr = 0.5 * (lgrad - jnp.swapaxes(lgrad, -1, -2))
    J_new = det(F_new)
    J_mid = 0.5 * (J + J_new)

    # ---- 5. damage (previous step's fields) -------------------------------
    D_new, flag_new, S_new, l_touch_new = _damage.update(st, geom, params, static, xe, x, J)

    # ---- 6. constitutive ----------------------------------------------------
    s_rot = st.s + dt * (jnp.einsum("nab,nbc->nac", wr, st.s) - jnp.einsum("nab,nbc->nac", st.s, wr))
    s_trial = s_rot + dt * 2.0 * G[:, None, None] * deviator(dr)
    trd = jnp.trace(dr, axis1=-2, axis2=-1)
    ell0 = geom.spacing[:n]
    ell = ell0 * J_mid ** (1.0 / dim)
    rho = rho0 / J_mid
    c = jnp.sqrt((K_s + 4.0 / 3.0 * G) / rho)
    q_new = jnp.where(trd < 0, rho * ell * (params.q1**2 * ell * trd**2 - params.q2 * c * trd), 0.0)
    dJ = J_new - J

    def const(mi, s_tr, ep, J_, Jn, Jm, E, p, q, d_, s_old, dJ_):
        mat = params.materials[mi]
        s1, ep1, _ = radial_return(mat.strength, s_tr, ep, Jn, dt)
        w_dev = dt * Jm * 0.5 * jnp.sum((s_old + s1) * d_, axis=(-2, -1))
        A1, B1 = mat.eos.coefficients(Jn)
        E1 = (E + w_dev - (0.5 * p + q) * dJ_ - 0.5 * A1 * dJ_) / (1.0 + 0.5 * B1 * dJ_)
        return s1, ep1, E1, A1 + B1 * E1

    s_new, ep_new, E_new, p_new = _per_body(
        static, const, s_trial, st.eps_p, J, J_new, J_mid, st.E, st.p, q_new, dr, st.s, dJ)

    # particles that lost every bond: no strength, no tension (SPEC §2)
    s_new = jnp.where(lost[:, None, None], 0.0, s_new)
    p_new = jnp.where(lost, jnp.maximum(p_new, 0.0), p_new)

    led = st.ledger
    ledger = type(led)(
        boundary_work=led.boundary_work + w_bc,
        contact_dissipated=led.contact_dissipated + w_diss,
        hourglass_work=led.hourglass_work + w_hg,
    )
    new = type(st)(
        t=st.t + dt, u=u_new, v=v_new, s=s_new, p=p_new, q=q_new, E=E_new, eps_p=ep_new,
        F=F_new, d=dr, D=D_new, flag=flag_new, S=S_new,
        t_break=jnp.where((D_new >= 1.0) & ~broken, st.t + dt, st.t_break), ledger=ledger,
        l_touch=l_touch_new,
    )

    # ---- checks -----------------------------------------------------------
    Qv = jnp.where(trd < 0, params.q2 * c + params.q1**2 * ell * jnp.abs(trd), 0.0)
    dt_stable = ell / (Qv + jnp.sqrt(Qv**2 + c**2))
    ratio = dt / dt_stable
    ratio = jnp.where(jnp.isfinite(ratio), ratio, 0.0)
    worst = jnp.argmax(ratio)
    err = carry.errors
    k = carry.step
    cfl_bad = (ratio[worst] > 1.0) & (err.cfl_step < 0)
    fields = (u_new, v_new, s_new, p_new, E_new)
    bad = jnp.stack([~jnp.all(jnp.isfinite(a.reshape(n, -1)), axis=1) for a in fields], axis=1)  # [N, 5]
    any_bad = jnp.any(bad)
    first_p = jnp.argmax(jnp.any(bad, axis=1))
    first_f = jnp.argmax(bad[first_p])
    nan_new = any_bad & (err.nan_step < 0)
    errors = Errors(
        cfl_step=jnp.where(cfl_bad, k, err.cfl_step),
        cfl_particle=jnp.where(cfl_bad, worst.astype(jnp.int32), err.cfl_particle),
        cfl_ratio=jnp.where(cfl_bad, ratio[worst], err.cfl_ratio),
        nan_step=jnp.where(nan_new, k, err.nan_step),
        nan_particle=jnp.where(nan_new, first_p.astype(jnp.int32), err.nan_particle),
        nan_field=jnp.where(nan_new, first_f.astype(jnp.int32), err.nan_field),
    )
    ke = 0.25 * jnp.sum(geom.mass[:, None] * (st.v**2 + v_new**2))
    # after a failed check the state is frozen at the last good step, so the
    # rest of the chunk cannot overwrite it (the driver writes that state)
    failed = (errors.cfl_step >= 0) | (errors.nan_step >= 0)
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), st, new)
    return Carry(state=new, clist=clist, errors=errors, step=k + 1), (pe, ke)


def energies(state, ke, pe, geom):
    """``[kinetic, internal, contact, hourglass, boundary_work]``.  Kinetic
    energy is the mean of the half-step values around the last force
    evaluation, ``pe`` the contact potential there; ``contact`` = spring
    potential + damper dissipation; ``hourglass`` = energy removed by
    hourglass forces; ``boundary_work`` = work done by boundary conditions."""
    ie = jnp.sum(geom.V0[: state.E.shape[0]] * state.E)
    led = state.ledger
    return jnp.stack([ke, ie, pe + led.contact_dissipated, led.hourglass_work, led.boundary_work])


def momentum(state, geom):
    return jnp.sum(geom.mass[:, None] * state.v, axis=0)


@eqx.filter_jit
def advance(carry: Carry, params, geom, static, n_outer: int, n_inner: int):
    """Run ``n_outer × n_inner`` steps; record after every ``n_inner`` steps.

    Returns ``(carry, records)`` with ``records = (t [n_outer], gauges
    [n_outer, Ng], energies [n_outer, 5], momentum [n_outer, d])``.
    """

    def inner(c, _):
        return step(c, params, geom, static)

    def outer(c, _):
        c, (pes, kes) = lax.scan(inner, c, None, length=n_inner)
        rec = (c.state.t, gauge_values(c.state, geom, params, static),
               energies(c.state, kes[-1], pes[-1], geom), momentum(c.state, geom))
        return c, rec

    return lax.scan(outer, carry, None, length=n_outer)


def advance_gauges(carry: Carry, params, geom, static, n_outer: int, n_inner: int, checkpoint: bool = True):
    """Differentiable run: like :func:`advance` but records only the gauges
    (``[n_outer, Ng]``) and, with ``checkpoint``, rematerialises each block of
    ``n_inner`` steps in the backward pass (``jax.checkpoint`` on the outer
    scan body): reverse-mode memory is ``n_outer`` carries plus one block of
    ``n_inner``, instead of one carry per step.  Not jitted (jit the caller).
    Returns ``(carry, gauges)``; the caller must check
    ``carry.clist.overflow`` (capacities are frozen: an overflow is an error).
    """

    def inner(c, _):
        c, _aux = step(c, params, geom, static)
        return c, None

    def block(c, _):
        c, _ = lax.scan(inner, c, None, length=n_inner)
        return c, gauge_values(c.state, geom, params, static)

    body = jax.checkpoint(block) if checkpoint else block
    return lax.scan(body, carry, None, length=n_outer)
