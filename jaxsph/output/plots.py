"""Run plots (matplotlib, Agg backend), written by :class:`~jaxsph.output.writer.RunWriter`:

- ``gauges.png``: the gauges against time, one panel per unit (stress in
  GPa, compression positive, first), unless the problem draws its own
  (``sim.plot_gauges``: Panov's measured gauge on its own axis, the
  ring's radial velocity);
- with damage, ``damage.png``: per-particle damage (fraction of bonds broken)
  against reference position at the end of the run, one line per body (the
  mean over each layer in 2-D/3-D), with the first break plane of the spall
  body marked (the ring draws damage against angle, ``sim.plot_damage``);
- with fragments, ``fragments.png``: the cumulative number of fragments
  against mass (the Mott plot), pieces and debris apart;
- for the Taylor bar, ``profile.png`` (:func:`plot_profile`, called by the
  problem's ``sim.post``): the deformed outline against the reference
  dimensions.
"""

from __future__ import annotations

import os
import sys
import threading

import numpy as np

from .gauges import gauge_units
from .summary import damage_model_name, has_damage
from ..damage.base import bond_values
from ..files import save_figure

__all__ = ["plot_run", "plot_gauges", "plot_damage", "plot_fragments", "plot_profile", "gauge_label", "free_time",
           "particle_damage_np", "preload"]


_PRELOAD: threading.Thread | None = None


def _import_pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def preload():
    """Import matplotlib (Agg) in a background thread, once per process, so
    that the import overlaps the run (XLA compiles and runs without the GIL)
    instead of adding to the end of it; :func:`_pyplot` waits for it."""
    global _PRELOAD
    if _PRELOAD is None and "matplotlib.pyplot" not in sys.modules:
        def warm():
            try:
                _import_pyplot()
            except Exception:  # noqa: BLE001 - _pyplot raises it again where it matters
                pass

        _PRELOAD = threading.Thread(target=warm, name="jaxsph-matplotlib-preload", daemon=True)
        _PRELOAD.start()


def _pyplot():
    if _PRELOAD is not None:
        _PRELOAD.join()
    return _import_pyplot()


