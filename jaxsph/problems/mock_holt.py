"""Mock–Holt fragmenting cylinder, experiment 1 (thesis §6.2, theory §8).

``--dim 2``: the plane-strain cross-section through the middle of the
cylinder — an ARMCO-iron ring (ID 7.62 cm, OD 11.43 cm) around a
Composition B disk (diameter 7.62 cm), lit along the axis at t = 0 (a line
detonation: the centre of the disk).  The products are updated-Lagrangian
SPH (:mod:`jaxsph.solvers.ulsph`, JWL + programmed burn), the case TL-SPH
with the bond-damage fracture model, coupled through the mirror-pressure
interface of :mod:`jaxsph.solvers.coupling`.  Both are meshed by the
thesis' radial packing (:func:`jaxsph.sph.packing.radial`; ``mock.packing``
also offers square and hexagonal), with exact total volume and mass.

``--dim 3``: the full cylinder — charge ``0 ≤ z ≤ 35.7 cm`` lit on the
axis at ``z = 0``, case ``9.0 ≤ z ≤ 29.3 cm`` — as rows of the 2-D packings
(:func:`jaxsph.sph.packing.rows`).  The products' and the interface's
neighbour lists take a search radius per particle (``products.search =
auto``: ``levels`` in 3-D, :mod:`jaxsph.sph.multilevel`): with the one
radius of the 2-D runs (the largest h), the charge's free ends, expanded to
``h = 4 h0``, gave every particle the partners of ``4×`` its own radius and
the 3-D run ran out of memory.  The 2-D runs keep the global list
(``products.search = global``; the two give the same rates to round-off,
``tests/test_multilevel.py``).

``mock.sector = quarter`` (2-D and 3-D): only ``x > 0, y > 0``, between the
mirror planes ``x = 0`` and ``y = 0`` — a quarter of the particles.  The
case and the products get mirror ghosts (the products' of every particle,
the case's bonds across the planes); for the interface every case particle
also has its 3 mirror images in the cross list, and the force on an image
is reflected back onto its source (:class:`~jaxsph.solvers.coupling.Interface`).
The packing must be symmetric under both mirrors with no particle on a
plane: ``radial`` becomes ``radial4`` (rings of ``4n`` particles at half-pitch
angles, no centre particle), ``square`` as it is, ``hexagonal`` refused.  The
measures are those of the full problem: masses × 4; the through-wall crack
and the fragments on the unfolded ring (:func:`unfold`); momentum only along
z in 3-D (the planes push along x and y).  Without damage the quarter is the
full run of the same packing to round-off (``tests/test_mock_holt.py``);
with damage it imposes the mirror symmetry on the cracks (a flaw field
folded into the quadrant), so its fragments are those of a mirror-symmetric
ring.  Measured numbers: docs/problems.md, *Mock–Holt*.

**Fracture model** (the iron's ``[fracture.cochran-banner]``, its default
law, in ``materials/data/armco_iron.toml``, which cites this docstring;
``damage.region = all`` and ``contact.rest_length`` are this problem's
keys): the rate-form Cochran–Banner bond damage with
the ring problem's settings ``damage.softening = reference``,
``contact.rest_length = at-damage``, ``damage.d_crit = 0.0007 cm`` and its
seeded flaw field (20 % per 0.5 mm of arc; docs/models.md, *Bond damage*), and the
spall strength of iron.  The growth gate is the old Panov default
(``damage.growth = flag``), not the ring's ``traction``: here the reflected
shock spalls the wall at mid-thickness before it stretches, and with the
traction gate the spalled bonds stay partly damaged; their weakly held
particles were then crushed and stretched (J 0.73–1.30, p −22 to +111 GPa)
and the energy balance drifted by +25 % (4 mm, 80 µs; +18 % at 2 mm,
40 µs), against +5 % (4 mm) and +11 % (2 mm) with the flag.
**Hourglass control** ``sph.hourglass = 1`` (Ganzenmüller; off in the
other problems but the Taylor bar): the products' pressure acts on each
inner-surface particle on its own, and without it that load drives
TL-SPH's zero-energy mode there: at 0.4 mm, by 6.5 µs, surface particles
had moved up to 1.1 bond lengths off the linear field of their bonds, one
of them onto a neighbour two places along the surface (bond stretch 0.15),
invisible to ``F`` until its bonds broke; then ``J`` fell to 0.34 and the
run stopped at 7.4 µs.  With ``α = 1`` the surface particles' misfit stays
below 0.05 and the run passes 8 µs; at 1–4 mm, to 60 µs, the debris (pieces
of fewer than 10 particles) falls from 44–89 % of the iron to 12–18 %
(docs/problems.md, *Mock–Holt*).
The material database has no ARMCO spall strength; the default Σ = 1.5 GPa
is of the order of the plate-impact spall strengths reported for ARMCO
iron (Kanel, Razorenov & Utkin, in *High-Pressure Shock Compression of
Solids II*, Springer 1996; values of 1.3–2 GPa over 10⁴–10⁶ /s) —
quoted from memory, not checked against the table in this session.

**Reference**: Gurney's cylinder formula ``v = √(2E) (M/C + ½)^{-½}``
with ``√(2E)`` = 2.68–2.77 mm/µs for Comp B (Kennedy 1970, Sandia
SC-RR-70-790) and the model's own ``M/C`` (449.8 g/cm of iron over
78.3 g/cm of Comp B at ρ0 = 1.717; 5.74): 1.07–1.11 km/s.

**Summary** (``summary.json``): ``wall_velocity_m_s`` (the largest
mass-averaged radial velocity of the iron: the end of acceleration),
``fracture_time_us`` (first record at which the intact bonds no longer
hold a closed loop around the axis: a through-wall crack, radial or
oblique; :func:`ring_closed`),
``n_fragments``, ``fragment_masses_g`` (**g per cm of cylinder length**,
2-D), ``total_mass_g`` (iron, g/cm), ``products_leaked_fraction`` (the
largest mass fraction of products, up to the first through-wall crack,
found beyond the iron's local inner surface plus one spacing: through an
intact wall), ``products_vented_fraction`` (at the end: beyond the iron's
local mean radius, or where no iron is left, i.e. through cracks).
``fragments.csv``: every fragment's mass (g/cm), particle count and
velocity.  Plots: ``rings.png`` (the ring and products at four times),
``mott.png`` (the Mott plot), ``history.png`` (wall velocity against
Gurney, energy balance).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import jax.numpy as jnp
import numpy as np

from ..builder import Body, assemble
from ..config import ConfigError, Key
from ..damage.base import bond_values
from ..damage.fragments import find_fragments
from ..materials.explosive import Detonation
from ..files import atomic_write, save_figure
from ..materials.library import LIBRARY
from ..output.summary import provenance
from ..solvers import coupling, ulsph
from ..solvers.coupling import run_coupled
from ..sph.ghosts import SymmetryPlane
from ..sph.packing import PACKINGS, quadrant, rows
from ..time.driver import SimulationError
from .common import (CONTACT_SCHEMA, DAMAGE_SCHEMA, RUN_SCHEMA, SPH_SCHEMA, builder_kwargs, material_schema,
                     materials_from)
from .ring import _with_flaws
from .ul_common import pyplot

DESCRIPTION = "Mock–Holt: Comp B in an ARMCO-iron cylinder (2-D cross-section): UL products + fracturing TL case"
KIND = "ul"  # its own simulate() runs it and writes its run directory

CASE = "armco_iron"
HE = "comp_b"
GURNEY_SQRT2E = (0.268, 0.277)  # cm/µs, Kennedy 1970

SCHEMA = {
    **RUN_SCHEMA,
    **SPH_SCHEMA,
    **CONTACT_SCHEMA,
    **DAMAGE_SCHEMA,
    "mock.inner_radius": Key(38.1, "mm", "length", "inner radius of the iron (= radius of the charge)", positive=True),
    "mock.outer_radius": Key(57.15, "mm", "length", "outer radius of the iron", positive=True),
    "mock.charge_length": Key(357.0, "mm", "length", "3-D: length of the charge (lit on the axis at z = 0)",
                              positive=True),
    "mock.case_start": Key(90.0, "mm", "length", "3-D: z of the case's end near the detonator", nonnegative=True),
    "mock.case_length": Key(203.0, "mm", "length", "3-D: length of the case", positive=True),
    "mock.packing": Key("radial", doc="particle packing of charge and case (exact total volume and mass; "
                        "radial4 = radial with 4n particles per ring, mirror-symmetric, the quarter sector's radial)",
                        choices=("radial", "radial4", "square", "hexagonal"), kind=str),
    "mock.sector": Key("full", doc="full = the whole circle; quarter = x > 0, y > 0 between the symmetry planes "
                       "x = 0 and y = 0 (a quarter of the particles; the answer of a full run whose solution is "
                       "mirror-symmetric; radial packing becomes radial4, hexagonal is refused)",
                       choices=("full", "quarter"), kind=str),
    "mock.flaw_scatter": Key(0.2, "", "dimensionless", "relative scatter of the spall-strength multiplier of the "
                             "flaws (one value per angular bin of mock.flaw_size at the mean radius)", nonnegative=True),
    "mock.flaw_size": Key(0.5, "mm", "length", "angular size of a flaw bin at the mean radius", positive=True),
    "mock.seed": Key(1, doc="seed of the flaw field", kind=int),
    "products.alpha": Key(1.0, "", "dimensionless", "Monaghan viscosity α of the products (and the interface)",
                          nonnegative=True),
    "products.beta": Key(2.0, "", "dimensionless", "Monaghan viscosity β", nonnegative=True),
    "products.variable_h": Key(True, doc="products' h ∝ (m/ρ)^(1/d)", kind=bool),
    "products.search": Key("auto", doc="neighbour search of the products and the interface: global = one radius, "
                           "the largest h (the 2-D runs' lists); levels = a radius per particle "
                           "(jaxsph.sph.multilevel); auto = global in 2-D, levels in 3-D",
                           choices=("auto", "global", "levels"), kind=str),
    "interface.stiffness": Key(1.0, "", "dimensionless", "penalty backstop modulus in units of ρ0 D² of Comp B",
                               positive=True),
    "interface.gamma": Key(1.0, "", "dimensionless", "penalty rest distance r_c = γ (ℓ_case + ℓ_products)/2",
                           positive=True),
    "interface.enabled": Key(True, doc="couple products and case (off: they do not see each other; a test device)",
                             kind=bool),
    **material_schema((CASE, HE)),
}
SCHEMA["run.dim"] = Key(2, doc="2 = plane-strain cross-section; 3 = the full cylinder lit at the detonator end "
                        "(per-particle neighbour radii; docs/problems.md, Mock–Holt, for what is measured)", choices=(2, 3),
                        kind=int)
SCHEMA["run.t_end"] = Key(60.0, "us", "time", "end time of the run", positive=True)
SCHEMA["run.output_dt"] = Key(0.25, "us", "time", "interval between records (and crack checks)", positive=True)
SCHEMA["run.snapshots"] = Key(4, doc="number of pictures of the ring in rings.png", kind=int, positive=True)
SCHEMA["sph.spacing"] = Key(2.0, "mm", "length", "particle spacing (ring pitch of the radial packing; the thesis' best mesh: 1.9 mm)", positive=True)
SCHEMA["damage.region"] = Key("all", doc="bodies whose bonds may be damaged", kind=str)
SCHEMA["contact.rest_length"] = Key("at-damage", doc="as the ring problem", choices=("spacing", "at-damage"), kind=str)
SCHEMA["sph.hourglass"] = Key(1.0, "", "dimensionless", "Ganzenmüller hourglass control alpha (0 = off; without it "
                              "the products' load drives a zero-energy mode of the inner surface: 0.4 mm stops at 7.4 µs, "
                              "and 44-89 % of the wall ends as debris at 2-4 mm)", nonnegative=True)


def fracture_material(flat) -> str:
    """The library entry whose ``[fracture.<law>]`` tables give the damage defaults: the case's iron."""
    return CASE


