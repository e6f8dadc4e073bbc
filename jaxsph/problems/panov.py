"""Panov (2006) copper plate impact (thesis §8.1, theory §8).

OFHC copper flyer (5 mm, 304 m/s) onto an OFHC copper target (10 mm) backed
by a PMMA window (12 mm) holding a Manganin gauge at the target's rear face.
Gaps are between body *surfaces* (half a spacing outside the outermost
particle centres): 0.2 mm flyer–target, 17.5 µm target–PMMA.  The target's
impact face is at ``x = 0``; the flyer moves in ``+x``.

2-D / 3-D: the same layers extruded by ``extrusion.n_transverse`` particles
in y (and z) between symmetry planes (mirror ghosts), **not** constrained to
1-D motion unless ``sph.lock_transverse``.

Gauges (longitudinal Cauchy stress ``-σ_xx`` incl. artificial viscosity,
compression positive, averaged over the particles of the layer): ``pmma_3``
(3rd particle layer into the PMMA — the measured one), ``pmma_1``,
``target_mid`` (mean of the target's two middle layers).  Extra gauges: a
``[gauges.NAME]`` table with ``body`` and ``layer`` (0-based from the body's
impact-side face), ``position`` (x in mm, nearest layer) or ``particles``
(indices within the body), and ``field``
(see ``jaxsph.output.gauges.GAUGE_FIELDS``).
"""

from __future__ import annotations

import numpy as np

from .. import units as U
from ..builder import Body, assemble, lattice_block
from ..config import ConfigError, Key
from ..output.gauges import gauge_units
from ..output.plots import _pyplot, _save, free_time, gauge_label
from ..sph.ghosts import SymmetryPlane
from .common import (CONTACT_SCHEMA, DAMAGE_SCHEMA, RUN_SCHEMA, SPH_SCHEMA, builder_kwargs, gauges_from,
                     material_schema, materials_from)

DESCRIPTION = "Panov (2006) Cu plate impact: 5 mm flyer at 304 m/s, 10 mm target, 12 mm PMMA window"
KIND = "tl"  # built by jaxsph.builder, run by jaxsph.time.driver

MATERIAL_NAMES = ("ofhc_copper", "pmma")

SCHEMA = {
    **RUN_SCHEMA,
    **SPH_SCHEMA,
    **CONTACT_SCHEMA,
    **DAMAGE_SCHEMA,
    "flyer.thickness": Key(5.0, "mm", "length", "flyer thickness", positive=True),
    "flyer.velocity": Key(304.0, "m/s", "velocity", "flyer impact velocity (+x)"),
    "flyer.material": Key("ofhc_copper", doc="flyer material", choices=MATERIAL_NAMES, kind=str),
    "target.thickness": Key(10.0, "mm", "length", "target thickness", positive=True),
    "target.material": Key("ofhc_copper", doc="target material", choices=MATERIAL_NAMES, kind=str),
    "window.thickness": Key(12.0, "mm", "length", "PMMA window thickness (0 = no window)", nonnegative=True),
    "window.material": Key("pmma", doc="window material", choices=MATERIAL_NAMES, kind=str),
    "gaps.flyer_target": Key(0.2, "mm", "length", "gap between flyer and target surfaces", nonnegative=True),
    "gaps.target_window": Key(0.0175, "mm", "length", "gap between target and window surfaces", nonnegative=True),
    "extrusion.n_transverse": Key(6, doc="particles across in y (and z) for 2-D/3-D", kind=int, positive=True),
    **material_schema(MATERIAL_NAMES),
}


def fracture_material(flat) -> str:
    """The library entry whose ``[fracture.<law>]`` tables give the damage
    defaults: the target's material (``flat``: the config as given)."""
    return flat.get("target.material", SCHEMA["target.material"].default)


def impact_time_us(res) -> float:
    """Run time at which the flyer's surface reaches the target's (µs)."""
    v = res["flyer.velocity"]
    return res["gaps.flyer_target"] / v if v > 0 else float("nan")


