"""Expanding-ring fragmentation in 2-D plane strain.

A thin copper ring (mean radius ``ring.radius``, wall ``ring.thickness``)
is given a uniform radial velocity ``ring.velocity`` with a seeded random
perturbation of relative amplitude ``ring.perturbation`` (one value per
angular column of particles, so the ring has flaws of no preferred place).
The hoop strain rate is ``ε̇ = v / R``.  Bonds fail by the damage model;
fragments are the connected components over intact bonds.

Particles sit on ``n_r`` concentric rings of radius ``r_k`` with
``round(2π r_k / ℓ)`` particles each (spacing ≈ ℓ both ways), volume
``ℓ · 2π r_k / n_θ`` — set through the particle spacing ``ℓ`` of a
square lattice, so a particle's volume is ``ℓ²`` to within the ring's
curvature (``t / R`` ≪ 1).

Plastic flow caps the hoop stress of a thin ring near its flow stress
(σ_θ ≈ 2 σ0/√3 ≈ 0.17 GPa for OFHC in plane strain, rising by 0.58 GPa per
unit plastic strain), far below the plate-impact spall strength (1.2 GPa):
with that Σ the ring stretches without a single flagged bond.  The
problem's default Σ is therefore 0.2 GPa, with a seeded flaw field
(``ring.flaw_scatter`` = 0.2 relative, one value per ``ring.flaw_size`` =
0.5 mm of arc, so the flaws do not change with the spacing), growth gated
by the present traction at both ends of a bond (``damage.growth =
traction``: a crack's release arrests its neighbours) — a fracture-machinery
test, not a copper calibration.  The fracture values are the ring's
material's, ``ofhc_copper_ring`` (``[variants.ring]`` of
``materials/data/ofhc_copper.toml``, the rate-form ``cochran-banner`` law,
which cites this docstring); ``damage.region = all`` and
``contact.rest_length`` are this problem's keys.  Three further settings
are what make it run (docs/problems.md, *Ring*, measured there):

- ``damage.softening = reference``: the reference correction for every
  bond, so damage scales ``F − I``, ``Ḟ`` and the force alike.  With the
  renormalised correction, a particle held by a few damaged bonds measured
  the neck's opening as its own strain (J = 1.4, p = −28 GPa), and the
  runs stopped on CFL violations at 3–6 µs.
- ``contact.rest_length = at-damage``: a bonded pair's contact distance is
  its length when the bond first took damage.  With the spacing, pairs that
  plastic flow had already brought closer were pushed apart as their bonds
  weakened: energy +78 % by 10 µs, against +1.3 % with this setting.
- ``damage.d_crit = 0.0007 cm`` (a tenth of the Panov value): a flagged
  bond then fails in about 0.2 µs instead of about 2 µs (estimated from the
  rate law at the bond-opening rate ``ε̇ ℓ``), instead of lingering partly
  damaged.
  Measured at 20 µs, energy balance at 0.2 / 0.1 / 0.05 mm: 3.3 / 1.4 /
  3.7 % with 0.0007 cm, against 1.9 / 13.9 / > 54 % with 0.007 cm, whose
  slowly failing bonds leave weakly held particles that rattle (p from −11
  to +5 GPa, 1.1 % more kinetic energy than the ring started with).

Two reference estimates are written to ``summary.json``.

*Mott* (N. F. Mott, Proc. R. Soc. A 189 (1947) 300; the form of D. E.
Grady, *Fragmentation of Rings and Shells*, Springer 2006, ch. 2): a crack
unloads the ring on each side over a length ``x(t)`` that it brings to rest
relative to itself.  The momentum of that zone, ``ρ ε̇ x²/2``, grows at the
rate of the flow stress ``Y`` acting at its edge, so ``x(t) = sqrt(2 Y t /
(ρ ε̇))``.  Cracks keep nucleating for the time ``τ`` the hoop stress
(hardening at ``dσ_θ/dt = (4/3) E_p ε̇`` in plane strain) takes to cross the
flaws' scatter of Σ, ``τ = s Σ / ((4/3) E_p ε̇)``.  With ``Y = Σ``, the
fragment length is ``≈ 2 x(τ)`` (``mott_fragment_size_mm``,
``mott_fragments = 2πR / 2x``).  That prefactor is a convention, uncertain
by about a factor of 2.

*Grady–Kipp*, the stress-limited estimate for a brittle solid, is the
fragment size
``s = 2 Σ / (ρ c ε̇)`` (time to load to Σ at ε̇, ``Σ/(ρ c² ε̇)``, times the
two unloading waves from neighbouring cracks; Grady, J. Mech. Phys.
Solids 36 (1988) 353; Kipp & Grady 1985), given as ``grady_fragments``
``= 2π R / s``.  It assumes elastic loading to Σ at the sound speed, which a
plastic ring does not do; it is reported for reference (134 at the defaults).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..builder import Body, assemble
from ..config import ConfigError, Key
from ..damage.base import particle_damage
from ..damage.ductile import gaussian_field
from ..damage.fragments import fragments_of
from ..output.gauges import gauge_units
from ..output.plots import _pyplot
from ..output.summary import PIECE_MIN_PARTICLES, split_fragments
from ..files import save_figure
from .common import (CONTACT_SCHEMA, DAMAGE_SCHEMA, RUN_SCHEMA, SPH_SCHEMA, builder_kwargs, gauges_from,
                     material_schema, materials_from)

DESCRIPTION = "2-D plane-strain expanding copper ring: fragmentation and fragment counts"
KIND = "tl"  # built by jaxsph.builder, run by jaxsph.time.driver

# copper with the ring's fracture settings (materials/data/ofhc_copper.toml, [variants.ring]), and
# ARMCO iron with its own (materials/data/armco_iron.toml): ring.material picks one
MATERIAL_NAMES = ("ofhc_copper_ring", "armco_iron")

SCHEMA = {
    **RUN_SCHEMA,
    **SPH_SCHEMA,
    **CONTACT_SCHEMA,
    **DAMAGE_SCHEMA,
    "ring.radius": Key(10.0, "mm", "length", "mean radius R", positive=True),
    "ring.thickness": Key(1.0, "mm", "length", "wall thickness", positive=True),
    "ring.velocity": Key(200.0, "m/s", "velocity", "radial velocity at t = 0 (strain rate v/R)", positive=True),
    "ring.perturbation": Key(0.02, "", "dimensionless", "relative amplitude of the seeded velocity perturbation",
                             nonnegative=True),
    "ring.material": Key(MATERIAL_NAMES[0], doc="the ring's material (its fracture law and values are the "
                         "material's)", choices=MATERIAL_NAMES, kind=str),
    "ring.perturbation_length": Key(0.0, "mm", "length", "correlation length of the velocity perturbation: a "
                                    "Gaussian random field of the angle, along the mean circle (the same across the wall "
                                    "and at every spacing); 0 = one value per angular column of particles", nonnegative=True),
    "ring.seed": Key(1, doc="random seed of the perturbation and the flaws", kind=int),
    "ring.flaw_scatter": Key(0.2, "", "dimensionless", "relative scatter of the spall-strength multiplier of the "
                             "flaws (one value per angular bin of width ring.flaw_size, across the wall)",
                             nonnegative=True),
    "ring.flaw_size": Key(0.5, "mm", "length", "angular size of a flaw bin, at the mean radius (resolution-free)",
                          positive=True),
    **material_schema(MATERIAL_NAMES),
}
# ring defaults: 2-D, a coarser lattice, a longer run (the fracture settings are its material's, see module docstring)
SCHEMA["run.dim"] = Key(2, doc="the ring is 2-D plane strain", choices=(2,), kind=int)
SCHEMA["run.t_end"] = Key(20.0, "us", "time", "end time of the run", positive=True)
SCHEMA["run.output_dt"] = Key(0.05, "us", "time", "interval between recorded outputs", positive=True)
SCHEMA["sph.spacing"] = Key(0.2, "mm", "length", "particle spacing", positive=True)
SCHEMA["damage.region"] = Key("all", doc="bodies whose bonds may be damaged (comma list or 'all')", kind=str)
SCHEMA["contact.rest_length"] = Key("at-damage", doc="contact distance of a bonded pair: its length when the bond "
                                    "first took damage", choices=("spacing", "at-damage"), kind=str)


def fracture_material(flat) -> str:
    """The library entry whose ``[fracture.<law>]`` tables give the damage defaults: the ring's."""
    return flat.get("ring.material", MATERIAL_NAMES[0])


