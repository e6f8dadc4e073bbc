"""The Taylor bar: a copper rod onto a rigid wall.

The benchmark (A. Kamoulakos, "A simple 'benchmark' for impact", Bench Mark,
1990, pp. 31–35): a copper rod of radius 3.2 mm and length 32.4 mm hits a
rigid, frictionless wall at 227 m/s; bilinear elastic-plastic copper
(E = 117 GPa, ν = 0.35, ρ = 8930 kg/m³, yield 400 MPa, tangent modulus
100 MPa, the ``taylor_copper`` material); results at 80 µs.

**Reference** (:data:`REFERENCE`): the DYNA3D results (J. O. Hallquist and
D. J. Benson, DYNA3D user's manual, rev. 3, UCID-19592, LLNL 1987) that the
Ansys Technology Showcase, chapter 17 "Impact of a Metal Bar on a Rigid
Wall", takes as its reference: final length 21.66 mm, mushroom (footprint)
radius 7.02 mm, largest equivalent plastic strain 3.24.  These numbers were
read in a public validation report that quotes the showcase (the femahoy
``taylor-bar-impact`` case), not in the showcase itself.  The same report's
CalculiX C3D8R mesh study (1296 / 4320 / 14580 elements: 21.21 / 21.29 /
21.36 mm, 6.36 / 6.72 / 6.94 mm) extrapolates to 21.58 mm and 7.27 mm: the
published FE values scatter by a few tenths of a millimetre.  No published
profile was found, so ``profile.png`` marks the two reference dimensions.

**Model.** 3-D, a quarter of the rod between the symmetry planes x = 0 and
y = 0 (mirror ghosts), axis along z, the wall the plane z = 0 with normal +z
(``boundaries.walls``: a penalty spring and damper along the normal only, so
the wall is frictionless, as in the benchmark).  The rod starts touching
the wall (its surface, half a spacing below the lowest particle centres, at
z = 0) and moves at −``taylor.velocity``.  Particles sit on quarter rings
(ring k at ``(k + ½) R / n_r``, ``round((π/2) r_k / ℓ)`` particles each,
``n_r = round(R / ℓ)``) in ``n_z = round(L / ℓ)`` layers, so the rod's
surface is the cylinder; the particle spacing used by the solver is
``(V / N)^{1/3}`` of the quarter rod's volume V over its N particles, so the
mass is exact (``summary.json``: ``spacing_mm``).

**Measured** (:func:`measure`, into ``summary.json``):

- ``final_length_mm``: mean z of the reference top layer's centres plus half
  a spacing, minus the lowest centre less half a spacing (the rod's length,
  on the wall or off it);
- ``footprint_radius_mm``: the radius of the contact face, the largest
  distance from the axis of the particles whose centres lie within half a
  spacing of the lowest centre (on the wall: centre below one spacing),
  plus half a spacing;
- ``footprint_radius_extent_mm``: the same face, each particle's centre
  radius plus its deformed half-extent along the radius, ``½ ℓ |Fᵀ e_r|``
  (the reference ball of diameter ℓ mapped by ``F``), instead of ``½ ℓ``;
- ``final_length_extent_mm``: the same length between the material's own
  surfaces, each end particle's centre ± ``½ ℓ |Fᵀ e_z|``;
- ``max_plastic_strain``: the largest equivalent plastic strain;
- ``column_inversions``: the fraction of vertically adjacent pairs of the
  lattice (same reference (X, Y)) whose order along z has inverted (0 in
  the continuum: material points do not pass each other), and
  ``layer0_max_height_mm``: how far the first layer has risen.

**Reference-configuration update** (``taylor.reference_update``, default
0.3; ``jaxsph.sph.rereference``): when a particle's principal stretch
relative to the reference reaches ``exp(±0.3)`` (checked every
``taylor.reference_update_dt`` = 1 µs) the current configuration becomes
the reference (bonds, ghosts, kernel gradients re-made). Hourglass control
(``sph.hourglass = 0.1``) measures its misfit against the original
configuration with the total F (``sph.hourglass_reference = original``):
measured against the last update instead, every update forgives the misfit
and particles near the wall pass through each other (5–9 % of the lattice's
vertically adjacent pairs inverted, the footprint moving away from the
reference as the spacing shrinks; ``benchmarks/taylor_resolution.py``).  Total Lagrangian
(0) goes unstable at 0.4 mm (33 µs): the flattened core's reference kernel
is squeezed to 0.09 of its size along the axis, below the fixed step's
Courant number, which the volumetric CFL check does not see.

Johnson–Cook: the material is a config table, so
``--set materials.taylor_copper.strength=johnson-cook`` (with that model's
constants) selects another strength model once it is registered in
``materials.library.STRENGTH_MODELS``.
"""