def masses_per_length(res):
    """``(M, C)`` g/cm of iron and Comp B from the geometry and densities."""
    ri, ro = res["mock.inner_radius"], res["mock.outer_radius"]
    rho_fe = float(LIBRARY[CASE]["rho0"]) if "rho0" in LIBRARY[CASE] else 7.89
    rho_he = float(LIBRARY[HE]["rho0"]) if "rho0" in LIBRARY[HE] else 1.717
    rho_fe = res.get(f"materials.{CASE}.rho0", rho_fe)
    rho_he = res.get(f"materials.{HE}.rho0", rho_he)
    return rho_fe * math.pi * (ro**2 - ri**2), rho_he * math.pi * ri**2


def gurney(M_over_C):
    """Cylinder Gurney velocity band (cm/µs)."""
    return tuple(s / math.sqrt(M_over_C + 0.5) for s in GURNEY_SQRT2E)


def packed(res):
    """``((X, V) of the case, (X, V) of the charge)`` of the resolved config:
    2-D the cross-section; 3-D the full cylinder, charge ``0 ≤ z ≤ L``, case
    from ``z0`` to ``z0 + Lc`` (also the size rule of ``--dry-run``).
    Raises :class:`ConfigError` for a geometry that cannot be packed."""
    ri, ro, dx = res["mock.inner_radius"], res["mock.outer_radius"], res["sph.spacing"]
    if ro <= ri:
        raise ConfigError("mock.outer_radius must exceed mock.inner_radius")
    if ro - ri < 2 * dx or ri < 3 * dx:
        raise ConfigError(f"sph.spacing = {10 * dx:g} mm is too coarse for the charge and wall")
    name = res["mock.packing"]
    quarter = res.get("mock.sector", "full") == "quarter"
    if quarter:
        if name == "hexagonal":
            raise ConfigError("mock.sector = quarter needs a packing symmetric under x -> -x and y -> -y with no "
                              "particle on the planes: radial (as radial4) or square, not hexagonal")
        name = "radial4" if name == "radial" else name
    pack = PACKINGS[name]
    if res["run.dim"] == 2:
        case, charge = pack(ri, ro, dx), pack(0.0, ri, dx)
    else:
        L, z0, Lc = res["mock.charge_length"], res["mock.case_start"], res["mock.case_length"]
        if z0 + Lc > L:
            raise ConfigError("mock.case_start + mock.case_length exceeds mock.charge_length")
        case, charge = rows(pack, ri, ro, z0, z0 + Lc, dx), rows(pack, 0.0, ri, 0.0, L, dx)
    if quarter:
        case, charge = quadrant(*case), quadrant(*charge)
    return case, charge