def ring_particles(R, t, dx):
    """Reference positions ``[n, 2]`` (cm) and layer index of a ring lattice."""
    n_r = max(1, int(round(t / dx)))
    rs = R - 0.5 * t + dx * (np.arange(n_r) + 0.5)
    pts, lay, col = [], [], []
    for k, r in enumerate(rs):
        n_t = int(round(2 * math.pi * r / dx))
        th = 2 * math.pi * (np.arange(n_t) + 0.5 * (k % 2)) / n_t
        pts.append(np.stack([r * np.cos(th), r * np.sin(th)], 1))
        lay.append(np.full(n_t, k))
        col.append(th)
    return np.concatenate(pts), np.concatenate(lay), np.concatenate(col)


def _with_flaws(sim, X, R, size, scatter, seed, fold=False):
    """Multiply each bond's Σ by its flaw bin's seeded factor (the bin of the
    bond's midpoint angle; bins of arc length ``size`` at ``R``, so the flaw
    field does not change with the particle spacing).  Bonds to mirror
    ghosts use the ghost's reference position; ``fold``: the angle of the
    midpoint folded into the first quadrant (``|x|, |y|``), so that a
    bond across a symmetry plane and its mirror copy get the same factor."""
    g = sim.geom
    if g.strength_scale.shape[1] == 0:  # no fracture model: no Σ to scatter (the array has width 0)
        return sim
    nbr, mask = np.asarray(g.nbr), np.asarray(g.mask)
    n_bin = max(1, int(round(2 * math.pi * R / size)))
    rng = np.random.default_rng(seed + 7919)
    fac = np.clip(1.0 + scatter * rng.standard_normal(n_bin), 0.5, 1.5)
    src, sign, off = np.asarray(g.ghost_src), np.asarray(g.ghost_sign), np.asarray(g.ghost_offset)
    # sph.ghosts.extended_positions in NumPy, in X's own precision (float64 also in a float32 run)
    Xe = np.concatenate([X, X[src] * sign + off]) if len(src) else X
    mid = 0.5 * (X[:, None, :] + Xe[nbr])
    if fold:
        mid = np.abs(mid)
    th = np.mod(np.arctan2(mid[..., 1], mid[..., 0]), 2 * math.pi)
    b = np.minimum((th / (2 * math.pi) * n_bin).astype(int), n_bin - 1)
    scale = np.where(mask, np.asarray(g.strength_scale) * fac[b], 1.0)
    geom = eqx.tree_at(lambda gg: gg.strength_scale, g, jnp.asarray(scale, g.strength_scale.dtype))
    sim.geom = geom
    sim.meta["flaw_bins"] = n_bin
    return sim