def _save(fig, path, plt):
    """Lay out (tight), write ``path`` at 120 dpi and close ``fig``.  The
    layout engine is dropped after the layout: the placeholder that
    ``tight_layout`` leaves makes ``savefig`` draw the figure twice (the
    first draw only re-runs a layout that is already done)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def particle_damage_np(D, mask):
    """:func:`jaxsph.damage.base.particle_damage` in numpy, the same values
    and dtype (counts are exact; one division in JAX's default float):
    outside ``jit`` the JAX version compiles a program per op."""
    import jax

    mask = np.asarray(mask)
    D = bond_values(np.asarray(D), mask, "D")
    fd, idt = jax.dtypes.canonicalize_dtype(np.float64), jax.dtypes.canonicalize_dtype(np.int64)
    nb = np.maximum(np.sum(mask, axis=1, dtype=idt), 1)
    return np.sum(mask & (D >= 1.0), axis=1, dtype=idt).astype(fd) / nb.astype(fd)


def plot_run(out_dir, res, fragments=None):
    """All plots of the run ``res`` into ``out_dir``; ``fragments`` is the
    final state's :class:`~jaxsph.damage.fragments.Fragments` (or None).  A
    problem chooses its own gauge and damage plots through
    ``sim.plot_gauges`` / ``sim.plot_damage`` (same signatures as
    :func:`plot_gauges` / :func:`plot_damage`; ``None``: these)."""
    sim = res.sim
    (sim.plot_gauges or plot_gauges)(out_dir, res)
    if has_damage(sim):
        (sim.plot_damage or plot_damage)(out_dir, sim)
        if fragments is not None and fragments.n:
            plot_fragments(out_dir, res.sim, fragments)


def gauge_label(field: str, unit: str) -> str:
    """Axis label of a gauge field in its output unit."""
    if unit == "GPa" and field.startswith("stress_"):
        return f"σ_{field[-2:]} (GPa, compression +)"
    return f"{field.replace('_', ' ')}" + ("" if unit == "1" else f" ({unit})")


def plot_gauges(out_dir, res):
    """``gauges.png``: one panel per output unit (stress first), every gauge
    of that unit on it."""
    plt = _pyplot()
    gauges = [(gg, *gauge_units(gg.field)) for gg in res.sim.gauges]
    units = sorted(dict.fromkeys(u for _, _, u in gauges), key=lambda u: u != "GPa") or [None]
    fig, axes = plt.subplots(1, len(units), figsize=(7 if len(units) == 1 else 5.2 * len(units), 4.2), squeeze=False)
    for ax, unit in zip(axes[0], units):
        shown = [g for g in gauges if g[2] == unit]
        for gg, sc, _ in shown:
            ax.plot(res.time, res.gauges[gg.name] * sc, label=gg.name, lw=1.2)
        ax.set_xlabel("time (µs, from the start of the run)")
        fields = sorted({gg.field for gg, _, _ in shown})
        ax.set_ylabel(gauge_label(fields[0], unit) if len(fields) == 1 else f"gauge reading ({unit})")
        ax.grid(alpha=0.3)
        if ax.lines:  # a problem without gauges gets an empty frame, not a legend warning
            ax.legend(fontsize=8)
    fig.suptitle(f"jaxsph {res.sim.meta.get('problem', '')} — {res.sim.static.dim}-D", fontsize=10)
    _save(fig, os.path.join(out_dir, "gauges.png"), plt)


def free_time(sim, particles):
    """``(t, n)``: the time (µs) at which the fragment(s) holding
    ``particles`` lost their last bond to the rest of the body (the latest
    ``t_break`` of the bonds that cross its boundary) and the fragment's
    particle count; ``(None, None)`` while they are held."""
    from ..damage.fragments import fragments_of

    st, g = sim.carry.state, sim.geom
    n = sim.static.n
    labels = fragments_of(sim).labels
    inside = np.isin(labels, labels[np.asarray(particles)])
    src = np.concatenate([np.arange(n), np.asarray(g.ghost_src, int)])
    nbr, mask = src[np.asarray(g.nbr)[:n]], np.asarray(g.mask)[:n]
    cross = mask & inside[:, None] & ~inside[nbr]
    if inside.all() or not cross.any():
        return None, None
    return float(np.max(bond_values(np.asarray(st.t_break), np.asarray(g.mask), "t_break")[:n][cross])), int(inside.sum())


def plot_damage(out_dir, sim):
    """``damage.png`` of the final state of ``sim``."""
    from ..damage.fragments import first_break_plane

    plt = _pyplot()
    pd = particle_damage_np(sim.carry.state.D, sim.geom.mask)
    X = np.asarray(sim.geom.X)[:, 0] * 10.0
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for name, a, z in sim.body_ranges():
        xs = np.unique(np.round(X[a:z], 9))
        # mean over each layer (2-D/3-D extrusions)
        lay = np.searchsorted(xs, np.round(X[a:z], 9))
        ax.plot(xs, np.bincount(lay, weights=pd[a:z]) / np.bincount(lay), lw=1.2, label=name)
    body = sim.spall_body
    if body is not None:
        x, t = first_break_plane(sim, body)
        if x is not None:
            ax.axvline(10 * x, color="k", ls="--", lw=0.8, label=f"first break {10 * x:.2f} mm at {t:.2f} µs")
    ax.set_xlabel("reference position x (mm)")
    ax.set_ylabel("particle damage (fraction of bonds broken)")
    ax.set_title(f"damage at t = {float(sim.carry.state.t):.2f} µs ({damage_model_name(sim)})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, os.path.join(out_dir, "damage.png"), plt)


def plot_fragments(out_dir, sim, fr):
    """``fragments.png``: the Mott plot of the fragments ``fr``, pieces (at
    least :data:`~.summary.PIECE_MIN_PARTICLES` particles) and all fragments
    including the debris."""
    from ..damage.fragments import mott_curve
    from .summary import PIECE_MIN_PARTICLES, mass_unit, split_fragments

    plt = _pyplot()
    pieces, debris = split_fragments(fr.count)
    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    m, nn = mott_curve(fr.mass)
    ax.step(m, nn, where="post", color="0.6", lw=1.0, label=f"all {fr.n} fragments")
    if pieces.any():
        mp, npc = mott_curve(np.asarray(fr.mass)[pieces])
        ax.step(mp, npc, where="post", color="C0", lw=1.6,
                label=f"{int(pieces.sum())} pieces (≥ {PIECE_MIN_PARTICLES} particles)")
    if debris.any():
        md = np.asarray(fr.mass)[debris]
        ax.axvspan(md.min(), md.max(), color="C3", alpha=0.12,
                   label=f"{int(debris.sum())} debris (1–{PIECE_MIN_PARTICLES - 1} particles)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"fragment mass m ({mass_unit(sim.static.dim).replace('^2', '²')})")
    ax.set_ylabel("number of fragments with mass ≥ m")
    ax.set_title(f"{int(pieces.sum())} pieces + {int(debris.sum())} debris at t = {float(sim.carry.state.t):.2f} µs",
                 fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    _save(fig, os.path.join(out_dir, "fragments.png"), plt)


def plot_profile(out_dir, z, r, *, particles=None, initial=None, reference=None, measured=None, title=""):
    """``profile.png``: outline radius ``r`` against height ``z`` (mm), the
    particles ``(r, z)`` behind it, the initial rod ``(R, L)`` dashed and the
    ``reference`` final length and footprint radius as markers."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 7.0))
    if particles is not None:
        ax.plot(particles[0], particles[1], ".", ms=1.5, color="0.6", label="particles (r, z)")
    ax.plot(r, z, "-", color="C0", lw=1.6, label="outline (max r + ½ℓ)")
    if initial is not None:
        R, L = initial
        ax.plot([0, R, R, 0], [0, 0, L, L], "--", color="0.3", lw=0.8, label="initial rod")
    if reference:
        ax.plot([reference["footprint radius"]], [0.0], "v", color="C3", ms=9,
                label=f"reference footprint {reference['footprint radius']:.2f} mm")
        ax.axhline(reference["final length"], color="C3", ls=":", lw=1.2,
                   label=f"reference length {reference['final length']:.2f} mm")
    if measured:
        ax.plot([measured["footprint_radius_mm"]], [0.0], "^", color="C0", ms=8,
                label=f"jaxsph footprint {measured['footprint_radius_mm']:.2f} mm")
        ax.axhline(measured["final_length_mm"], color="C0", ls="--", lw=0.8,
                   label=f"jaxsph length {measured['final_length_mm']:.2f} mm")
    ax.set_xlabel("radius (mm)")
    ax.set_ylabel("height above the wall (mm)")
    ax.set_aspect("equal")
    r_ref = reference["footprint radius"] if reference else 0.0
    ax.set_xlim(0, max(float(np.max(r)), r_ref) + 8.0)  # room for the legend on the right
    ax.set_ylim(-0.5, None)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    _save(fig, os.path.join(out_dir, "profile.png"), plt)