def sector_planes(res):
    """The symmetry planes of ``mock.sector`` (none for the full circle)."""
    if res.get("mock.sector", "full") == "quarter":
        return (SymmetryPlane(0, 0.0), SymmetryPlane(1, 0.0))
    return ()


def build(res):
    dim = res["run.dim"]
    ri, ro, dx = res["mock.inner_radius"], res["mock.outer_radius"], res["sph.spacing"]
    kw = builder_kwargs(res)
    dtype = kw["dtype"]
    mats_tl = materials_from(res, [CASE], dtype)
    mats_ul = materials_from(res, [HE], dtype)
    (Xc, Vc), (Xe, Ve) = packed(res)
    det_point = (0.0,) * dim
    ell_c, ell_e = Vc ** (1.0 / dim), Ve ** (1.0 / dim)
    planes = sector_planes(res)
    body = Body("case", Xc, ell_c, 0, np.zeros(dim))
    tl = assemble([body], mats_tl, symmetry_planes=planes, **kw)
    if res["mock.flaw_scatter"] > 0 and "damage.model" in res and res["damage.model"] != "none":
        tl = _with_flaws(tl, Xc, 0.5 * (ri + ro), res["mock.flaw_size"], res["mock.flaw_scatter"], res["mock.seed"],
                         fold=bool(planes))
    D = float(mats_ul[0].eos.D_cj)
    det = Detonation.make(dim, points=[det_point], dtype=dtype)
    dt_ul = res["run.cfl"] * float(ell_e.min()) / D
    dt = min(dt_ul, float(tl.params.dt))
    if res["run.dt"]:
        dt = res["run.dt"]
    dt = res["run.output_dt"] / math.ceil(res["run.output_dt"] / dt - 1e-9)
    search = res["products.search"]
    if search == "auto":
        search = "global" if dim == 2 else "levels"
    ul = ulsph.build(Xe, ell_e, mats_ul, np.zeros(len(Xe), int), h_factor=res["sph.h_factor"],
                     kernel=res["sph.kernel"], variable_h=res["products.variable_h"], alpha=res["products.alpha"],
                     beta=res["products.beta"], detonation=det, dt=dt, dtype=dtype,
                     search=search, symmetry_planes=planes)
    k = res["interface.stiffness"] * float(mats_ul[0].rho0) * D**2
    sim = coupling.couple(ul, tl, stiffness=k, gamma=res["interface.gamma"], enabled=res["interface.enabled"], dt=dt,
                          symmetry_planes=planes)
    M, C = masses_per_length(res)  # per unit length: Gurney's M/C at the middle of the case in 3-D too
    sim.meta.update(dict(inner_radius=ri, outer_radius=ro, spacing=dx, M_per_cm=M, C_per_cm=C,
                         mass_case=float(np.sum(np.asarray(tl.geom.mass))),
                         mass_products=float(np.sum(np.asarray(ul.geom.mass))),
                         volume_case=float(Vc.sum()), volume_products=float(Ve.sum()),
                         n_case=len(Xc), n_products=len(Xe), dt_us=dt, dim=dim,
                         sector=res.get("mock.sector", "full"), sector_copies=4 if planes else 1,
                         damage=("damage.model" in res and res["damage.model"] != "none")))
    return sim