def build(res):
    """Build the :class:`~jaxsph.builder.Simulation` from resolved config."""
    dim = res["run.dim"]
    dx = res["sph.spacing"]
    ntr = res["extrusion.n_transverse"]
    width = ntr * dx
    names = list(MATERIAL_NAMES)
    mats = materials_from(res, names, builder_kwargs(res)["dtype"])
    tf, tt, tw = res["flyer.thickness"], res["target.thickness"], res["window.thickness"]
    g1, g2 = res["gaps.flyer_target"], res["gaps.target_window"]
    for key, val in (("flyer.thickness", tf), ("target.thickness", tt)):
        if val < dx * 0.999:
            raise ConfigError(f"{key} = {val * 10:.4g} mm is thinner than one particle spacing ({dx * 10:.4g} mm)")
    if 0 < tw < dx * 0.999:
        raise ConfigError(f"window.thickness = {tw * 10:.4g} mm is thinner than one particle spacing")

    def block(x0, x1):
        lo = [x0] + [0.0] * (dim - 1)
        hi = [x1] + [width] * (dim - 1)
        return lattice_block(lo, hi, dx, dim)

    vel = (res["flyer.velocity"],) + (0.0,) * (dim - 1)
    bodies = [
        Body("flyer", block(-g1 - tf, -g1), dx, names.index(res["flyer.material"]), vel),
        Body("target", block(0.0, tt), dx, names.index(res["target.material"]), (0.0,) * dim),
    ]
    if tw > 0:
        bodies.append(Body("window", block(tt + g2, tt + g2 + tw), dx, names.index(res["window.material"]), (0.0,) * dim))
    _check_overlap(bodies, dx)

    offsets = np.cumsum([0] + [len(b.X) for b in bodies])

    def layer(bi, k):
        X = bodies[bi].X
        xs = np.unique(np.round(X[:, 0] / dx, 6))
        if not (0 <= k < len(xs)):
            raise ConfigError(f"gauge layer {k} is outside body {bodies[bi].name!r} (0..{len(xs) - 1})")
        sel = np.nonzero(np.isclose(X[:, 0] / dx, xs[k]))[0]
        return sel + offsets[bi]

    def position(bi, pos, name):
        x = U.parse_quantity(pos, "length", key=f"gauges.{name}.position") if isinstance(pos, str) else pos * 0.1
        xs = np.unique(bodies[bi].X[:, 0])
        lo, hi = xs.min() - 0.5 * dx, xs.max() + 0.5 * dx  # the body's faces: a position outside is refused
        if not (np.isfinite(x) and lo - 1e-9 * dx <= x <= hi + 1e-9 * dx):
            raise ConfigError(f"gauges.{name}.position = {pos!r}: outside body {bodies[bi].name!r}, which spans "
                              f"{lo * 10:.4g} to {hi * 10:.4g} mm")
        return int(np.argmin(np.abs(xs - x)))

    # the default gauges, as layers (written into config.toml as such)
    defaults = []
    if tw > 0:
        n_win = len(bodies[2].X) // ntr ** (dim - 1)
        defaults.append(("pmma_3", {"body": "window", "layer": 2 if n_win > 2 else 0, "field": "stress_xx"}))
        defaults.append(("pmma_1", {"body": "window", "layer": 0, "field": "stress_xx"}))
    nl = int(round(tt / dx))
    defaults.append(("target_mid", {"body": "target", "layer": [nl // 2 - 1, nl // 2] if nl >= 2 else [0],
                                    "field": "stress_xx"}))
    gauges, gauge_specs = gauges_from(res, bodies, layer, defaults, position, default_body="target")

    planes = []
    for a in range(1, dim):
        planes += [SymmetryPlane(a, 0.0), SymmetryPlane(a, width)]
    names_b = [b.name for b in bodies]
    reg = res["damage.region"].replace(" ", "")
    chosen = names_b if reg == "all" else reg.split(",")
    for c in chosen:
        if c not in names_b:
            raise ConfigError(f"damage.region = {res['damage.region']!r}: {c!r} is not one of {', '.join(names_b)} or 'all'")
    region = np.concatenate([np.full(len(b.X), b.name in chosen) for b in bodies])
    sim = assemble(bodies, mats, symmetry_planes=planes, gauges=gauges, damage_region=region, **builder_kwargs(res))
    sim.meta["impact_time_us"] = impact_time_us(res)
    sim.spall_body = "target"
    sim.plot_gauges = plot_gauges
    sim.gauge_specs = gauge_specs
    return sim


def plot_gauges(out_dir, res):
    """``gauges.png`` for Panov: the measured gauge ``pmma_3`` on its own
    axis; ``target_mid`` beside it, with the time its particles broke free
    of the target marked (a free piece carries no load, so from then on the
    gauge reads 0 to round-off); other gauges in a third panel."""
    plt = _pyplot()
    sim = res.sim
    by_name = {gg.name: gg for gg in sim.gauges}
    panels = [[n] for n in ("pmma_3", "target_mid") if n in by_name]
    rest = [gg.name for gg in sim.gauges if gg.name not in ("pmma_3", "target_mid")]
    if rest:
        panels.append(rest)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), squeeze=False)
    titles = {"pmma_3": "pmma_3: 3rd PMMA layer (the measured gauge)", "target_mid": "target_mid: middle of the target"}
    for ax, names in zip(axes[0], panels):
        units = set()
        for name in names:
            gg = by_name[name]
            sc, unit = gauge_units(gg.field)
            units.add((gg.field, unit))
            ax.plot(res.time, res.gauges[name] * sc, lw=1.2, label=name)
            t_free, n_free = free_time(sim, gg.particles) if name == "target_mid" else (None, None)
            if t_free is not None:
                big = np.nonzero(np.abs(res.gauges[name] * sc) >= 1e-3)[0]  # 1 MPa
                t_zero = res.time[big[-1] + 1] if len(big) and big[-1] + 1 < len(res.time) else None
                ax.axvline(t_free, color="C3", ls="--", lw=0.9)
                ax.annotate(f"at {t_free:.2f} µs its particles break free\n(a piece of {n_free} particles, "
                            "no bond to\nthe target left): a free piece carries\nno load, so the gauge falls to 0"
                            + (f"\n(|σ| < 1 MPa from {t_zero:.2f} µs on)" if t_zero is not None else ""),
                            xy=(t_free, 0.0), xytext=(0.50, 0.45), textcoords="axes fraction", fontsize=7,
                            bbox=dict(boxstyle="round", fc="white", ec="C3", lw=0.6),
                            arrowprops=dict(arrowstyle="->", color="C3", lw=0.8))
        (field, unit), *more = sorted(units)
        ax.set_ylabel(gauge_label(field, unit) if not more else "gauge reading")
        ax.set_xlabel("time (µs, from the start of the run)")
        ax.set_title(titles.get(names[0], "other gauges") if len(names) == 1 else "other gauges", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Panov plate impact, {sim.static.dim}-D, {sim.meta.get('damage_model', '')} damage", fontsize=10)
    _save(fig, f"{out_dir}/gauges.png", plt)  # tight layout, one draw


def headline(summ: dict) -> str:
    """What ``jaxsph run panov`` prints at the end: the measured gauge's
    peak, the spall plane and the pieces."""
    out = [f"pmma_3 peak {summ['gauges']['pmma_3']['peak_GPa']:.3f} GPa"] if "pmma_3" in summ["gauges"] else []
    if summ.get("damage_model", "none") != "none":
        plane = summ.get("spall_plane_mm")
        out.append("no spall" if plane is None else
                   f"spall plane {plane:.2f} mm from the impact face at {summ['spall_time_us']:.2f} µs")
        if "n_pieces" in summ:
            out.append(f"{summ['n_pieces']} pieces (≥ {summ['piece_min_particles']} particles) + "
                       f"{summ['n_debris']} debris")
    return "; ".join(out)


def _check_overlap(bodies, dx):
    # surfaces: half a spacing outside the outermost particle centres
    spans = [(b.name, b.X[:, 0].min() - dx / 2, b.X[:, 0].max() + dx / 2) for b in bodies]
    for (n1, a1, b1), (n2, a2, b2) in zip(spans, spans[1:]):
        if a2 < b1 - 1e-9 * dx:
            raise ConfigError(f"bodies {n1!r} and {n2!r} overlap by {(b1 - a2) * 10:.4g} mm")
