"""Coupling of updated-Lagrangian SPH (detonation products) to TL-SPH bodies
(a fracturing case): theory §6–§7 (the mixed
Eulerian/Lagrangian idea of the thesis §3.6, §6.2).

**The interface force.**  Every TL particle ``j`` within ``κ h_i`` of a UL
particle ``i`` (current configuration, :func:`build_cross_list`) acts in
``i``'s SPH sums as a *mirror* of ``i`` filling ``j``'s current volume
``V_j = V0_j J_j``: mass ``ρ_i V_j``, pressure ``p_i``, normal velocity
``2 v_j - v_i`` (the moving-wall ghost; Monaghan 2005 §5, Adami et al. 2012).
With the UL solver's pair form (:class:`~jaxsph.solvers.ulsph.VolumeForm`)
that gives, with ``G_ij = ∇_i W(x_i - x_j, h_i)``::

    pressure      f_ij = -m_i V_j (2 p_i/ρ_i) G_ij
    continuity    dρ_i/dt += 2 ρ_i V_j (v_i - v_j)·G_ij
    viscosity     f_ij += -m_i ρ_i V_j Π_ij G_ij,   Π_ij from 2(v_i - v_j) (ρ_i, c_i, h_i)
                  de_i/dt += ρ_i V_j Π_ij (v_i - v_j)·G_ij
    penalty       f_ij += k ℓ̄^{d-2} max(r_c - r, 0) n_ij,  r_c = γ (ℓ_j + ℓ0_i)/2

and ``f_ji = -f_ij`` on the TL particle: momentum is conserved pair by pair
(to round-off).  Energy: the pressure force's work on the pair,
``f_ij·(v_i - v_j)``, is exactly what the continuity term puts into ``i``'s
internal energy through ``p dV`` (semi-discrete), the viscous work goes into
``i``'s heat, and the penalty spring is conservative (its potential is booked
as the interface energy).  A uniform pressure next to a wall is in
equilibrium (the mirror completes ``i``'s kernel sum), which a penalty force
alone does not give.

- **Why the mirror and not a contact spring only**: the pressure coupling
  transmits the products' pressure at any expansion, whatever their
  spacing (variable h: ``G`` uses the product particle's own ``h_i``); the
  penalty spring is only the backstop against penetration (a product
  particle that reaches ``r < r_c`` of a case particle is pushed back; on an
  intact lattice the gap between two case particles is ``≤ ℓ/2`` from both,
  inside ``r_c``, so no product particle passes an intact wall).
- **Venting**: nothing ties a product particle to its side of the wall; once
  bonds break and a crack opens wider than ``2 r_c``, products flow through
  it.
- The stiffness ``k`` (a modulus, Mbar) is the interface's
  ``interface.stiffness`` times ``ρ0 D²`` of the explosive by default
  (1.09 Mbar for Comp B); a product particle's spring frequency is then
  about ``1.4/ℓ`` (cm/µs), well inside the leapfrog's limit at the
  detonation's CFL step.

**The coupled step** (one Δt for both, the smaller of the two CFL steps):
UL neighbours and rates at n; the cross list; the interface forces at n
(positions xⁿ, velocities v^{n-½} in Π); the TL step of
:func:`jaxsph.time.step.step` with ``f_ext``; the UL update
:func:`jaxsph.solvers.ulsph.integrate` with ``f_ext`` and the interface's
continuity/heating terms (:class:`~jaxsph.solvers.ulsph.Coupling`, with the
TL velocities at n+½ and n).  The TL-only and UL-only steps are unchanged
(``f_ext = None``, ``coupling = None``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..sph.ghosts import extend_scalar, extend_vector, extended_positions, make_ghosts
from ..sph.linalg import det
from ..sph.multilevel import build_cross_levels, n_levels_for
from ..sph.neighbours import _compact, _hash, _list_counts, _scan_buckets
from ..time import step as tlstep
from ..time.checks import check
from ..time.driver import TLSolver
from ..time.loop import SimulationError, block_scan, chunk_capacity, chunk_plan, first_failed_step, grown, run_chunks
from ..time.scan import total_energy
from ..time.scan import energies as tl_energies
from ..time.ul_driver import ULSolver
from . import ulsph

__all__ = ["CrossList", "build_cross_list", "Interface", "interface_forces", "CoupledCarry", "CoupledSimulation",
           "coupled_step", "advance_coupled", "couple", "CoupledSolver", "run_coupled", "CoupledResult"]


# ---- cross neighbour list: UL particles (queries) against TL particles ---------

class CrossList(eqx.Module):
    """``idx [Nu, C]`` TL partner (padding 0), ``valid [Nu, C]``; the positions
    at the build ``xq_build [Nu, d]``, ``xt_build [Nt, d]``; ``r_build``;
    ``overflow``, ``max_count``, ``n_builds``."""

    idx: jax.Array
    valid: jax.Array
    xq_build: jax.Array
    xt_build: jax.Array
    r_build: jax.Array
    overflow: jax.Array
    max_count: jax.Array
    n_builds: jax.Array


def build_cross_list(xq, xt, r_search, *, capacity, cell_capacity, table_size, prev=None) -> CrossList:
    """Every target ``xt [Nt, d]`` within ``r_search`` of each query ``xq [Nu,
    d]`` (hashed cell list of cell size ``r_search``, fixed capacities, an
    overflow flag as :func:`jaxsph.sph.neighbours.build_contact_list`)."""
    nq, d = xq.shape
    nt = xt.shape[0]
    cell = r_search
    ht = _hash(jnp.floor(xt / cell).astype(jnp.int32), table_size)
    order = jnp.argsort(ht)
    hs = ht[order]
    offsets = jnp.array(list(itertools.product((-1, 0, 1), repeat=d)), jnp.int32)
    hn = _hash(jnp.floor(xq / cell).astype(jnp.int32)[:, None, :] + offsets[None], table_size)  # [Nu, M]
    posc, in_bucket, bucket_over = _scan_buckets(hs, hn, cell_capacity, nt)
    cand = order[posc].reshape(nq, -1)
    r = jnp.linalg.norm(xt[cand] - xq[:, None, :], axis=-1)
    ok = in_bucket.reshape(nq, -1) & (r < r_search)
    idx, valid, count = _compact(cand, ok, capacity, jnp.zeros(nq, cand.dtype))
    idx = idx.astype(jnp.int32)
    overflow, max_count, n_builds = _list_counts(count, bucket_over, capacity, prev)
    return CrossList(idx=idx, valid=valid, xq_build=xq, xt_build=xt, r_build=jnp.asarray(r_search, xq.dtype),
                     overflow=overflow, max_count=max_count, n_builds=n_builds)


# ---- the interface ----------------------------------------------------------------

class Interface(eqx.Module):
    """Interface constants: penalty modulus ``stiffness`` (Mbar), rest-distance
    factor ``gamma`` (``r_c = γ (ℓ_j + ℓ0_i)/2``), viscosity ``alpha``,
    ``beta``; ``enabled`` switches the whole coupling off (the two solvers
    then run side by side, uncoupled: a test device).

    Symmetry planes: ``ghost_src [G]``, ``ghost_sign [G, d]``,
    ``ghost_offset [G, d]`` are mirror images of *every* TL particle through
    the planes (:func:`jaxsph.sph.ghosts.make_ghosts` with an infinite band,
    as the UL solver's own ghosts; extended by the ``extend_*`` functions of
    :mod:`jaxsph.sph.ghosts`), appended to the TL targets of the cross list:
    a product particle then meets the case across a plane as it would the
    other half of the full problem, and the force on an image is reflected
    back onto its source (:func:`_fold`).  ``G = 0``: no planes.  (Not the
    TL body's own ghosts, which are only those within a bond's reach.)"""

    stiffness: jax.Array
    gamma: jax.Array
    alpha: jax.Array
    beta: jax.Array
    ghost_src: jax.Array
    ghost_sign: jax.Array
    ghost_offset: jax.Array
    enabled: bool = eqx.field(static=True, default=True)


def _fold(f, ip, n):
    """``[Nt + G, d] -> [Nt, d]``: the force on each image, reflected, added
    to its source (the force the source feels from the mirrored product
    particle)."""
    if ip.ghost_src.shape[0] == 0:
        return f
    return f[:n].at[ip.ghost_src].add(f[n:] * ip.ghost_sign)


class InterfaceForces(NamedTuple):
    f_ul: jax.Array  # [Nu, d]
    f_tl: jax.Array  # [Nt, d]
    pe: jax.Array  # penalty potential
    G: jax.Array  # [Nu, C, d]
    w_rho: jax.Array  # [Nu, C]
    w_heat: jax.Array  # [Nu, C]
    dt_stable: jax.Array  # [Nu] 1/ω of the penalty springs


def interface_radius(h_ul, ell_tl_max, ell0_ul_max, kernel, ip):
    """Largest distance at which a UL–TL pair interacts."""
    return jnp.maximum(kernel.kappa * jnp.max(h_ul), ip.gamma * 0.5 * (ell_tl_max + ell0_ul_max))


def interface_forces(ul_st, c_ul, ulp, ulg, uls, x_tl, v_tl, V_tl, ell_tl, xl: CrossList, ip: Interface):
    """Pair forces between UL particles and their listed TL partners (module
    docstring).  ``V_tl [Nt]`` current volumes, ``ell_tl [Nt]`` lattice
    spacings of the TL particles."""
    j = xl.idx
    valid = xl.valid
    dim = uls.dim
    dx = jnp.where(valid[..., None], ul_st.x[:, None, :] - x_tl[j], 0.0)  # x_i - x_j
    r2 = jnp.sum(dx * dx, axis=-1)
    pos = valid & (r2 > 0)
    r = jnp.sqrt(jnp.where(pos, r2, 1.0))
    h = ul_st.h[:, None]
    G = ulp.kernel.grad(dx, h) * valid[..., None].astype(dx.dtype)
    Vj = jnp.where(valid, V_tl[j], 0.0)
    rho, p = ul_st.rho[:, None], ul_st.p[:, None]
    vij = jnp.where(valid[..., None], ul_st.v[:, None, :] - v_tl[j], 0.0)
    vr2 = 2.0 * jnp.sum(vij * dx, axis=-1)  # mirror: relative velocity 2 (v_i - v_j)
    mu = jnp.where((vr2 < 0) & valid, h * vr2 / (r2 + 0.01 * h**2), 0.0)
    Pi = (-ip.alpha * c_ul[:, None] * mu + ip.beta * mu**2) / rho
    coef = Vj * (2.0 * p / rho + rho * Pi)  # [Nu, C]: accel_i = -Σ coef G
    m_i = ulg.mass[:, None]
    F = -(m_i * coef)[..., None] * G
    ell0 = (ulg.h0 / uls.h_factor)[:, None]
    ellj = ell_tl[j]
    rc = ip.gamma * 0.5 * (ellj + ell0)
    delta = jnp.where(pos, jnp.maximum(rc - r, 0.0), 0.0)
    k = ip.stiffness * (0.5 * (ellj + ell0)) ** (dim - 2)
    nhat = dx / r[..., None]
    F = F + (k * delta)[..., None] * nhat
    pe = 0.5 * jnp.sum(k * delta**2)
    f_ul = jnp.sum(F, axis=1)
    f_tl = jnp.zeros_like(x_tl).at[j.reshape(-1)].add(-F.reshape(-1, dim))
    kk = jnp.sum(jnp.where(delta > 0, k, 0.0), axis=1)
    dt_s = jnp.where(kk > 0, jnp.sqrt(ulg.mass / jnp.where(kk > 0, kk, 1.0)), jnp.inf)
    return InterfaceForces(f_ul, f_tl, pe, G, 2.0 * rho * Vj, rho * Vj * Pi, dt_s)


# ---- the coupled simulation -----------------------------------------------------------

class CoupledCarry(eqx.Module):
    ul: ulsph.ULCarry
    tl: tlstep.Carry
    xl: CrossList
    step: jax.Array


@dataclasses.dataclass(frozen=True)
class CrossStatic:
    """``levels > 0``: a search radius per UL particle (its own reach,
    :func:`_cross_reach`, times ``1 + skin``) on that many cell levels from
    ``level_cell`` (:func:`jaxsph.sph.multilevel.build_cross_levels`); 0: one
    radius, the largest reach."""

    capacity: int
    cell_capacity: int
    hash_size: int
    skin: float = 0.3
    levels: int = 0
    level_cell: float = 0.0


@dataclasses.dataclass
class CoupledSimulation:
    """A UL simulation (products) and a TL simulation (case) run with one Δt
    and the interface :class:`Interface` ``ip``."""

    carry: CoupledCarry
    ul: ulsph.ULSimulation
    tl: object  # jaxsph.builder.Simulation
    ip: Interface
    xs: CrossStatic
    meta: dict

    @property
    def dt(self) -> float:
        return float(self.ul.params.dt)


def _tl_positions(tl_state, tlg):
    return tlg.X + tl_state.u


def _tl_volumes(tl_state, tlg, n):
    return tlg.V0[:n] * det(tl_state.F)


def _cross_radius(ul_st, ulg, uls, ulp, tlg, ip, n_tl, skin):
    ell_tl = tlg.spacing[:n_tl]
    r_int = interface_radius(ul_st.h, jnp.max(ell_tl), jnp.max(ulg.h0) / uls.h_factor, ulp.kernel, ip)
    return r_int, r_int * (1.0 + skin)


def _cross_reach(ul_st, ulg, uls, ulp, tlg, ip, n_tl):
    """``[Nu]``: the largest distance at which UL particle ``i`` meets a TL
    particle, ``max(κ h_i, γ (max ℓ_TL + ℓ0_i)/2)``."""
    ell_tl = jnp.max(tlg.spacing[:n_tl])
    return jnp.maximum(ulp.kernel.kappa * ul_st.h, ip.gamma * 0.5 * (ell_tl + ulg.h0 / uls.h_factor))


def build_cross_list_levels(xq, Rq, xt, xs, capacity, prev=None) -> CrossList:
    """:func:`build_cross_list` with a radius per query ``Rq [Nu]``
    (:func:`jaxsph.sph.multilevel.build_cross_levels`); ``r_build = Rq``."""
    idx, valid, count, bucket_over = build_cross_levels(xq, Rq, xt, c0=xs.level_cell, n_levels=xs.levels,
                                                        capacity=capacity, cell_capacity=xs.cell_capacity,
                                                        table_size=xs.hash_size)
    overflow, max_count, n_builds = _list_counts(count, bucket_over, capacity, prev)
    return CrossList(idx=idx.astype(jnp.int32), valid=valid, xq_build=xq, xt_build=xt, r_build=Rq,
                     overflow=overflow, max_count=max_count, n_builds=n_builds)


def _refresh_cross(xl: CrossList, ul_st, x_tl, sim_parts):
    ulp, ulg, uls, tlg, n_tl, ip, xs = sim_parts
    if xs.levels > 0:  # valid while reach_i + d_i + max d_TL <= R_i for every UL particle
        reach = _cross_reach(ul_st, ulg, uls, ulp, tlg, ip, n_tl)
        dq = jnp.sqrt(jnp.sum((ul_st.x - xl.xq_build) ** 2, axis=-1))
        dtl = jnp.sqrt(jnp.max(jnp.sum((x_tl - xl.xt_build) ** 2, axis=-1)))
        need = jnp.any(reach + dq + dtl > xl.r_build)
        return lax.cond(need, lambda c: build_cross_list_levels(ul_st.x, reach * (1.0 + xs.skin), x_tl, xs,
                                                                c.idx.shape[1], prev=c),
                        lambda c: c, xl)
    r_int, r_new = _cross_radius(ul_st, ulg, uls, ulp, tlg, ip, n_tl, xs.skin)
    dq = jnp.sqrt(jnp.max(jnp.sum((ul_st.x - xl.xq_build) ** 2, axis=-1)))
    dtl = jnp.sqrt(jnp.max(jnp.sum((x_tl - xl.xt_build) ** 2, axis=-1)))
    need = dq + dtl + r_int > xl.r_build
    return lax.cond(need, lambda c: build_cross_list(ul_st.x, x_tl, r_new, capacity=c.idx.shape[1],
                                                     cell_capacity=xs.cell_capacity, table_size=xs.hash_size, prev=c),
                    lambda c: c, xl)


def coupled_step(c: CoupledCarry, ulp, ulg, uls, tlp, tlg, tls, ip: Interface, xs: CrossStatic):
    """One coupled step (module docstring).  Returns ``(carry, (ke_ul, ke_tl,
    pe_tl, pe_interface))``."""
    ul, tl = c.ul, c.tl
    st = ul.state
    nl, r_build = ulsph._refresh(ul, ulp.kernel, ulg, uls)
    r = ulsph.rates(st, nl, ulp, ulg, uls)
    n_tl = tls.n
    x_tl = extended_positions(_tl_positions(tl.state, tlg), ip)
    if ip.enabled:
        xl = _refresh_cross(c.xl, st, x_tl, (ulp, ulg, uls, tlg, n_tl, ip, xs))
        itf = interface_forces(st, r.c, ulp, ulg, uls, x_tl, extend_vector(tl.state.v, ip),
                               extend_scalar(_tl_volumes(tl.state, tlg, n_tl), ip),
                               extend_scalar(tlg.spacing[:n_tl], ip), xl, ip)
        tl_new, (pe_tl, ke_tl) = tlstep.step(tl, tlp, tlg, tls, f_ext=_fold(itf.f_tl, ip, n_tl))
        v_half = extend_vector(tl_new.state.v, ip)
        v_mid = 0.5 * (extend_vector(tl.state.v, ip) + v_half)
        cpl = ulsph.Coupling(G=itf.G, w_rho=itf.w_rho, w_heat=itf.w_heat, u_half=v_half[xl.idx], u_mid=v_mid[xl.idx])
        up = ulsph.integrate(st, r, nl, ulp, ulg, uls, f_ext=itf.f_ul, coupling=cpl)
        dt_stable = jnp.minimum(r.dt_stable, itf.dt_stable)
        pe_i = itf.pe
    else:
        xl = c.xl
        tl_new, (pe_tl, ke_tl) = tlstep.step(tl, tlp, tlg, tls)
        up = ulsph.integrate(st, r, nl, ulp, ulg, uls)
        dt_stable = r.dt_stable
        pe_i = jnp.zeros((), st.x.dtype)
    new = up.state
    errors = check(ul.errors, ul.step, ulp.dt, dt_stable, (new.x, new.v, new.rho, new.p, new.E), uls.n)
    ke_ul = 0.25 * jnp.sum(ulg.mass[:, None] * (st.v**2 + new.v**2))
    failed = errors.failed | tl_new.errors.failed
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), st, new)
    tl_state = jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), tl.state, tl_new.state)
    tl_new = tlstep.Carry(state=tl_state, clist=tl_new.clist, errors=tl_new.errors, step=tl_new.step)
    ul_new = ulsph.ULCarry(state=new, nl=nl, r_build=r_build, errors=errors, step=ul.step + 1)
    return CoupledCarry(ul=ul_new, tl=tl_new, xl=xl, step=c.step + 1), (ke_ul, ke_tl, pe_tl, pe_i)


def _records(c: CoupledCarry, kes, ulg, tlg, tls):
    """Per block: t, UL energies [3], TL energies [5], interface potential,
    momentum UL [d], TL [d], the TL's mass-averaged radial velocity about the
    origin (2-D) or the z axis (3-D)."""
    ke_ul, ke_tl, pe_tl, pe_i = (k[-1] for k in kes)
    ul, tl = c.ul.state, c.tl.state
    e_ul = ulsph.energies(ul, ke_ul, ulg)
    e_tl = tl_energies(tl, ke_tl, pe_tl, tlg)
    m_ul = jnp.sum(ulg.mass[:, None] * ul.v, axis=0)
    m_tl = jnp.sum(tlg.mass[:, None] * tl.v, axis=0)
    x = (tlg.X + tl.u)[:, :2]  # radial about the z axis in 3-D (about the origin in 2-D)
    rr = jnp.sqrt(jnp.sum(x * x, axis=-1))
    vr = jnp.sum(tl.v[:, :2] * x, axis=-1) / jnp.where(rr > 0, rr, 1.0)
    vr_mean = jnp.sum(tlg.mass * vr) / jnp.sum(tlg.mass)
    return ul.t, e_ul, e_tl, pe_i, m_ul, m_tl, vr_mean


@eqx.filter_jit
def advance_coupled(carry: CoupledCarry, ulp, ulg, uls, tlp, tlg, tls, ip, xs, n_outer: int, n_inner: int,
                    n_active=None):
    """``n_outer`` blocks of ``n_inner`` coupled steps, a record
    (:func:`_records`) after each (:func:`jaxsph.time.loop.block_scan`;
    ``n_active``: only the first blocks)."""
    return block_scan(lambda c: coupled_step(c, ulp, ulg, uls, tlp, tlg, tls, ip, xs),
                      lambda c, kes: _records(c, kes, ulg, tlg, tls), carry, n_outer, n_inner, n_active=n_active)


# ---- construction and driver ------------------------------------------------------------

@eqx.filter_jit  # one program for the set-up and each re-allocation, not op by op
def _initial_cross_list(ul_st, x_tl, ulp, ulg, uls, tlg, n_tl, ip, xs, capacity):
    if xs.levels > 0:
        reach = _cross_reach(ul_st, ulg, uls, ulp, tlg, ip, n_tl)
        return build_cross_list_levels(ul_st.x, reach * (1.0 + xs.skin), x_tl, xs, capacity)
    _, r_new = _cross_radius(ul_st, ulg, uls, ulp, tlg, ip, n_tl, xs.skin)
    return build_cross_list(ul_st.x, x_tl, r_new, capacity=capacity, cell_capacity=xs.cell_capacity,
                            table_size=xs.hash_size)


def couple(ul_sim, tl_sim, *, stiffness=None, gamma=1.0, alpha=None, beta=None, enabled=True, dt=None, meta=None,
           symmetry_planes=()):
    """A :class:`CoupledSimulation` of ``ul_sim`` (products) and ``tl_sim``
    (case); ``symmetry_planes`` (:class:`~jaxsph.sph.ghosts.SymmetryPlane`,
    those both solvers were built with) also mirror the case for the
    interface (:class:`Interface`).  Δt = ``dt`` or the smaller of the two CFL steps; the interface
    ``stiffness`` (Mbar) defaults to ``ρ0 D²`` of the first explosive (else
    the largest initial ``ρ c²`` of the UL particles); ``alpha``, ``beta``
    default to the UL solver's."""
    dtype = ul_sim.geom.mass.dtype
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    ulp, ulg, uls = ul_sim.params, ul_sim.geom, ul_sim.static
    tlg, tls = tl_sim.geom, tl_sim.static
    if uls.dim != tls.dim:
        raise ValueError(f"couple: UL dimension {uls.dim} != TL dimension {tls.dim}")
    if stiffness is None:
        burn = ulp.burn
        if burn is not None and bool(jnp.any(burn.explosive)):
            k = int(np.argmax(np.asarray(burn.explosive)))
            stiffness = float(ulg.rho0[k]) * float(burn.D[k]) ** 2
        else:
            c = np.asarray(ulsph.sound_speed(ul_sim.state, ulp, ulg, uls))
            stiffness = float(np.max(np.asarray(ul_sim.state.rho) * c**2))
    img = make_ghosts(np.asarray(tlg.X)[: tls.n], tuple(symmetry_planes), np.inf)
    ip = Interface(stiffness=f(stiffness), gamma=f(gamma), alpha=f(ulp.alpha if alpha is None else alpha),
                   beta=f(ulp.beta if beta is None else beta), ghost_src=jnp.asarray(img.src, jnp.int32),
                   ghost_sign=f(img.sign), ghost_offset=f(img.offset), enabled=bool(enabled))
    dt = float(dt) if dt is not None else min(float(ulp.dt), float(tl_sim.params.dt))
    ul_sim = dataclasses.replace(ul_sim, params=eqx.tree_at(lambda p: p.dt, ulp, f(dt)))
    tl_sim = dataclasses.replace(tl_sim, params=eqx.tree_at(lambda p: p.dt, tl_sim.params, f(dt)))
    n_tl = tls.n
    x_tl = extended_positions(_tl_positions(tl_sim.state, tlg), ip)
    ell = float(np.min(np.asarray(tlg.spacing[:n_tl])))
    _, r_new = _cross_radius(ul_sim.state, ulg, uls, ulp, tlg, ip, n_tl, 0.3)
    cellcap = 2 * int(math.ceil(float(r_new) / ell)) ** uls.dim + 8
    xs = CrossStatic(capacity=8, cell_capacity=cellcap,
                     hash_size=1 << max(4, int(math.ceil(math.log2(8 * x_tl.shape[0])))))
    if uls.search_levels > 0:  # per-particle reach, as the products' own list (levels of 2x from the t = 0 reach)
        c0 = float(jnp.max(_cross_reach(ul_sim.state, ulg, uls, ulp, tlg, ip, n_tl))) * 1.3
        r_top = max(c0, float(ulp.kernel.kappa) * float(jnp.max(ulg.h0)) * uls.h_max_ratio * 1.3)
        xs = dataclasses.replace(xs, levels=n_levels_for(r_top, c0), level_cell=c0)
    probe = _initial_cross_list(ul_sim.state, x_tl, ulp, ulg, uls, tlg, n_tl, ip, xs,
                                capacity=4 * int(math.ceil((float(r_new) / ell) ** uls.dim)) + 8)
    while bool(probe.overflow):
        xs = dataclasses.replace(xs, cell_capacity=2 * xs.cell_capacity)
        probe = _initial_cross_list(ul_sim.state, x_tl, ulp, ulg, uls, tlg, n_tl, ip, xs,
                                    capacity=2 * probe.idx.shape[1])
    need = int(probe.max_count)
    xs = dataclasses.replace(xs, capacity=need + max(8, need // 2))
    xl = _initial_cross_list(ul_sim.state, x_tl, ulp, ulg, uls, tlg, n_tl, ip, xs, xs.capacity)
    carry = CoupledCarry(ul=ul_sim.carry, tl=tl_sim.carry, xl=xl, step=jnp.asarray(0, jnp.int32))
    return CoupledSimulation(carry=carry, ul=ul_sim, tl=tl_sim, ip=ip, xs=xs, meta=dict(meta or {}))


@dataclasses.dataclass
class CoupledResult:
    """Time histories: ``time [T]``; ``energy_ul [T, 3]`` (kinetic, internal
    incl. chemical, artificial-stress work), ``energy_tl [T, 5]`` (kinetic,
    internal, contact, hourglass, boundary work), ``pe_interface [T]``,
    ``momentum_ul/_tl [T, d]``, ``vr_tl [T]`` (the case's mass-averaged radial
    velocity about the origin, cm/µs); the final simulation; ``initial_energy``."""

    time: np.ndarray
    energy_ul: np.ndarray
    energy_tl: np.ndarray
    pe_interface: np.ndarray
    momentum_ul: np.ndarray
    momentum_tl: np.ndarray
    vr_tl: np.ndarray
    sim: CoupledSimulation
    steps: int
    wall_s: float
    jit_s: float
    n_reallocs: int
    initial_energy: float
    error: str | None = None

    @property
    def total_energy(self) -> np.ndarray:
        e = self.energy_tl
        return self.energy_ul.sum(1) + total_energy(e) + self.pe_interface

    @property
    def energy_error(self) -> np.ndarray:
        """(total − initial)/initial per record (the initial total is the
        explosive's chemical energy plus any initial kinetic energy)."""
        return (self.total_energy - self.initial_energy) / abs(self.initial_energy)

    @property
    def momentum(self) -> np.ndarray:
        return self.momentum_ul + self.momentum_tl


def initial_energy(sim: CoupledSimulation) -> float:
    st = sim.ul.state
    m = np.asarray(sim.ul.geom.mass)
    e_ul = 0.5 * float(np.sum(m[:, None] * np.asarray(st.v) ** 2)) + float(
        np.sum(m / np.asarray(sim.ul.geom.rho0) * np.asarray(st.E)))
    return e_ul + float(sim.tl.initial_energy)


@dataclasses.dataclass
class CoupledSolver:
    """The coupled run for the chunk loop (:class:`jaxsph.time.loop.Solver`):
    three lists may overflow (the products' neighbours, the case's contact,
    the cross list); a failed check of either solver stops the run."""

    sim: CoupledSimulation
    max_reallocs = 30
    overflow_message = "neighbour lists keep overflowing; particles are clustering"
    record_axis = 0

    def advance(self, carry, n_outer, n_inner, capacity):
        s = self.sim
        return advance_coupled(carry, s.ul.params, s.ul.geom, s.ul.static, s.tl.params, s.tl.geom, s.tl.static,
                               s.ip, s.xs, capacity, n_inner, jnp.asarray(n_outer, jnp.int32))

    def overflowed(self, c) -> bool:
        return bool(c.ul.nl.overflow) or bool(c.tl.clist.overflow) or bool(c.xl.overflow)

    def reallocate(self, start: CoupledCarry, new: CoupledCarry):
        """Grow whichever list overflowed (partners, or the hash-bucket size:
        :func:`jaxsph.time.loop.grown`) and rebuild all lists at ``start``."""
        sim = self.sim
        ul, tl, xs = sim.ul, sim.tl, sim.xs
        c = start
        if bool(new.ul.nl.overflow):
            g, ulc = ULSolver(ul).reallocate(start.ul, new.ul)
            ul = g.sim
            c = CoupledCarry(ul=ulc, tl=c.tl, xl=c.xl, step=c.step)
        if bool(new.tl.clist.overflow):
            g, tlc = TLSolver(tl).reallocate(start.tl, new.tl)
            tl = g.sim
            c = CoupledCarry(ul=c.ul, tl=tlc, xl=c.xl, step=c.step)
        if bool(new.xl.overflow):
            cap, cell = grown(xs.capacity, xs.cell_capacity, new.xl.max_count, extra=8)
            xs = dataclasses.replace(xs, capacity=cap, cell_capacity=cell)
        x_tl = extended_positions(_tl_positions(c.tl.state, tl.geom), sim.ip)
        xl = _initial_cross_list(c.ul.state, x_tl, ul.params, ul.geom, ul.static, tl.geom, tl.static.n, sim.ip, xs,
                                 xs.capacity)
        c = CoupledCarry(ul=c.ul, tl=c.tl, xl=xl, step=c.step)
        return dataclasses.replace(self, sim=dataclasses.replace(sim, ul=ul, tl=tl, xs=xs)), c

    def first_failure(self, start, new):
        """The earlier failure of the two solvers (the products' on a tie)."""
        first = None
        for err, who in ((new.ul.errors, "products"), (new.tl.errors, "case")):
            s_ = first_failed_step(err)
            if s_ >= 0 and (first is None or s_ < first[0]):
                first = (s_, who, err)
        if first is None:
            return -1, None
        s_, who, err = first
        kind = "non-finite value" if int(err.nan_step) == s_ else f"CFL ({float(err.cfl_ratio):.2f} x stable step)"
        part = int(err.nan_particle) if int(err.nan_step) == s_ else int(err.cfl_particle)
        return s_, f"{kind} in the {who} at particle {part}, step {s_}, t = {(s_ + 1) * self.sim.dt:.4g} us"


def run_coupled(sim: CoupledSimulation, t_end: float, output_dt: float | None = None, *, chunk_steps: int = 2000,
                callback=None, raise_on_error: bool = True) -> CoupledResult:
    """Run to ``t_end`` (µs), a record every ``output_dt``; between chunks the
    lists that overflowed are grown and the chunk re-run (no pair is dropped),
    and ``callback(sim, carry)`` (optional) sees the state.  A failed check
    (CFL, non-finite value) of either solver stops the run
    (:class:`~jaxsph.time.loop.SimulationError`, or ``result.error`` with
    ``raise_on_error=False``).  The chunks run in
    :func:`jaxsph.time.loop.run_chunks` with :class:`CoupledSolver`."""
    n_inner, n_out, per_chunk = chunk_plan(sim.dt, t_end, output_dt, chunk_steps)
    e0 = initial_energy(sim)
    t0 = time.perf_counter()
    if callback is not None:
        callback(sim, sim.carry)

    def on_chunk(solver, carry, rec, done, error):
        callback(solver.sim, carry)
        return solver, carry, False

    lp = run_chunks(CoupledSolver(sim), sim.carry, n_out, n_inner, per_chunk,
                    on_chunk=None if callback is None else on_chunk, capacity=chunk_capacity(n_inner, chunk_steps))
    carry, err_msg = lp.carry, lp.error
    cat = lambda k: np.concatenate([r[k] for r in lp.recs])  # noqa: E731
    sim = lp.solver.sim
    ul = dataclasses.replace(sim.ul, carry=carry.ul)
    tl = dataclasses.replace(sim.tl, carry=carry.tl)
    sim = dataclasses.replace(sim, carry=carry, ul=ul, tl=tl)
    res = CoupledResult(time=cat(0), energy_ul=cat(1), energy_tl=cat(2), pe_interface=cat(3), momentum_ul=cat(4),
                        momentum_tl=cat(5), vr_tl=cat(6), sim=sim, steps=int(carry.step),
                        wall_s=time.perf_counter() - t0, jit_s=lp.jit_s, n_reallocs=lp.reallocs, initial_energy=e0,
                        error=err_msg)
    if err_msg and raise_on_error:
        raise SimulationError(err_msg)
    return res