# ---- measurements -----------------------------------------------------------------

def _intact_pairs(nbr, mask, D, n):
    """``(i, j)`` of every intact bond copy between real particles
    (ghost partners, ``nbr >= n``, left out; the problem has none)."""
    intact = np.asarray(mask) & (np.asarray(D) < 1.0) & (np.asarray(nbr) < n)
    i, k = np.nonzero(intact)
    return i, np.asarray(nbr)[i, k]


@dataclasses.dataclass(frozen=True)
class Ring:
    """The case's bond graph as the full ring the run stands for (the
    through-wall crack, the fragments): the geometry's own for the full
    circle, or a quarter sector unfolded into its 4 mirror copies
    (:func:`unfold`).  ``X [copies n, d]`` reference positions, ``nbr``,
    ``mask`` their bonds, ``R [copies n, d]`` each copy's reflection;
    ``ghost_src`` the remaining mirror ghosts (none once unfolded)."""

    X: np.ndarray
    nbr: np.ndarray
    mask: np.ndarray
    R: np.ndarray
    ghost_src: np.ndarray
    copies: int
    n: int

    @classmethod
    def of(cls, sim) -> "Ring":
        g, n = sim.tl.geom, sim.tl.static.n
        if sim.meta.get("sector", "full") == "quarter":
            return unfold(g, n)
        X = np.asarray(g.X)[:n]
        return cls(X, np.asarray(g.nbr), np.asarray(g.mask), np.ones_like(X), np.asarray(g.ghost_src), 1, n)

    def bonds(self, D):
        """A bond array ``[n, K]`` of the run, on the ring's bonds."""
        return np.tile(bond_values(np.asarray(D), self.mask[: self.n], "D"), (self.copies, 1))

    def closed(self, D) -> bool:
        return ring_closed(self.X, self.nbr, self.mask, self.bonds(D))

    def fragments(self, D, mass, v):
        """:func:`~jaxsph.damage.fragments.find_fragments` of the ring; the
        labels of the run's own particles are ``labels[:n]``."""
        return find_fragments(self.nbr, self.mask, self.bonds(D), self.ghost_src,
                              np.tile(np.asarray(mass)[: self.n], self.copies),
                              np.tile(np.asarray(v), (self.copies, 1)) * self.R, n_real=self.copies * self.n)