def _layer(lay, k):
    """Indices of the ring's radial layer ``k`` (0 the innermost)."""
    if not 0 <= k <= lay.max():
        raise ConfigError(f"gauge layer {k} is outside the ring (0..{lay.max()})")
    return np.nonzero(lay == k)[0]


def build(res):
    R, t, dx = res["ring.radius"], res["ring.thickness"], res["sph.spacing"]
    if t < dx * 0.999:
        raise ConfigError(f"ring.thickness = {t * 10:.4g} mm is thinner than one spacing ({dx * 10:.4g} mm)")
    if t >= R:
        raise ConfigError("ring.thickness must be less than ring.radius")
    X, lay, th = ring_particles(R, t, dx)
    r = np.linalg.norm(X, axis=1)
    if res["ring.perturbation_length"] > 0:
        # a field in space, taken on the mean circle (the same across the wall and at every spacing)
        mid = R * X / r[:, None]
        pert = 1.0 + res["ring.perturbation"] * gaussian_field(mid, res["ring.perturbation_length"], res["ring.seed"])
    else:  # one value per angular column
        rng = np.random.default_rng(res["ring.seed"])
        n_col = int(round(2 * math.pi * R / dx))
        col = np.floor(th / (2 * math.pi) * n_col).astype(int) % n_col
        pert = (1.0 + res["ring.perturbation"] * rng.standard_normal(n_col))[col]
    v = res["ring.velocity"] * pert[:, None] * X / r[:, None]
    name = res["ring.material"]
    mats = materials_from(res, [name], builder_kwargs(res)["dtype"])
    body = Body("ring", X, dx, 0, v)
    # a gauge on the particle nearest +x of the outer layer: its x velocity is radial there
    outer = np.nonzero(lay == lay.max())[0]
    g0 = outer[np.argmin(np.abs(np.arctan2(X[outer, 1], X[outer, 0])))]
    gauges, gauge_specs = gauges_from(
        res, [body], lambda bi, k: _layer(lay, k),
        [("radial_velocity", {"body": "ring", "particles": [int(g0)], "field": "velocity_x"})])
    sim = assemble([body], mats, gauges=gauges, **builder_kwargs(res))
    if res["ring.flaw_scatter"] > 0:
        sim = _with_flaws(sim, X, R, res["ring.flaw_size"], res["ring.flaw_scatter"], res["ring.seed"])
    rho = float(mats[0].rho0)
    c = float(np.sqrt(sim.geom.K_c[0] / sim.geom.rho_c[0]))
    rate = res["ring.velocity"] / R  # 1/µs
    sig = res.get("damage.spall_strength", 0.0)  # (no damage: no Σ, no estimate)
    s = 2.0 * sig / (rho * c * rate)  # cm, the Grady–Kipp size
    # Mott estimate (see the module docstring): fractures spread over the time
    # τ the hardening hoop stress takes to cross the flaws' scatter of Σ; each
    # unloads x(τ) = sqrt(2 Σ τ / (ρ ε̇)) on both sides
    Ep = res[f"materials.{name}.Ep"]  # (0 for a Johnson–Cook material: no estimate)
    tau = res["ring.flaw_scatter"] * sig / (4.0 / 3.0 * Ep * rate) if Ep > 0 else 0.0
    x_mott = math.sqrt(2.0 * sig * tau / (rho * rate))
    sim.summary_extra = dict(strain_rate_per_s=rate * 1e6, grady_fragment_size_mm=10 * s,
                             grady_fragments=2 * math.pi * R / s if s > 0 else None, mott_time_us=tau,
                             mott_fragment_size_mm=10 * 2 * x_mott,
                             mott_fragments=2 * math.pi * R / (2 * x_mott) if x_mott > 0 else None)
    sim.plot_gauges = plot_gauges
    sim.plot_damage = plot_damage
    sim.gauge_specs = gauge_specs
    return sim