from __future__ import annotations

import math

import numpy as np

from ..builder import Body, ReferenceUpdate, assemble
from ..config import ConfigError, Key
from ..output.plots import plot_profile
from ..sph.ghosts import SymmetryPlane
from .common import CONTACT_SCHEMA, RUN_SCHEMA, SPH_SCHEMA, builder_kwargs, gauges_from, material_schema, materials_from

DESCRIPTION = "Taylor bar: 3.2 x 32.4 mm copper rod onto a rigid frictionless wall at 227 m/s (3-D quarter)"
KIND = "tl"  # built by jaxsph.builder, run by jaxsph.time.driver

MATERIAL_NAMES = ("taylor_copper",)

# DYNA3D via the Ansys Technology Showcase ch. 17 (module docstring); mm, mm, 1
REFERENCE = {"final_length_mm": 21.66, "footprint_radius_mm": 7.02, "max_plastic_strain": 3.24,
             "radius_mm": 3.2, "length_mm": 32.4, "velocity_m_s": 227.0,
             "source": "Kamoulakos 1990 benchmark; DYNA3D (Hallquist & Benson 1987) as quoted by the "
                       "Ansys Technology Showcase ch. 17"}

# the CalculiX C3D8R mesh study of the same report (module docstring): elements, final length, footprint (mm)
REFERENCE_FE_STUDY = {"elements": [1296, 4320, 14580], "final_length_mm": [21.21, 21.29, 21.36],
                      "footprint_radius_mm": [6.36, 6.72, 6.94], "extrapolated_length_mm": 21.58,
                      "extrapolated_footprint_mm": 7.27,
                      "source": "CalculiX C3D8R study of the femahoy taylor-bar-impact case"}

SCHEMA = {
    **RUN_SCHEMA,
    **SPH_SCHEMA,
    **CONTACT_SCHEMA,
    "taylor.radius": Key(3.2, "mm", "length", "rod radius", positive=True),
    "taylor.length": Key(32.4, "mm", "length", "rod length", positive=True),
    "taylor.velocity": Key(227.0, "m/s", "velocity", "impact velocity (towards the wall, -z)", positive=True),
    "taylor.model": Key("quarter", doc="a quarter of the rod between the symmetry planes x = 0 and y = 0 (quarter; "
                        "one particle per layer on the innermost quarter ring), or the whole rod (full: 4x the "
                        "particles, no ghosts, the axis inside the lattice)", choices=("quarter", "full"), kind=str),
    "taylor.reference_update": Key(0.3, "", "dimensionless",
                                   "update the TL-SPH reference configuration (re-bond from the current positions, "
                                   "jaxsph.sph.rereference) when a particle's principal stretch relative to it "
                                   "reaches exp(±value); 0 = total Lagrangian (stops at 0.4 mm, docs/problems.md *Taylor bar*)",
                                   nonnegative=True),
    "taylor.reference_update_dt": Key(1.0, "us", "time", "interval between checks of taylor.reference_update",
                                      positive=True),
    **material_schema(MATERIAL_NAMES),
}
SCHEMA["run.dim"] = Key(3, doc="the Taylor bar is a 3-D quarter rod", choices=(3,), kind=int)
SCHEMA["run.t_end"] = Key(80.0, "us", "time", "end time of the run (the benchmark's 80 µs)", positive=True)
SCHEMA["run.output_dt"] = Key(0.5, "us", "time", "interval between recorded outputs", positive=True)
SCHEMA["run.snapshots"] = Key(8, doc="number of full particle snapshots written to result.h5", kind=int,
                              nonnegative=True)
SCHEMA["sph.spacing"] = Key(0.5333, "mm", "length", "particle spacing (6 rings across the radius; 0.4 mm stops on a "
                           "CFL violation in the core at 33 µs, docs/problems.md *Taylor bar*)", positive=True)
# numerics measured on this problem (docs/problems.md, *Taylor bar*): with the SPH bulk viscosity (2.0, 0.5)
# or without hourglass control the flattened core near the axis goes unstable (CFL stops at 22-47 µs)
SCHEMA["run.cfl"] = Key(0.15, "", "dimensionless", "Courant number (0.2 and 0.3 stop on CFL violations in the "
                        "flattened core at 0.8 mm)", positive=True)
SCHEMA["sph.q1"] = Key(1.5, "", "dimensionless", "bulk viscosity Q1 (DYNA's default, as the benchmark's FE codes)",
                       nonnegative=True)
SCHEMA["sph.q2"] = Key(0.06, "", "dimensionless", "bulk viscosity Q2 (DYNA's default, as the benchmark's FE codes)",
                       nonnegative=True)