def unfold(g, n) -> Ring:
    """The quarter sector's case as the full ring it stands for: four mirror
    copies ``c`` (``c & 1``: x reflected, ``c & 2``: y reflected) of the ``n``
    real particles, particle ``i`` of copy ``c`` at index ``c n + i``.  A
    bond to a mirror ghost (source ``s``, reflection ``σ``) joins copy ``c``
    to ``s`` in the copy reflected by ``σ``.  ``g`` the TL geometry
    (reference ``X``, ``nbr``, ``mask``, ``ghost_src``, ``ghost_sign``)."""
    X = np.asarray(g.X)[:n]
    nbr, mask = np.asarray(g.nbr), np.asarray(g.mask)
    src, sg = np.asarray(g.ghost_src), np.asarray(g.ghost_sign)
    ghost = nbr >= n
    gi = np.where(ghost, nbr - n, 0)
    part = np.where(ghost, src[gi] if len(src) else 0, nbr)
    flip = np.where(ghost, (sg[gi, 0] < 0).astype(int) + 2 * (sg[gi, 1] < 0).astype(int) if len(src) else 0, 0)
    R = np.ones((4, X.shape[1]))
    R[1::2, 0] = -1.0  # c & 1
    R[2:, 1] = -1.0  # c & 2
    return Ring(X=np.concatenate([X * r for r in R]), nbr=np.concatenate([(c ^ flip) * n + part for c in range(4)]),
                mask=np.tile(mask, (4, 1)), R=np.repeat(R, n, axis=0), ghost_src=np.zeros(0, int), copies=4, n=n)


