"""Updated-Lagrangian ("Eulerian") SPH for fluids and detonation products
(theory §7, thesis §3.2 and §5).

Standard SPH in the current configuration (Monaghan 1992, ARA&A 30, 543;
Monaghan 2005, Rep. Prog. Phys. 68, 1703), neighbours from the fixed-capacity
cell list of :mod:`jaxsph.sph.neighbours`, rebuilt when the list may have
become stale.  With ``G_ij`` the pair gradient (``∇_i W(x_i - x_j, h_ij)``,
``h_ij = (h_i + h_j)/2``, or its corrected form), tension-positive stress
``σ = -p I`` (fluids: no strength)::

    dρ_i/dt = Σ_j m_j (v_i - v_j)·G_ij                              continuity
    dv_i/dt = -Σ_j m_j (p_i/ρ_i² + p_j/ρ_j² + Π_ij + R_ij f_ij^n) G_ij   momentum
    de_i/dt = (p_i/ρ_i²) Σ_j m_j v_ij·G_ij + ½ Σ_j m_j Π_ij v_ij·G_ij     energy

- **Density by continuity, not summation**: continuity keeps the initial
  density exactly at free surfaces (summation ``Σ m_j W_ij`` is half the
  density there, a spurious pressure drop at every free boundary of the
  products) and carries density jumps (the Sod contact, the explosive/air
  interface) without smearing them over 2h.  Mass is exact either way
  (fixed particle masses).
- **Variable h** (default): ``h_i = h_factor (m_i/ρ_i)^{1/d}``, clipped to
  ``[h0/h_max_ratio, h0 h_max_ratio]`` — products expand several-fold, and
  a fixed h would leave expanded particles with too few neighbours.  No
  grad-h terms (the energy error they leave is measured in
  ``tests/test_ulsph.py``).
- **Energy** per reference volume ``E = ρ0 e`` (the jaxsph EOS convention,
  ``materials/eos/base.py``; ``J = ρ0/ρ``), the ``p dV`` part time-centred
  in closed form (every EOS is linear in E), as the TL-SPH step does:
  ``E1 = (E0 + W_visc - ½ p0 ΔJ - ½ F1 A1 ΔJ)/(1 + ½ F1 B1 ΔJ)``,
  ``p1 = F1 (A1 + B1 E1)``, ``F`` the programmed-burn fraction (1 for
  non-explosives, :mod:`jaxsph.materials.explosive`).
- **Artificial viscosity** (Monaghan 1992): ``Π_ij = (-α c̄ μ + β μ²)/ρ̄``
  for approaching pairs, ``μ = h̄ v_ij·r_ij/(r² + 0.01 h̄²)``.
- **Research options** (thesis §5): :class:`MonaghanRepulsion` (Monaghan
  2000, J. Comput. Phys. 159, 290; Gray, Monaghan & Swift 2001, CMAME 190,
  6641): ``R_i = ε |p_i|/ρ_i²`` where ``p_i < 0`` (tension only, the
  thesis' MRF), ``f_ij = W(r_ij)/W(Δp)``, ``Δp = h_ij/h_factor`` the
  spacing; its work is kept in the ledger ``w_stress`` (not added to E).
  :class:`CorrectedGradient`: ``G_ij = ½(L_i + L_j) ∇W_ij`` with
  ``L_i = (Σ_j V_j ∇W_ij ⊗ (x_j - x_i))^{-1}`` (Randles & Libersky 1996;
  Bonet & Lok 1999) — exact gradients of linear fields in the interior,
  symmetrised so that the pair force stays antisymmetric (momentum exact).

Time stepping (leapfrog, as the TL-SPH step): ``a^n`` from ``x^n, ρ^n, p^n``
and the lagged ``v^{n-½}`` in Π; ``v^{n+½} = v^{n-½} + Δt a^n``;
``x^{n+1} = x^n + Δt v^{n+½}`` and continuity ``ρ^{n+1} = ρ^n + Δt ρ̇(v^{n+½})``
(pair gradients at ``x^n``); the viscous and artificial-stress work with
``v^n = ½(v^{n-½} + v^{n+½})``, which makes it equal the kinetic energy those
forces remove, to round-off.

**For a coupled step** (products pushing TL-SPH bodies):
:func:`rates` is the pure force evaluation, :func:`integrate` the update
with an optional external force ``f_ext [N, d]`` (an interface/contact force
computed by the coupled step between these particles and TL-SPH ones), and
:func:`step` = neighbours + rates + integrate + checks for products alone.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..materials.eos.base import eos_bulk_modulus
from ..materials.eos.jwl import JWL
from ..materials.explosive import Detonation, ProgrammedBurn, make_burn
from ..materials.material import per_body
from ..sph import neighbours as _nb
from ..sph.ghosts import extend_scalar, extend_tensor, extend_vector, extended_positions, make_ghosts
from ..sph.kernels import AbstractKernel, make_kernel
from ..sph.linalg import safe_inverse
from ..sph.multilevel import build_level_list, level_list_valid, n_levels_for
from ..time.checks import Errors, check
from ..time.loop import block_scan

__all__ = ["ULState", "ULGeometry", "ULParams", "ULStatic", "ULCarry", "ULSimulation", "NoArtificialStress",
           "MonaghanRepulsion", "PlainGradient", "CorrectedGradient", "MonaghanForm", "VolumeForm", "Rates", "Coupling", "rates",
           "integrate", "step",
           "advance", "build", "UL_FIELDS"]

UL_FIELDS = ("position", "velocity", "density", "pressure", "internal energy")


# ---- state, geometry, parameters --------------------------------------------

class ULState(eqx.Module):
    """Particle state at step n (cm, g, µs, Mbar).

    ``x [N, d]`` positions xⁿ; ``v [N, d]`` velocities v^{n-½}; ``rho [N]``;
    ``E [N]`` internal energy per reference volume; ``p [N]`` pressure;
    ``burn [N]`` burn fraction F (1 for non-explosives); ``h [N]`` smoothing
    length; ``w_stress`` (scalar) work done against the artificial stress."""

    t: jax.Array
    x: jax.Array
    v: jax.Array
    rho: jax.Array
    E: jax.Array
    p: jax.Array
    burn: jax.Array
    h: jax.Array
    w_stress: jax.Array


class ULGeometry(eqx.Module):
    """Per-particle constants: ``mass [N]`` (g), ``rho0 [N]`` reference
    density of the material, ``h0 [N]`` initial smoothing length, ``fixed
    [N]`` (velocity held at zero), mirror ghosts ``ghost_src [G]``,
    ``ghost_sign [G, d]``, ``ghost_offset [G, d]`` (:mod:`jaxsph.sph.ghosts`;
    every particle is mirrored, so ghosts stay valid however far particles
    move)."""

    mass: jax.Array
    rho0: jax.Array
    h0: jax.Array
    fixed: jax.Array
    ghost_src: jax.Array
    ghost_sign: jax.Array
    ghost_offset: jax.Array


class AbstractArtificialStress(eqx.Module):
    """``R_i`` of the repulsive term ``R_ij f_ij^n``, ``R_ij = R_i + R_j``."""

    @abc.abstractmethod
    def coefficient(self, p, rho):
        """``R_i [N]`` (units of p/ρ²), or ``None`` when off."""


class NoArtificialStress(AbstractArtificialStress):
    """Plain SPH (the thesis' baseline; unstable in tension, §5.1.2)."""

    def coefficient(self, p, rho):
        return None


class MonaghanRepulsion(AbstractArtificialStress):
    """Monaghan's repulsive force (MRF, Monaghan 2000): ``R_i = ε |p_i|/ρ_i²``
    where ``p_i < 0``, else 0; ``f_ij = W(r_ij, h_ij)/W(Δp, h_ij)``, exponent
    ``n`` (4 for fluids)."""

    epsilon: jax.Array
    n: int = eqx.field(static=True, default=4)

    def coefficient(self, p, rho):
        return jnp.where(p < 0, self.epsilon * jnp.abs(p) / rho**2, 0.0)


class AbstractGradient(eqx.Module):
    @abc.abstractmethod
    def pair(self, gW, dx, V, nl, geom):
        """``G [N, C, d]`` from the plain ``gW [N, C, d]``, ``dx = x_i - x_j``,
        extended volumes ``V [Ne]``."""


class PlainGradient(AbstractGradient):
    """``G_ij = ∇_i W(x_i - x_j, h_ij)``."""

    def pair(self, gW, dx, V, nl, geom):
        return gW


class CorrectedGradient(AbstractGradient):
    """``G_ij = ½(L_i + L_j) ∇_i W_ij``, ``L_i = (Σ_j V_j ∇W_ij ⊗ (x_j -
    x_i))^{-1}`` (guarded: identity where singular); ghosts carry ``R L R``."""

    def pair(self, gW, dx, V, nl, geom):
        M = jnp.einsum("nc,nca,ncb->nab", V[nl.idx], gW, -dx)
        L = safe_inverse(M)
        Le = extend_tensor(L, geom)
        Lij = 0.5 * (L[:, None] + Le[nl.idx])
        return jnp.einsum("ncab,ncb->nca", Lij, gW)


class AbstractPairForm(eqx.Module):
    """How pressure and continuity weigh a pair (both forms conserve
    momentum exactly and, with the matching continuity, energy)."""

    @abc.abstractmethod
    def pressure_term(self, p_i, rho_i, p_j, rho_j):
        """The pair's ``P_ij`` in ``dv_i/dt = -Σ_j m_j (P_ij + Π_ij + R f^n) G_ij``."""

    @abc.abstractmethod
    def continuity_weight(self, m_j, rho_i, rho_j):
        """``w_ij`` in ``dρ_i/dt = Σ_j w_ij v_ij·G_ij``."""


class MonaghanForm(AbstractPairForm):
    """theory §7 / Monaghan (1992): ``P_ij = p_i/ρ_i² + p_j/ρ_j²``,
    ``w_ij = m_j``.  A uniform pressure across a density jump is not in
    equilibrium (``Σ_j m_j G_ij ≠ 0`` there): the Sod contact shows a
    pressure step (``tests/test_ulsph.py``)."""

    def pressure_term(self, p_i, rho_i, p_j, rho_j):
        return p_i / rho_i**2 + p_j / rho_j**2

    def continuity_weight(self, m_j, rho_i, rho_j):
        return m_j


class VolumeForm(AbstractPairForm):
    """Colagrossi & Landrini (2003, J. Comput. Phys. 191, 448), the usual
    multi-phase form: ``P_ij = (p_i + p_j)/(ρ_i ρ_j)``, ``w_ij = ρ_i m_j/ρ_j``.
    A uniform pressure exerts ``(2p/ρ_i) Σ_j V_j G_ij ≈ 0`` whatever the
    densities, so contacts (products/air, the Sod contact) stay in pressure
    equilibrium.  Identical to :class:`MonaghanForm` at uniform density."""

    def pressure_term(self, p_i, rho_i, p_j, rho_j):
        return (p_i + p_j) / (rho_i * rho_j)

    def continuity_weight(self, m_j, rho_i, rho_j):
        return rho_i * m_j / rho_j


class ULParams(eqx.Module):
    """``dt`` (µs); ``kernel``; ``materials`` (tuple of
    :class:`~jaxsph.materials.Material`, EOS used, strength ignored: fluids);
    viscosity ``alpha``, ``beta``; ``stress`` and ``gradient`` options;
    ``burn`` (:class:`ProgrammedBurn`) or ``None``."""

    dt: jax.Array
    kernel: AbstractKernel
    materials: tuple
    alpha: jax.Array
    beta: jax.Array
    stress: AbstractArtificialStress
    gradient: AbstractGradient
    form: AbstractPairForm
    burn: ProgrammedBurn | None


@dataclasses.dataclass(frozen=True)
class ULStatic:
    """Sizes and switches (hashable: a jit static argument).

    ``body_slices``: ``((start, stop, material_index), ...)``; ``capacity``
    partners per particle, ``cell_capacity`` per hash bucket, ``hash_size``;
    ``skin``: the search radius is ``κ max(h) (1 + skin)``; ``search_levels``
    > 0: per-particle radii ``κ h_k (1 + skin)`` on that many cell levels
    from ``level_cell`` (:mod:`jaxsph.sph.multilevel`; 0: the one radius)."""

    n: int
    dim: int
    body_slices: tuple
    h_factor: float
    variable_h: bool
    h_max_ratio: float
    capacity: int
    cell_capacity: int
    hash_size: int
    skin: float = 0.3
    search_levels: int = 0
    level_cell: float = 0.0


class ULCarry(eqx.Module):
    """What the scan carries: state, neighbour list and its search radius
    (per extended particle ``[Ne]`` with ``search_levels``), the first failed
    check, the step counter."""

    state: ULState
    nl: _nb.ContactList
    r_build: jax.Array
    errors: Errors
    step: jax.Array


@dataclasses.dataclass
class ULSimulation:
    carry: ULCarry
    params: ULParams
    geom: ULGeometry
    static: ULStatic
    meta: dict

    @property
    def dt(self) -> float:
        return float(self.params.dt)

    @property
    def state(self) -> ULState:
        return self.carry.state


# ---- per-material EOS -------------------------------------------------------

def sound_speed(st: ULState, params, geom, static):
    """``c [N]`` from the EOS: ``K_s = F (-J dp/dJ|_s)`` (burn fraction
    ``F``), ``c = sqrt(K_s/ρ)`` (cm/µs)."""
    J = geom.rho0 / st.rho

    def f(mi, J_, E_, p_):
        return (eos_bulk_modulus(params.materials[mi].eos, J_, E_, p_),)

    (K,) = per_body(static, f, J, st.E, st.p)
    return jnp.sqrt(jnp.maximum(st.burn * K, 0.0) / st.rho)


# ---- rates at step n ----------------------------------------------------------

class Rates(NamedTuple):
    accel: jax.Array  # [N, d] dv/dt from x^n, ρ^n, p^n, Π(v^{n-½})
    G: jax.Array  # [N, C, d] pair gradients at x^n
    Pi: jax.Array  # [N, C] artificial viscosity
    Rf: jax.Array  # [N, C] artificial stress R_ij f_ij^n (zeros when off)
    dt_stable: jax.Array  # [N]
    c: jax.Array  # [N]


def rates(st: ULState, nl, params: ULParams, geom: ULGeometry, static: ULStatic) -> Rates:
    """Pair gradients, artificial viscosity and stress, and the SPH
    acceleration ``dv_i/dt`` of every particle (fixed ones too; the update
    holds them).  Pure; no time update."""
    j = nl.idx
    xe = extended_positions(st.x, geom)
    dx = jnp.where(nl.valid[..., None], st.x[:, None, :] - xe[j], 0.0)
    he = extend_scalar(st.h, geom)
    hij = 0.5 * (st.h[:, None] + he[j])
    # kernel average ½(∇W(h_i) + ∇W(h_j)), not ∇W(h̄): with h jumping 8x at
    # the Sod contact, W(h̄) mixes supports and a uniform pressure pushes
    # (Hernquist & Katz 1989; docs/validation.md, *Explosives and updated-Lagrangian SPH*)
    gW = 0.5 * (params.kernel.grad(dx, st.h[:, None]) + params.kernel.grad(dx, he[j])) * nl.valid[..., None].astype(dx.dtype)
    me, rhoe = extend_scalar(geom.mass, geom), extend_scalar(st.rho, geom)
    G = params.gradient.pair(gW, dx, me / rhoe, nl, geom)

    c = sound_speed(st, params, geom, static)
    ce, pe = extend_scalar(c, geom), extend_scalar(st.p, geom)
    vij = st.v[:, None, :] - extend_vector(st.v, geom)[j]
    vr = jnp.sum(vij * dx, axis=-1)
    r2 = jnp.sum(dx * dx, axis=-1)
    mu = jnp.where((vr < 0) & nl.valid, hij * vr / (r2 + 0.01 * hij**2), 0.0)
    Pi = (-params.alpha * 0.5 * (c[:, None] + ce[j]) * mu + params.beta * mu**2) / (0.5 * (st.rho[:, None] + rhoe[j]))

    R = params.stress.coefficient(st.p, st.rho)
    if R is None:
        Rf = jnp.zeros_like(Pi)
    else:
        r = jnp.sqrt(jnp.where(nl.valid, r2, 1.0))
        fij = params.kernel.w(r, hij) / params.kernel.w(hij / static.h_factor, hij)
        Rf = jnp.where(nl.valid, (R[:, None] + extend_scalar(R, geom)[j]) * fij**params.stress.n, 0.0)

    coef = params.form.pressure_term(st.p[:, None], st.rho[:, None], pe[j], rhoe[j]) + Pi + Rf
    accel = -jnp.sum((me[j] * coef)[..., None] * G, axis=1)
    ell = st.h / static.h_factor
    mu_max = jnp.max(jnp.abs(mu), axis=1)
    dt_stable = ell / (c + 1.2 * (params.alpha * c + params.beta * mu_max))
    return Rates(accel, G, Pi, Rf, dt_stable, c)


# ---- update n -> n+1 ------------------------------------------------------------

class Coupling(NamedTuple):
    """Interface terms of a coupled step (:mod:`jaxsph.solvers.coupling`), per
    listed partner ``[N, C]`` of another solver's particles: pair gradient
    ``G [N, C, d]`` at xⁿ, continuity weight ``w_rho`` (``dρ_i/dt += Σ w_rho
    (v_i - u_j)·G`` with velocities at n+½), heating weight ``w_heat``
    (specific: ``de_i/dt += Σ w_heat (v_i - u_j)·G`` with velocities at n), the
    partners' velocities ``u_half`` (n+½) and ``u_mid`` (n)."""

    G: jax.Array
    w_rho: jax.Array
    w_heat: jax.Array
    u_half: jax.Array
    u_mid: jax.Array


class Update(NamedTuple):
    state: ULState
    v_mid: jax.Array  # [N, d] v^n = ½(v^{n-½} + v^{n+½})


def integrate(st: ULState, r: Rates, nl, params: ULParams, geom: ULGeometry, static: ULStatic, f_ext=None,
              coupling: Coupling | None = None) -> Update:
    """Leapfrog update with the rates at n and an optional external force
    ``f_ext [N, d]`` (g·cm/µs², e.g. an interface force from a coupled
    TL-SPH body): ``v^{n+½}``, ``x^{n+1}``, continuity ``ρ^{n+1}``, ``h``,
    burn fraction, closed-form energy and EOS.  ``coupling`` (optional) adds
    the interface's continuity and heating terms (:class:`Coupling`).  Pure."""
    dt = params.dt
    a = r.accel if f_ext is None else r.accel + f_ext / geom.mass[:, None]
    v_new = jnp.where(geom.fixed[:, None], 0.0, st.v + dt * a)
    v_mid = 0.5 * (st.v + v_new)
    j = nl.idx
    me = extend_scalar(geom.mass, geom)
    vmij = v_mid[:, None, :] - extend_vector(v_mid, geom)[j]
    vG = jnp.sum(vmij * r.G, axis=-1)  # [N, C], at time n: the work of the pair forces
    # continuity with v^{n+½}, as positions are: with v^n the p–ρ oscillator
    # has an amplification |det| = 1 + ½(ωΔt)² per step (Swegle grows in compression)
    vG_half = jnp.sum((v_new[:, None, :] - extend_vector(v_new, geom)[j]) * r.G, axis=-1)
    w_rho = params.form.continuity_weight(me[j], st.rho[:, None], extend_scalar(st.rho, geom)[j])
    drho = jnp.sum(w_rho * vG_half, axis=1)
    de_visc = 0.5 * jnp.sum(me[j] * r.Pi * vG, axis=1)  # specific, Mbar·cm³/(g·µs)
    de_stress = 0.5 * jnp.sum(me[j] * r.Rf * vG, axis=1)
    if coupling is not None:
        cg = coupling.G
        drho = drho + jnp.sum(coupling.w_rho * jnp.sum((v_new[:, None, :] - coupling.u_half) * cg, axis=-1), axis=1)
        de_visc = de_visc + jnp.sum(coupling.w_heat * jnp.sum((v_mid[:, None, :] - coupling.u_mid) * cg, axis=-1),
                                    axis=1)
    rho1 = st.rho + dt * drho
    x1 = st.x + dt * v_new
    J0, J1 = geom.rho0 / st.rho, geom.rho0 / rho1
    dJ = J1 - J0
    if static.variable_h:
        h1 = jnp.clip(static.h_factor * (geom.mass / rho1) ** (1.0 / static.dim),
                      geom.h0 / static.h_max_ratio, geom.h0 * static.h_max_ratio)
    else:
        h1 = st.h
    t1 = st.t + dt
    F1 = params.burn.fraction(t1, J1, st.burn) if params.burn is not None else st.burn
    W_visc = dt * geom.rho0 * de_visc  # per reference volume

    def eos(mi, J_, E_, p_, dJ_, W_, F_):
        A1, B1 = params.materials[mi].eos.coefficients(J_)
        E1 = (E_ + W_ - 0.5 * p_ * dJ_ - 0.5 * F_ * A1 * dJ_) / (1.0 + 0.5 * F_ * B1 * dJ_)
        return E1, F_ * (A1 + B1 * E1)

    E1, p1 = per_body(static, eos, J1, st.E, st.p, dJ, W_visc, F1)
    w_stress = st.w_stress + dt * jnp.sum(geom.mass * de_stress)
    new = ULState(t=t1, x=x1, v=v_new, rho=rho1, E=E1, p=p1, burn=F1, h=h1, w_stress=w_stress)
    return Update(new, v_mid)


# ---- neighbours -------------------------------------------------------------------

def search_radius(h, kernel, static):
    return kernel.kappa * jnp.max(h) * (1.0 + static.skin)


def build_neighbours(x, h, kernel, geom, static, capacity=None, prev=None):
    """Cell-list neighbours of the real particles among all extended ones
    within ``κ max(h)(1 + skin)`` (``static.search_levels > 0``: the pairs
    within ``max(R_i, R_j)``, ``R = κ h (1 + skin)``, :mod:`jaxsph.sph.multilevel`).
    Returns ``(list, r_build)`` (``r_build [Ne]`` with levels)."""
    xe = extended_positions(x, geom)
    if static.search_levels > 0:
        R = kernel.kappa * extend_scalar(h, geom) * (1.0 + static.skin)
        nl = build_level_list(xe, R, static.n, c0=static.level_cell, n_levels=static.search_levels,
                              capacity=capacity or static.capacity, cell_capacity=static.cell_capacity,
                              table_size=static.hash_size, prev=prev)
        return nl, R
    r = search_radius(h, kernel, static)
    nbr = jnp.zeros((static.n, 1), jnp.int32)
    mask = jnp.zeros((static.n, 1), bool)
    nl = _nb.build_contact_list(xe, static.n, nbr, mask, r, capacity=capacity or static.capacity,
                                cell_capacity=static.cell_capacity, table_size=static.hash_size, prev=prev)
    return nl, r


@eqx.filter_jit
def build_neighbours_jit(x, h, kernel, geom, static, capacity=None):
    """:func:`build_neighbours` as one compiled program, for the set-up and
    the re-allocations between chunks (op by op, each of its operations
    compiled a program of its own: ~30 ms each, hundreds per problem in the
    test suite)."""
    return build_neighbours(x, h, kernel, geom, static, capacity)


def _refresh(carry: ULCarry, kernel, geom, static):
    """Rebuild when the list may miss a pair: a pair interacts within
    ``κ h_ij ≤ κ max(h)``, two particles close by at most twice the largest
    displacement since the build, so the list is valid while
    ``2 max|Δx| + κ max(h) ≤ r_build`` (with levels:
    :func:`jaxsph.sph.multilevel.level_list_valid`)."""
    st = carry.state
    xe = extended_positions(st.x, geom)
    if static.search_levels > 0:
        need = ~level_list_valid(xe, kernel.kappa * extend_scalar(st.h, geom), carry.nl.x_build, carry.r_build)
    else:
        disp = jnp.sqrt(jnp.max(jnp.sum((xe - carry.nl.x_build) ** 2, axis=-1)))
        need = 2.0 * disp + kernel.kappa * jnp.max(st.h) > carry.r_build
    return lax.cond(need, lambda c: build_neighbours(st.x, st.h, kernel, geom, static, c[0].idx.shape[1], c[0]),
                    lambda c: c, (carry.nl, carry.r_build))


# ---- the step ----------------------------------------------------------------------

def step(carry: ULCarry, params: ULParams, geom: ULGeometry, static: ULStatic):
    """One step of UL-SPH alone: neighbours, rates, integrate, checks.
    Returns ``(carry, ke)`` with the kinetic energy at time n (mean of the
    half-step values).  After a failed check the state is frozen."""
    st = carry.state
    nl, r_build = _refresh(carry, params.kernel, geom, static)
    r = rates(st, nl, params, geom, static)
    up = integrate(st, r, nl, params, geom, static)
    new = up.state
    errors = check(carry.errors, carry.step, params.dt, r.dt_stable, (new.x, new.v, new.rho, new.p, new.E), static.n)
    ke = 0.25 * jnp.sum(geom.mass[:, None] * (st.v**2 + new.v**2))
    new = jax.tree_util.tree_map(lambda a, b: jnp.where(errors.failed, a, b), st, new)
    return ULCarry(state=new, nl=nl, r_build=r_build, errors=errors, step=carry.step + 1), ke


def energies(st: ULState, ke, geom):
    """``[kinetic, internal, artificial-stress work]``; the total of the
    three is conserved (up to the time-centring of the p dV work)."""
    return jnp.stack([ke, jnp.sum(geom.mass / geom.rho0 * st.E), st.w_stress])


@eqx.filter_jit
def advance(carry: ULCarry, params, geom, static, n_outer: int, n_inner: int, n_active=None):
    """``n_outer × n_inner`` steps, a record after every ``n_inner``:
    ``(t [T], energies [T, 3], momentum [T, d], p_max [T], x_at_p_max [T, d])``
    (``n_active``: only the first blocks, :func:`jaxsph.time.loop.block_scan`)."""

    def record(c, kes):
        st = c.state
        k = jnp.argmax(st.p)
        mom = jnp.sum(geom.mass[:, None] * st.v, axis=0)
        return st.t, energies(st, kes[-1], geom), mom, st.p[k], st.x[k]

    return block_scan(lambda c: step(c, params, geom, static), record, carry, n_outer, n_inner, n_active=n_active)


# ---- construction ------------------------------------------------------------------

def _slices(body_material):
    bm = np.asarray(body_material)
    if np.any(np.diff(bm) < 0):
        raise ValueError("ulsph.build: particles must be sorted by material index (contiguous bodies)")
    out, start = [], 0
    for k in range(1, len(bm) + 1):
        if k == len(bm) or bm[k] != bm[start]:
            out.append((start, k, int(bm[start])))
            start = k
    return tuple(out)


def _allocate_neighbours(st, kern, geom, static, capacity):
    """The neighbour list at t = 0: its occupancy measured (cells and rows
    doubled until nothing overflows), then allocated with a margin."""
    nl, r_b = build_neighbours_jit(st.x, st.h, kern, geom, static, capacity=capacity)
    while bool(nl.overflow):
        static = dataclasses.replace(static, cell_capacity=2 * static.cell_capacity)
        nl, r_b = build_neighbours_jit(st.x, st.h, kern, geom, static, capacity=nl.idx.shape[1] * 2)
    need = int(nl.max_count)
    static = dataclasses.replace(static, capacity=need + max(4, need // 2))
    nl, r_b = build_neighbours_jit(st.x, st.h, kern, geom, static)
    return static, nl, r_b


def build(X, spacing, materials, body_material=None, *, rho=None, velocity=None, E=None, h_factor=1.3,
          kernel="cubic", variable_h=True, h_max_ratio=4.0, alpha=1.0, beta=2.0, stress=None,
          gradient=None, form=None, detonation: Detonation | None = None, symmetry_planes=(), fixed=None, dt=None,
          cfl=0.3, dtype=jnp.float64, skin=0.3, search="global", meta=None) -> ULSimulation:
    """A :class:`ULSimulation` of particles at ``X [N, d]`` (cm) with
    spacing ``spacing`` (scalar or ``[N]``, cm; mass ``ρ spacing^d``).

    ``body_material [N]`` indexes ``materials`` (sorted); ``rho`` initial
    density (default the material's ρ0); ``E`` initial energy per reference
    volume (default: the EOS's initial energy, ``E0`` for JWL and the ideal gas — the explosive's
    chemical energy — else 0); ``stress`` a :class:`AbstractArtificialStress`
    (default none), ``gradient`` an :class:`AbstractGradient` (default
    plain), ``form`` an :class:`AbstractPairForm` (default
    :class:`VolumeForm`); ``detonation`` lights the explosives (JWL with ``D_cj > 0``);
    ``symmetry_planes`` mirror every particle (a rigid frictionless wall);
    ``fixed [N]`` bool holds velocities at 0; ``dt`` default ``cfl ·
    min(ℓ)/c_ref``, ``c_ref`` the largest initial sound speed or detonation
    velocity."""
    X = np.asarray(X, float)
    n, dim = X.shape
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    bm = np.zeros(n, int) if body_material is None else np.asarray(body_material, int)
    slices = _slices(bm)
    sp = np.broadcast_to(np.asarray(spacing, float), (n,)).copy()
    rho0 = np.array([float(materials[k].rho0) for k in bm])
    rho_i = rho0.copy() if rho is None else np.broadcast_to(np.asarray(rho, float), (n,)).copy()
    mass = rho_i * sp**dim
    h0 = h_factor * sp  # = h_factor (m/ρ)^{1/d} at t = 0
    if E is None:
        E = np.array([float(materials[k].eos.initial_energy()) for k in bm])
    E = np.broadcast_to(np.asarray(E, float), (n,)).copy()
    ghosts = make_ghosts(X, tuple(symmetry_planes), np.inf)
    geom = ULGeometry(mass=f(mass), rho0=f(rho0), h0=f(h0),
                      fixed=jnp.asarray(np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool)),
                      ghost_src=jnp.asarray(ghosts.src, jnp.int32), ghost_sign=f(ghosts.sign),
                      ghost_offset=f(ghosts.offset))
    burn = make_burn(X, h0, materials, bm, detonation, dtype, spacing=sp) if detonation is not None else None
    kern = make_kernel(kernel, dim)
    V0 = rho0 / rho_i
    F0 = burn.fraction(f(0.0), f(V0), f(np.zeros(n))) if burn is not None else f(np.ones(n))
    p0 = []
    for s, e, mi in slices:
        A, B = materials[mi].eos.coefficients(f(V0[s:e]))
        p0.append(F0[s:e] * (A + B * f(E[s:e])))
    p0 = jnp.concatenate(p0)
    vel = np.zeros((n, dim)) if velocity is None else np.broadcast_to(np.asarray(velocity, float), (n, dim)).copy()
    st = ULState(t=f(0.0), x=f(X), v=f(vel), rho=f(rho_i), E=f(E), p=p0, burn=F0, h=f(h0), w_stress=f(0.0))
    ne = n + ghosts.n
    r_est = kern.kappa * h0.max() * (1 + skin)
    static = ULStatic(n=n, dim=dim, body_slices=slices, h_factor=float(h_factor), variable_h=bool(variable_h),
                      h_max_ratio=float(h_max_ratio), capacity=8,
                      cell_capacity=int(math.ceil(r_est / sp.min()) + 1) ** dim + 4,
                      hash_size=1 << max(4, int(math.ceil(math.log2(8 * ne)))), skin=float(skin))
    if search == "levels":
        static = dataclasses.replace(static, level_cell=float(r_est),
                                     search_levels=n_levels_for(r_est * h_max_ratio, r_est))
    elif search != "global":
        raise ValueError(f"ulsph.build: search = {search!r} (global or levels)")
    params = ULParams(dt=f(1.0), kernel=kern, materials=tuple(materials), alpha=f(alpha), beta=f(beta),
                      stress=stress if stress is not None else NoArtificialStress(),
                      gradient=gradient if gradient is not None else PlainGradient(),
                      form=form if form is not None else VolumeForm(), burn=burn)
    static, nl, r_b = _allocate_neighbours(st, kern, geom, static,
                                           capacity=4 * int(np.ceil((r_est / sp.min()) ** dim)) + 8)
    if dt is None:
        c0 = np.asarray(sound_speed(st, params, geom, static))
        if burn is not None:
            c0 = np.maximum(c0, np.where(np.asarray(burn.explosive), np.asarray(burn.D), 0.0))
        c_ref = float(c0.max())
        if not c_ref > 0:
            raise ValueError("ulsph.build: no sound speed at t = 0 to set dt from; give dt")
        dt = cfl * float((h0 / h_factor).min()) / c_ref
    params = eqx.tree_at(lambda p: p.dt, params, f(dt))
    carry = ULCarry(state=st, nl=nl, r_build=r_b, errors=Errors.none(dtype), step=jnp.asarray(0, jnp.int32))
    return ULSimulation(carry=carry, params=params, geom=geom, static=static, meta=dict(meta or {}))