SCHEMA["sph.hourglass"] = Key(0.1, "", "dimensionless", "Ganzenmüller hourglass control alpha (0.1, measured against "
                              "the original configuration: the particles keep their order, docs/validation.md *Taylor bar*)",
                              nonnegative=True)
SCHEMA["sph.hourglass_reference"] = Key("original", doc="the configuration the hourglass error is measured against "
                                        "with the reference update: the original one with the total F (original; with "
                                        "updated, each update forgives the error and particles pass through each other "
                                        "near the wall)", choices=("updated", "original"), kind=str)


def rod_particles(R, L, dx, full=False):
    """Reference positions ``[N, 3]`` (cm) of the quarter rod (x, y ≥ 0, the
    axis along z, the lower face at z = 0) — or of the whole rod with
    ``full`` — the effective spacing ``(V/N)^{1/3}`` (cm) and the layer index
    ``[N]`` (0 at the wall)."""
    n_r = max(1, int(round(R / dx)))
    n_z = max(1, int(round(L / dx)))
    dr, dz = R / n_r, L / n_z
    span = 2.0 * math.pi if full else 0.5 * math.pi
    xy = []
    for k in range(n_r):
        r = (k + 0.5) * dr
        n_t = max(1, int(round(span * r / dr)))
        th = span * (np.arange(n_t) + 0.5) / n_t
        xy.append(np.stack([r * np.cos(th), r * np.sin(th)], 1))
    xy = np.concatenate(xy)
    z = (np.arange(n_z) + 0.5) * dz
    X = np.concatenate([np.column_stack([xy, np.full(len(xy), zk)]) for zk in z])
    layer = np.repeat(np.arange(n_z), len(xy))
    spacing = ((span / (2.0 * math.pi)) * math.pi * R**2 * L / len(X)) ** (1.0 / 3.0)
    return X, spacing, layer


def build(res):
    R, L, dx = res["taylor.radius"], res["taylor.length"], res["sph.spacing"]
    if R < dx * 0.999 or L < dx * 0.999:
        raise ConfigError(f"sph.spacing = {dx * 10:.4g} mm is larger than the rod's radius or length")
    full = res["taylor.model"] == "full"
    X, spacing, layer = rod_particles(R, L, dx, full=full)
    kw = builder_kwargs(res)
    mats = materials_from(res, list(MATERIAL_NAMES), kw["dtype"])
    body = Body("rod", X, spacing, 0, (0.0, 0.0, -res["taylor.velocity"]))
    top = np.nonzero(layer == layer.max())[0]
    bottom = np.nonzero(layer == 0)[0]
    centre = bottom[np.argmin(np.hypot(X[bottom, 0], X[bottom, 1]))]

    def zlayer(bi, k):
        if not 0 <= k <= layer.max():
            raise ConfigError(f"gauge layer {k} is outside the rod (0..{layer.max()}, 0 at the wall)")
        return np.nonzero(layer == k)[0]

    gauges, gauge_specs = gauges_from(
        res, [body], zlayer,
        [("tail_velocity", {"body": "rod", "layer": int(layer.max()), "field": "velocity_z"}),
         ("impact_eps_p", {"body": "rod", "particles": [int(centre)], "field": "eps_p"})])
    planes = [] if full else [SymmetryPlane(0, 0.0), SymmetryPlane(1, 0.0)]
    walls = [(np.zeros(3), np.array([0.0, 0.0, 1.0]))]
    sim = assemble([body], mats, symmetry_planes=planes, walls=walls, gauges=gauges, **kw)
    sim.meta["impact_time_us"] = 0.0
    threshold = float(res["taylor.reference_update"])
    sim.reference_update = ReferenceUpdate(threshold, float(res["taylor.reference_update_dt"])) \
        if threshold else None
    sim.meta["top_layer"] = top
    sim.meta["layer"] = layer
    sim.meta["rod_mm"] = (10.0 * R, 10.0 * L)
    sim.summary_extra = {"spacing_mm": 10.0 * spacing, "reference": dict(REFERENCE)}
    sim.post = post
    sim.gauge_specs = gauge_specs
    return sim