def plot_gauges(out_dir, res):
    """``gauges.png`` for the ring: the radial velocity of the outer particle
    at θ = 0 (its x velocity: radial there while it moves along +x)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for gg in res.sim.gauges:
        sc, unit = gauge_units(gg.field)
        ax.plot(res.time, res.gauges[gg.name] * sc, lw=1.2, label=gg.name)
    ax.set_xlabel("time (µs, from the start of the run)")
    ax.set_ylabel("radial velocity (m/s)")
    ax.set_title("expanding ring: radial velocity of the outer particle at θ = 0", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, f"{out_dir}/gauges.png", dpi=120)
    plt.close(fig)


def plot_damage(out_dir, sim):
    """``damage.png`` for the ring: the particle damage (fraction of bonds
    broken) against the reference angle θ, the mean over the wall's layers
    in bins of one spacing of arc; the cracks are the peaks."""
    plt = _pyplot()
    X = np.asarray(sim.geom.X[: sim.static.n], float)
    pd = np.asarray(particle_damage(sim.carry.state.D, sim.geom.mask))[: sim.static.n]
    th = np.degrees(np.mod(np.arctan2(X[:, 1], X[:, 0]), 2 * math.pi))
    R = float(np.mean(np.linalg.norm(X, axis=1)))
    nb = max(36, int(round(2 * math.pi * R / float(sim.geom.spacing[0]))))
    b = np.minimum((th / 360.0 * nb).astype(int), nb - 1)
    cnt = np.bincount(b, minlength=nb)
    mean = np.bincount(b, weights=pd, minlength=nb) / np.maximum(cnt, 1)
    fr = fragments_of(sim)
    pieces, debris = split_fragments(fr.count)
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    ax.plot((np.arange(nb) + 0.5) * 360.0 / nb, mean, lw=1.0)
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 45))
    ax.set_xlabel("reference angle θ (degrees)")
    ax.set_ylabel("particle damage\n(fraction of bonds broken)")
    ax.set_title(f"damage around the ring at t = {float(sim.carry.state.t):.1f} µs: {int(pieces.sum())} pieces "
                 f"(≥ {PIECE_MIN_PARTICLES} particles) + {int(debris.sum())} debris", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, f"{out_dir}/damage.png", dpi=120)
    plt.close(fig)


def headline(summ: dict) -> str:
    """What ``jaxsph run ring`` prints at the end: pieces and debris against
    the Mott and Grady–Kipp estimates, and the energy balance."""
    out = []
    if "n_pieces" in summ:
        out.append(f"{summ['n_pieces']} pieces (≥ {summ['piece_min_particles']} particles) + "
                   f"{summ['n_debris']} debris")
    if summ.get("mott_fragments") is not None:
        out.append(f"Mott estimate {summ['mott_fragments']:.0f}, Grady–Kipp {summ['grady_fragments']:.0f}")
    if summ.get("energy_balance_max_rel") is not None:
        out.append(f"energy balance {100 * summ['energy_balance_max_rel']:.2f} %")
    return "; ".join(out)