def ring_closed(X, nbr, mask, D) -> bool:
    """Whether the intact bonds of the reference ring ``X [N, 2]`` still
    hold a closed loop around the axis (no through-wall crack).

    A loop that winds once around the axis is a path in the *double cover*
    of the bond graph: two copies of every particle, a bond joining the same
    copies unless its short arc crosses θ = ±π, where it joins the other
    copies.  A loop of odd winding exists exactly when some particle's two
    copies fall in one connected component.  Unlike a radial line with no
    intact bond across it (:func:`crack_coverage`), this also sees an
    oblique or stepped crack."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = X.shape[0]
    i, j = _intact_pairs(nbr, mask, D, n)
    th = np.arctan2(X[:, 1], X[:, 0])
    cross = np.abs(th[i] - th[j]) > np.pi
    a = np.concatenate([i, i + n])
    b = np.concatenate([np.where(cross, j + n, j), np.where(cross, j, j + n)])
    g = coo_matrix((np.ones(a.size, np.int8), (a, b)), shape=(2 * n, 2 * n))
    _, lab = connected_components(g, directed=False)
    return bool(np.any(lab[:n] == lab[n:]))


def crack_coverage(X, nbr, mask, D, n_bins):
    """Number of intact bonds crossing each of ``n_bins`` radial lines (bin
    centres) through the reference ring ``X [N, 2]`` (bonds to ghosts are
    ignored; the problem has none).  A zero is a radial through-wall crack
    (the summary's measure before :func:`ring_closed`, which also sees oblique
    cracks; kept for comparison)."""
    n = X.shape[0]
    i, j = _intact_pairs(nbr, mask, D, n)
    sel = i < j
    i, j = i[sel], j[sel]
    th = np.mod(np.arctan2(X[:, 1], X[:, 0]), 2 * np.pi)
    a, b = th[i], th[j]
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    wrap = hi - lo > np.pi  # the short arc crosses θ = 0
    lo2 = np.where(wrap, hi, lo)
    hi2 = np.where(wrap, lo + 2 * np.pi, hi)
    w = 2 * np.pi / n_bins
    # bins c (centre (c + ½) w) with lo < centre < hi
    c0 = np.floor(lo2 / w - 0.5).astype(int) + 1
    c1 = np.ceil(hi2 / w - 0.5).astype(int)  # exclusive
    cov = np.zeros(2 * n_bins + 2)
    np.add.at(cov, np.clip(c0, 0, 2 * n_bins + 1), 1)
    np.add.at(cov, np.clip(c1, 0, 2 * n_bins + 1), -1)
    cov = np.cumsum(cov)[: 2 * n_bins]
    return cov[:n_bins] + cov[n_bins:]


def product_positions(ul_x, x_case, n_bins=None, ell=0.1):
    """``(leaked, outside)`` boolean masks of product particles: beyond the
    iron's local inner surface plus ``ell`` where iron is present in their
    angular bin (through the wall), and beyond the iron's local mean radius or
    in a bin without iron (vented)."""
    def polar(x):
        return np.hypot(x[:, 0], x[:, 1]), np.minimum((np.mod(np.arctan2(x[:, 1], x[:, 0]), 2 * np.pi)
                                                       / (2 * np.pi) * n_bins).astype(int), n_bins - 1)
    if x_case.shape[1] == 3:  # 3-D: only the products within the case's current z range
        z0, z1 = float(x_case[:, 2].min()), float(x_case[:, 2].max())
        inside = (ul_x[:, 2] > z0) & (ul_x[:, 2] < z1)
        lk, out = product_positions(ul_x[inside][:, :2], x_case[:, :2], n_bins, ell)
        leaked, outside = np.zeros(len(ul_x), bool), np.zeros(len(ul_x), bool)
        leaked[inside], outside[inside] = lk, out
        return leaked, outside
    if n_bins is None:  # bins of about 3 spacings at the inner radius (each holds iron while intact)
        n_bins = max(8, int(2 * np.pi * float(np.min(np.hypot(x_case[:, 0], x_case[:, 1]))) / (3 * ell)))
    rc, bc = polar(x_case)
    ru, bu = polar(ul_x)
    r_in = np.full(n_bins, np.inf)
    np.minimum.at(r_in, bc, rc)
    cnt = np.bincount(bc, minlength=n_bins)
    r_mean = np.bincount(bc, weights=rc, minlength=n_bins) / np.maximum(cnt, 1)
    has = cnt > 0
    leaked = has[bu] & (ru > r_in[bu] + ell)
    outside = ~has[bu] | (ru > r_mean[bu])
    return leaked, outside


class Monitor:
    """Per-record host diagnostics (the driver's callback): through-wall
    crack, leaked products, snapshots for the pictures."""

    def __init__(self, sim, snap_times):
        self.X = np.asarray(sim.tl.geom.X)
        self.ring = Ring.of(sim)
        self.m_ul = np.asarray(sim.ul.geom.mass)
        self.ell = float(sim.meta["spacing"])
        self.fracture_time = None
        self.leaked_max = 0.0
        self.snap_times = list(snap_times)
        self.snaps = []
        self.t = []

    def __call__(self, sim, carry):
        t = float(carry.ul.state.t)
        D = np.asarray(carry.tl.state.D)
        self.t.append(t)
        x_case = self.X + np.asarray(carry.tl.state.u)
        x_ul = np.asarray(carry.ul.state.x)
        if self.fracture_time is None:
            leaked, _ = product_positions(x_ul, x_case, ell=self.ell)
            self.leaked_max = max(self.leaked_max, float(self.m_ul[leaked].sum() / self.m_ul.sum()))
            if not self.ring.closed(D):
                self.fracture_time = t
        while self.snap_times and t >= self.snap_times[0] - 1e-9:
            self.snap_times.pop(0)
            self.snaps.append(dict(t=t, x_case=x_case, x_ul=x_ul, D=D.copy(), p_ul=np.asarray(carry.ul.state.p)))


def simulate(sim, res, out=None, cfg_toml=None, argv=None, raise_on_error=True):
    """Run, measure and (with ``out``) write the run directory; a failed
    check raises :class:`~jaxsph.time.driver.SimulationError` after the
    outputs are written (``raise_on_error=False``: ``summary["error"]``)."""
    t_end = res["run.t_end"]
    ns = max(1, res["run.snapshots"])
    snap_times = [t_end * (k + 1) / ns for k in range(ns)]
    mon = Monitor(sim, snap_times)
    r = run_coupled(sim, t_end, res["run.output_dt"], chunk_steps=1, callback=mon, raise_on_error=False)
    summ = measure(r, mon)
    if out is not None:
        write_run(out, cfg_toml, r, summ, mon, argv)
    if r.error and raise_on_error:
        raise SimulationError(r.error)
    return r, summ


def fragments(sim):
    """Fragments of the case, as pieces of the full ring (:class:`Ring`)."""
    st = sim.tl.carry.state
    return Ring.of(sim).fragments(st.D, sim.tl.geom.mass, st.v)


def measure(r, mon):
    sim, meta = r.sim, r.sim.meta
    fr = fragments(sim)
    M, C = meta["M_per_cm"], meta["C_per_cm"]
    g_lo, g_hi = gurney(M / C)
    k = int(np.argmax(r.vr_tl))
    x_case = np.asarray(sim.tl.geom.X) + np.asarray(sim.tl.carry.state.u)
    _, outside = product_positions(np.asarray(sim.ul.carry.state.x), x_case, ell=meta["spacing"])
    m_ul = np.asarray(sim.ul.geom.mass)
    E = r.energy_error
    mom = r.momentum
    copies = meta.get("sector_copies", 1)
    if copies > 1:  # the planes push on the sector along x and y: only the other axes' momentum is conserved
        mom = mom[:, 2:]
    p_scale = float(np.sum(np.asarray(sim.tl.geom.mass)) * max(float(np.max(np.abs(r.vr_tl))), 1e-30))
    n_steps = r.steps
    n_part = meta["n_case"] + meta["n_products"]
    return {
        "problem": "mock-holt", "dim": meta["dim"], "spacing_mm": 10 * meta["spacing"],
        "sector": meta.get("sector", "full"),
        "n_case": meta["n_case"], "n_products": meta["n_products"], "dt_us": meta["dt_us"], "steps": n_steps,
        "t_end_us": float(r.time[-1]) if len(r.time) else 0.0, "error": r.error,
        "wall_s": r.wall_s, "jit_s": r.jit_s, "particle_steps_per_s": n_part * n_steps / max(r.wall_s, 1e-9),
        "wall_velocity_m_s": float(r.vr_tl[k]) * 1e4, "wall_velocity_time_us": float(r.time[k]),
        "wall_velocity_end_m_s": float(r.vr_tl[-1]) * 1e4,
        "gurney_m_s": [g_lo * 1e4, g_hi * 1e4], "M_over_C": M / C,
        "fracture_time_us": mon.fracture_time,
        "n_fragments": int(fr.n), "n_fragments_10plus": int(np.sum(fr.count >= 10)),
        "fragment_masses_g": [float(m) for m in fr.mass[:200]],
        "fragment_mass_unit": "g per cm of cylinder length (2-D plane strain)" if meta["dim"] == 2 else "g",
        # masses of the whole problem (a quarter sector's times 4)
        "total_mass_g": copies * float(np.sum(np.asarray(sim.tl.geom.mass))),
        "products_mass_g": copies * float(m_ul.sum()),
        "mass_unit": "g/cm" if meta["dim"] == 2 else "g",
        "products_leaked_fraction": mon.leaked_max,
        "products_vented_fraction": float(m_ul[outside].sum() / m_ul.sum()),
        "energy_error_max": float(np.max(np.abs(E))) if len(E) else 0.0,
        "energy_error_end": float(E[-1]) if len(E) else 0.0,
        # a quarter sector in 2-D has no conserved component: None
        "momentum_max_rel": (float(np.max(np.abs(mom))) / p_scale if len(mom) else 0.0) if mom.shape[1] else None,
        # centre-of-mass speed of the iron: a measure of the asymmetry of the expansion (total momentum is
        # zero); a sector is symmetric by construction: None
        "case_com_velocity_m_s": (float(np.max(np.linalg.norm(r.momentum_tl, axis=1))) / float(
            np.sum(np.asarray(sim.tl.geom.mass))) * 1e4 if len(mom) else 0.0) if copies == 1 else None,
        "damage": meta["damage"],
    }


def write_run(out, cfg_toml, r, summ, mon, argv=None):
    os.makedirs(out, exist_ok=True)
    if cfg_toml is not None:
        with atomic_write(os.path.join(out, "config.toml")) as f:
            f.write(cfg_toml)
    s = dict(summ)
    s["provenance"] = provenance(argv)
    with atomic_write(os.path.join(out, "summary.json")) as f:
        json.dump(s, f, indent=1, default=float)
    with atomic_write(os.path.join(out, "history.csv")) as f:
        f.write("time_us,wall_velocity_m_s,energy_error,ke_products,ie_products,ke_case,ie_case,contact_case,"
                "pe_interface\n")
        for k in range(len(r.time)):
            f.write(f"{r.time[k]:.6g},{1e4 * r.vr_tl[k]:.6g},{r.energy_error[k]:.6g},"
                    + ",".join(f"{v:.8g}" for v in (r.energy_ul[k, 0], r.energy_ul[k, 1], r.energy_tl[k, 0],
                                                     r.energy_tl[k, 1], r.energy_tl[k, 2], r.pe_interface[k])) + "\n")
    fr = fragments(r.sim)
    with atomic_write(os.path.join(out, "fragments.csv")) as f:
        f.write("mass_g_per_cm,particles,vx_m_s,vy_m_s\n")
        for k in range(fr.n):
            f.write(f"{fr.mass[k]:.8g},{fr.count[k]},{1e4 * fr.velocity[k, 0]:.6g},{1e4 * fr.velocity[k, 1]:.6g}\n")
    plt = pyplot()
    plot_rings(plt, out, r, mon)
    plot_mott(plt, out, summ, fr.mass)
    plot_history(plt, out, r, summ)


def plot_rings(plt, out, r, mon):
    sim = r.sim
    g = sim.tl.geom
    snaps = mon.snaps
    n = len(snaps)
    if n == 0:
        return
    fig, axs = plt.subplots(1, n, figsize=(4.2 * n, 4.4))
    axs = np.atleast_1d(axs)
    lim = max(float(np.max(np.abs(s["x_case"][:, :2]))) for s in snaps) * 1.05
    X = np.asarray(g.X)
    for ax, s in zip(axs, snaps):
        fr = mon.ring.fragments(s["D"], g.mass, np.zeros_like(s["x_case"]))  # pieces of the full ring
        rng = np.random.default_rng(0)
        col = rng.random(fr.n)[fr.labels[: mon.ring.n]]
        xu, xc = s["x_ul"], s["x_case"]
        if xc.shape[1] == 3:  # 3-D: the slab of the case's middle row (reference z), products near it
            zm = 0.5 * (X[:, 2].min() + X[:, 2].max())
            sel = np.abs(X[:, 2] - zm) < 0.75 * sim.meta["spacing"]
            zc = float(np.mean(xc[sel, 2]))
            xc, col = xc[sel], col[sel]
            xu = xu[np.abs(xu[:, 2] - zc) < 0.75 * sim.meta["spacing"]]
        ax.scatter(xu[:, 0], xu[:, 1], s=1, c="0.75", lw=0, rasterized=True)
        ax.scatter(xc[:, 0], xc[:, 1], s=1.5, c=col, cmap="tab20", lw=0, rasterized=True)
        ax.set_aspect("equal")
        lo = 0.0 if sim.meta.get("sector", "full") == "quarter" else -lim
        ax.set_xlim(lo, lim)
        ax.set_ylim(lo, lim)
        ax.set_title(f"t = {s['t']:.1f} µs, {int(np.sum(fr.count >= 10))} pieces ≥ 10 particles", fontsize=9)
        ax.set_xlabel("x (cm)")
    axs[0].set_ylabel("y (cm)")
    quarter = " (quarter sector; pieces of the full ring)" if sim.meta.get("sector", "full") == "quarter" else ""
    fig.suptitle(f"Mock–Holt {sim.meta['dim']}-D{quarter}: iron coloured by fragment, products grey")
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "rings.png"), dpi=110)
    plt.close(fig)


def plot_mott(plt, out, summ, masses):
    m = np.sort(np.asarray(masses))[::-1]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    if len(m):
        ax.semilogy(np.sqrt(m), np.arange(1, len(m) + 1), "o-", ms=3)
    ax.set_xlabel("√m  (m in g per cm of length)")
    ax.set_ylabel("N(≥ m)")
    ax.set_title(f"Mott plot: {summ['n_fragments']} fragments, {summ['n_fragments_10plus']} of ≥ 10 particles")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "mott.png"), dpi=110)
    plt.close(fig)


def plot_history(plt, out, r, summ):
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    a.plot(r.time, 1e4 * r.vr_tl, label="iron, mass-averaged radial")
    lo, hi = summ["gurney_m_s"]
    a.axhspan(lo, hi, color="C1", alpha=0.3, label="Gurney (Kennedy 1970)")
    if summ["fracture_time_us"] is not None:
        a.axvline(summ["fracture_time_us"], color="k", ls=":", label="first through-wall crack")
    a.set_xlabel("t (µs)")
    a.set_ylabel("velocity (m/s)")
    a.legend(fontsize=8)
    b.plot(r.time, 100 * r.energy_error)
    b.set_xlabel("t (µs)")
    b.set_ylabel("energy error (% of chemical)")
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "history.png"), dpi=110)
    plt.close(fig)