def measure(sim) -> dict:
    """Final length, footprint radius (mm) and largest plastic strain of the
    state of ``sim`` (definitions in the module docstring)."""
    st = sim.carry.state
    x = np.asarray(sim.geom.X + st.u, float)
    ell = float(sim.geom.spacing[0])
    F = np.asarray(st.F, float)
    # each particle's half-extent along z, ½ ℓ |Fᵀ e_z| (the reference ball of diameter ℓ mapped by F), and
    # the distance at which the wall holds its centre: that, or ½ ℓ (contact.wall_standoff)
    hz = 0.5 * ell * np.linalg.norm(F[:, 2, :], axis=1)
    s = hz if sim.params.contact.wall_deformed else np.full(len(x), 0.5 * ell)
    lower = x[:, 2] - s
    bottom = lower.min()
    top = sim.meta["top_layer"]
    length = np.mean(x[top, 2] + s[top]) - bottom
    face = lower < bottom + 0.5 * ell
    r = np.hypot(x[:, 0], x[:, 1])
    # the particle's deformed extent: the reference ball of diameter ℓ maps to an ellipsoid whose half
    # width along a unit n is ½ ℓ |Fᵀ n| (½ ℓ undeformed; ½ ℓ λ_r for a particle stretched radially)
    e_r = np.column_stack([x[:, 0], x[:, 1], np.zeros(len(x))]) / np.maximum(r, 1e-300)[:, None]
    half_r = 0.5 * ell * np.linalg.norm(np.einsum("nba,nb->na", F, e_r), axis=1)
    # the same length from the deformed extents along z at both ends (the material's own surfaces)
    length_ext = np.mean(x[top, 2] + hz[top]) - np.min(x[:, 2] - hz)
    return {"final_length_mm": 10.0 * length, "final_length_extent_mm": 10.0 * length_ext,
            "footprint_radius_mm": 10.0 * (r[face].max() + 0.5 * ell),
            "footprint_radius_extent_mm": 10.0 * float(np.max(r[face] + half_r[face])),
            "max_plastic_strain": float(np.max(np.asarray(st.eps_p))),
            "wall_gap_mm": 10.0 * bottom,
            **particle_order(x, sim.meta["layer"])}


def particle_order(x, layer) -> dict:
    """Whether the particles kept their order along the rod, from current
    positions ``x [N, 3]`` and the lattice's layer index (:func:`rod_particles`:
    layer-major, the same (X, Y) order in every layer).  In the continuum
    material points do not pass each other, so in each column of the
    lattice (particles at the same reference (X, Y)) the layers stay in the
    order of their heights.  ``column_inversions``: the fraction of
    vertically adjacent reference pairs whose current order along z is
    inverted (0 in the continuum); ``layer0_max_height_mm``: how far above
    the rod's lowest centre the first layer's particles have risen (the
    impact face's own material, which a frictionless wall lets slide but not
    lift)."""
    layer = np.asarray(layer)
    z = np.asarray(x)[:, 2].reshape(int(layer.max()) + 1, -1)
    return {"column_inversions": float(np.mean(np.diff(z, axis=0) < 0)),
            "layer0_max_height_mm": 10.0 * float(z[0].max() - z.min())}


def profile(sim, bins=None):
    """The deformed outline: for bins of current height of one spacing, the
    largest particle radius plus half a spacing.  Returns ``(z_mm, r_mm)``
    (bin centres above the rod's lowest surface point, outline radii)."""
    x = np.asarray(sim.geom.X + sim.carry.state.u, float)
    ell = float(sim.geom.spacing[0])
    z = x[:, 2] - (x[:, 2].min() - 0.5 * ell)
    r = np.hypot(x[:, 0], x[:, 1])
    k = np.floor(z / ell).astype(int)
    zs, rs = [], []
    for b in np.unique(k):
        sel = k == b
        zs.append(z[sel].mean())
        rs.append(r[sel].max() + 0.5 * ell)
    return 10.0 * np.array(zs), 10.0 * np.array(rs)


def post(out_dir, res) -> dict:
    """After the run: the :func:`measure` entries for ``summary.json`` and
    ``profile.png``."""
    sim = res.sim
    m = measure(sim)
    z, r = profile(sim)
    x = np.asarray(sim.geom.X + sim.carry.state.u, float)
    rz = (10.0 * np.hypot(x[:, 0], x[:, 1]), 10.0 * (x[:, 2] - x[:, 2].min() + 0.5 * float(sim.geom.spacing[0])))
    plot_profile(out_dir, z, r, particles=rz, initial=sim.meta["rod_mm"],
                 reference={"final length": REFERENCE["final_length_mm"],
                            "footprint radius": REFERENCE["footprint_radius_mm"]},
                 measured=m, title=f"Taylor bar at t = {float(sim.carry.state.t):.1f} µs, "
                                   f"spacing {10 * float(sim.geom.spacing[0]):.3g} mm")
    return m


def headline(summ: dict) -> str:
    """What ``jaxsph run taylor`` prints at the end: length and footprint
    against the DYNA3D reference."""
    ref = summ.get("reference", REFERENCE)
    if "final_length_mm" not in summ:
        return ""
    return (f"final length {summ['final_length_mm']:.2f} mm (reference {ref['final_length_mm']:.2f}), footprint "
            f"radius {summ['footprint_radius_mm']:.2f} mm (reference {ref['footprint_radius_mm']:.2f}), max plastic "
            f"strain {summ['max_plastic_strain']:.2f} (reference {ref['max_plastic_strain']:.2f})")
