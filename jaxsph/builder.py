"""Assemble a simulation from bodies (set-up time, numpy + one jitted build).

A :class:`Body` is a set of reference particle positions on a lattice of
spacing ``ℓ`` with a material and an initial velocity.  :func:`assemble`
orders particles body by body (each body is a contiguous slice, so the
constitutive update runs per material without gathers), builds bonds and
ghosts, kernel gradients, the time step, contact capacities and gauges, and
returns a :class:`Simulation`.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .sph import bonds as _bonds
from .sph import ghosts as _ghosts
from .sph.kernels import make_kernel
from .state import DamageParams, Geometry, Ledger, Params, State, Static
from .time.step import Carry, Errors, initial_contact_list

__all__ = ["Body", "Gauge", "Simulation", "assemble", "lattice_block"]


@dataclasses.dataclass
class Body:
    """``X [n, d]`` reference positions (cm), lattice ``spacing`` (cm),
    ``velocity`` (cm/µs) one vector ``[d]`` or one per particle ``[n, d]``."""

    name: str
    X: np.ndarray
    spacing: float
    material: int  # index into the materials tuple
    velocity: tuple = ()


@dataclasses.dataclass
class Gauge:
    """A gauge: weighted mean of ``field`` over ``particles``."""

    name: str
    particles: np.ndarray
    field: str = "stress_xx"
    weights: np.ndarray | None = None


@dataclasses.dataclass
class Simulation:
    """Everything a run needs.  ``carry`` holds the state, the contact list
    and the error record; ``meta`` is plain-Python information for output."""

    carry: Carry
    params: Params
    geom: Geometry
    static: Static
    gauges: list
    bodies: list
    meta: dict

    @property
    def state(self) -> State:
        return self.carry.state

    @property
    def dt(self) -> float:
        return float(self.params.dt)


def lattice_block(lo, hi, spacing, dim):
    """Cell-centred lattice filling the box ``[lo, hi]`` (cm): particles half
    a spacing inside every face, so the body's *surface* is the box."""
    axes = []
    for a in range(dim):
        n = int(round((hi[a] - lo[a]) / spacing))
        if n < 1:
            raise ValueError(f"body extent {hi[a] - lo[a]:.4g} cm along axis {a} is less than the spacing {spacing:.4g} cm")
        axes.append(lo[a] + spacing * (np.arange(n) + 0.5))
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def assemble(bodies, materials, *, dim, kernel="cubic", h_factor=1.3, cfl=0.3,
             q1=1.5, q2=0.06, hourglass=0.0, contact=True, contact_stiffness=1.0,
             contact_q1=1.5, contact_q2=0.06, correction=True, symmetry_planes=(),
             walls=(), velocity_bcs=(), gauges=(), damage="none", damage_params=None,
             lock_transverse=False, dtype=jnp.float64, dt=None, contact_skin=0.5, output_dt=None,
             damage_initiation="normal", damage_area="normalised", damage_break="none", damage_smooth=False, damage_volume="bond", damage_gate="flag", damage_softening="connectivity", contact_rest="spacing", damage_scatter=0.0, damage_seed=0,
             damage_region=None):
    """Build a :class:`Simulation`.

    ``velocity_bcs``: list of ``(particle_indices, axis, value)`` prescribed
    velocity components (value in cm/µs; 0 fixes the component).
    ``walls``: list of ``(point [d], normal [d])`` rigid planes.
    ``dt``: override the CFL time step (µs).  ``damage_region``: optional
    ``[N]`` bool (particle order = bodies concatenated); only bonds with both
    ends inside may be damaged.  ``damage_scatter``: relative standard
    deviation of a seeded (``damage_seed``) per-bond multiplier of the spall
    strength (flaws; clipped to [0.5, 1.5]; the same on both copies of a
    bond).  ``output_dt``: if given, the
    CFL step is shortened (never lengthened) so that it divides it exactly.
    """
    from .damage.bonds import AREAS, BREAKS, INITIATIONS, LAWS
    for name, val, ok in (("damage", damage, LAWS), ("damage_initiation", damage_initiation, INITIATIONS),
                          ("damage_area", damage_area, AREAS), ("damage_break", damage_break, BREAKS),
                          ("damage_volume", damage_volume, ("bond", "particles")),
                          ("damage_gate", damage_gate, ("flag", "traction")),
                          ("damage_softening", damage_softening, ("connectivity", "stress", "reference")),
                          ("contact_rest", contact_rest, ("spacing", "at-damage"))):
        if val not in ok:
            raise ValueError(f"{name} = {val!r}: expected one of {', '.join(ok)}")
    if damage_break.startswith("bond-break") and dim != 1:
        raise ValueError(f"damage_break = {damage_break!r} is 1-D only (thesis §8.4.1.2); dim = {dim}")
    kern = make_kernel(kernel, dim)
    X = np.concatenate([b.X for b in bodies]).astype(float)
    n = len(X)
    spacing = np.concatenate([np.full(len(b.X), b.spacing) for b in bodies])
    body = np.concatenate([np.full(len(b.X), k) for k, b in enumerate(bodies)])
    h = h_factor * spacing
    slices, start = [], 0
    for b in bodies:
        slices.append((start, start + len(b.X), int(b.material)))
        start += len(b.X)

    ghosts = _ghosts.make_ghosts(X, tuple(symmetry_planes), band=kern.kappa * h.max() * 1.0001) \
        if symmetry_planes else _ghosts.no_ghosts(dim)
    table = _bonds.build_bonds(X, h, body, kern.kappa, ghosts)
    se = np.concatenate([spacing, spacing[ghosts.src]])
    he = np.concatenate([h, h[ghosts.src]])
    V0 = se**dim
    rho_b = np.array([float(materials[b.material].rho0) for b in bodies])
    rho0 = rho_b[body]
    mass = rho0 * V0[:n]

    # reference kernel gradients (float64 at set-up)
    hij = 0.5 * (h[:, None] + he[table.nbr])
    dXij = -table.dX  # X_i - X_j
    g = np.asarray(kern.grad(jnp.asarray(dXij), jnp.asarray(hij)))
    g = np.where(table.mask[..., None], g, 0.0)
    w0 = np.where(table.mask, np.asarray(kern.w(jnp.linalg.norm(jnp.asarray(dXij), axis=-1), jnp.asarray(hij))), 0.0)
    area0 = V0[:n, None] * V0[table.nbr] * np.linalg.norm(g, axis=-1)
    from .damage.bonds import normalised_area
    rij = np.linalg.norm(table.dX, axis=-1)
    area_norm = np.asarray(normalised_area(jnp.asarray(rij), jnp.asarray(hij), jnp.asarray(se[:n, None]),
                                           jnp.asarray(se[table.nbr]), dim, kernel))
    area_norm = np.where(table.mask, area_norm, 1.0)
    region = np.ones(n, bool) if damage_region is None else np.asarray(damage_region, bool)
    region_e = np.concatenate([region, region[ghosts.src]])
    bond_region = (region[:, None] & region_e[table.nbr] & table.mask).astype(float)
    strength_scale = np.ones(table.mask.shape)
    if damage_scatter > 0:
        rng = np.random.default_rng(damage_seed)
        raw = np.clip(1.0 + damage_scatter * rng.standard_normal(table.mask.shape), 0.5, 1.5)
        # one value per bond: the copy in the lower (row, slot) position wins
        pr, ps = table.partner_row, table.partner_slot
        rows = np.arange(n)[:, None] * np.ones_like(ps)
        first = (rows < pr) | ((rows == pr) & (np.arange(ps.shape[1])[None, :] <= ps))
        strength_scale = np.where(first, raw, raw[pr, ps])
        strength_scale = np.where(table.mask, strength_scale, 1.0)

    # moduli at the reference state: time step and contact springs
    Kb = np.array([float(materials[b.material].eos.reference_bulk_modulus()) for b in bodies])
    Gb = np.array([float(materials[b.material].strength.shear_modulus(jnp.zeros(()), jnp.ones(()))) for b in bodies])
    Kl = Kb + 4.0 / 3.0 * Gb
    c0 = np.sqrt(Kl / rho_b)
    if dt is None:
        dt = cfl * float(np.min(spacing / c0[body]))
        if output_dt:
            dt = output_dt / math.ceil(output_dt / dt - 1e-9)
    K_c = np.concatenate([Kl[body], Kl[body][ghosts.src]])
    rho_c = np.concatenate([rho0, rho0[ghosts.src]])
    c_c = np.sqrt(K_c / rho_c)

    # boundary conditions
    bc_mask = np.zeros((n, dim), bool)
    bc_value = np.zeros((n, dim))
    for idx, axis, value in velocity_bcs:
        bc_mask[idx, axis] = True
        bc_value[idx, axis] = value
    wp = np.array([w[0] for w in walls], float).reshape(-1, dim)
    wn = np.array([np.asarray(w[1], float) / np.linalg.norm(w[1]) for w in walls]).reshape(-1, dim)

    # gauges
    P = max([len(gg.particles) for gg in gauges], default=1)
    gidx = np.zeros((len(gauges), P), int)
    gw = np.zeros((len(gauges), P))
    for k, gg in enumerate(gauges):
        p_ = np.asarray(gg.particles, int)
        if p_.size == 0:
            raise ValueError(f"gauge {gg.name!r} selects no particles")
        w_ = np.full(len(p_), 1.0 / len(p_)) if gg.weights is None else np.asarray(gg.weights) / np.sum(gg.weights)
        gidx[k, : len(p_)] = p_
        gw[k, : len(p_)] = w_

    sign_e = np.concatenate([np.ones((n, dim)), ghosts.sign])
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    i32 = lambda a: jnp.asarray(a, jnp.int32)  # noqa: E731
    geom = Geometry(
        X=f(X), mass=f(mass), spacing=f(se), V0=f(V0), K_c=f(K_c), rho_c=f(rho_c), c_c=f(c_c),
        body_e=i32(np.concatenate([body, body[ghosts.src]])),
        ghost_src=i32(ghosts.src), ghost_sign=f(ghosts.sign), ghost_offset=f(ghosts.offset),
        nbr=i32(table.nbr), mask=jnp.asarray(table.mask), partner_row=i32(table.partner_row),
        partner_slot=i32(table.partner_slot), nbr_sign=f(sign_e[table.nbr]), dX=f(table.dX), grad0=f(g),
        w0=f(w0), area0=f(area0), area_norm=f(area_norm), damage_region=f(bond_region),
        strength_scale=f(strength_scale),
        L0=jnp.zeros((n, dim, dim), dtype), gt0=jnp.zeros_like(f(g)),
        bc_mask=jnp.asarray(bc_mask), bc_value=f(bc_value), wall_point=f(wp), wall_normal=f(wn),
        gauge_idx=i32(gidx), gauge_w=f(gw),
    )
    # reference correction (used as is while no bond can break)
    from .solvers import tlsph as _tl
    L0 = _tl.correction_matrix(geom, geom.mask.astype(dtype), correction)
    geom = dataclasses.replace(geom, L0=L0, gt0=_tl.corrected_gradient(geom, L0))
    if damage_params is None:
        damage_params = DamageParams(spall_strength=f(0.012), d_crit=f(0.007),
                                     steps_to_failure=f(20.0), width=f(1e-4), area=f(1.0), theta=f(np.pi))
    cast = lambda tree: jax.tree_util.tree_map(  # noqa: E731
        lambda a: jnp.asarray(a, dtype) if isinstance(a, (jax.Array, np.ndarray, float)) and jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating) else a, tree)
    params = Params(
        materials=cast(tuple(materials)), dt=f(dt), q1=f(q1), q2=f(q2), hourglass=f(hourglass),
        contact_stiffness=f(contact_stiffness), contact_q1=f(contact_q1), contact_q2=f(contact_q2),
        damage=cast(damage_params),
    )
    K = table.K
    v0 = np.zeros((n, dim))
    for b, (a_, b_, _) in zip(bodies, slices):
        if len(b.velocity):
            vb = np.asarray(b.velocity, float)
            v0[a_:b_] = vb[..., :dim]  # one velocity [d] or one per particle [n, d]
    z = jnp.zeros((), dtype)
    state = State(
        t=z, u=jnp.zeros((n, dim), dtype), v=f(v0), s=jnp.zeros((n, dim, dim), dtype),
        p=jnp.zeros(n, dtype), q=jnp.zeros(n, dtype), E=jnp.zeros(n, dtype),
        eps_p=jnp.zeros(n, dtype), F=jnp.broadcast_to(jnp.eye(dim, dtype=dtype), (n, dim, dim)),
        d=jnp.zeros((n, dim, dim), dtype), D=jnp.zeros((n, K), dtype), flag=jnp.zeros((n, K), dtype),
        S=jnp.zeros((n, K), dtype), t_break=jnp.full((n, K), jnp.inf, dtype),
        l_touch=jnp.full((n, K), jnp.inf, dtype),
        ledger=Ledger(z, z, z),
    )
    ne = n + ghosts.n
    r_search = (1.0 + contact_skin) * se.max()
    # particles per cell of size r_search (at most ceil(r/ℓ)^d on the lattice),
    # twice for compression and a hash collision; the driver doubles it on overflow
    cell_cap = 2 * int(math.ceil(r_search / se.min())) ** dim + 8
    static = Static(
        dim=dim, n=n, n_ghost=ghosts.n, body_slices=tuple(slices), correction=correction,
        contact=contact, contact_capacity=8, cell_capacity=cell_cap, contact_skin=contact_skin,
        hash_size=1 << max(4, int(math.ceil(math.log2(8 * ne)))), hourglass=bool(hourglass > 0),
        damage=damage, initiation=damage_initiation, area=damage_area, break_criterion=damage_break,
        smooth=damage_smooth, damage_volume=damage_volume, damage_gate=damage_gate, softening=damage_softening, contact_rest=contact_rest, gauge_fields=tuple(gg.field for gg in gauges), lock_transverse=lock_transverse,
    )
    # measure the contact-list occupancy at t = 0 and allocate with margin
    probe = initial_contact_list(state, geom, static, capacity=max(64, 4 * K))
    cap = int(probe.max_count) + max(8, int(0.5 * int(probe.max_count)))
    static = dataclasses.replace(static, contact_capacity=cap)
    clist = initial_contact_list(state, geom, static)
    carry = Carry(state=state, clist=clist, errors=Errors.none(dtype), step=jnp.asarray(0, jnp.int32))
    meta = {
        "n_particles": n, "n_ghosts": int(ghosts.n), "n_bonds": int(table.mask[:, :].sum()),
        "bond_slots": K, "dt_us": float(dt), "dim": dim, "kernel": kernel, "h_factor": h_factor,
        "bodies": [{"name": b.name, "n": len(b.X), "slice": s_[:2]} for b, s_ in zip(bodies, slices)],
        "contact_capacity": cap, "dtype": jnp.dtype(dtype).name,
        "initial_energy": float(0.5 * np.sum(mass[:, None] * v0**2)),
    }
    return Simulation(carry=carry, params=params, geom=geom, static=static, gauges=list(gauges),
                      bodies=list(bodies), meta=meta)
