"""TNT cube detonated at its centre (thesis §6.1, theory §8): the programmed
burn's verification.

A 22 cm TNT cube of 1 cm particles lit at its centre.  By symmetry one
octant is modelled, ``0 ≤ x, y, z ≤ cube.side/2``, with mirror symmetry
planes ``x = 0``, ``y = 0``, ``z = 0`` (every particle mirrored,
:mod:`jaxsph.sph.ghosts`); the detonation point is the origin.  The
thesis' check: the lighting times are exactly distance / D.  Measured
here too: the pressure behind the front against P_CJ, and the front speed
(the radius of the pressure peak against time).

A point-lit detonation diverges: the CJ state exists only AT the front, and
the self-similar wave behind it (:func:`spherical_taylor_wave`, G. I.
Taylor 1950, on the JWL isentrope) falls with an infinite slope — TNT:
0.82 P_CJ at r = 0.99 D t, 0.51 at 0.9 D t, a stagnant core of 0.20 P_CJ
inside 0.47 D t.  A field sampled every ``spacing`` and smoothed over the
kernel and the burn width (≈ 2–3 spacings) cannot hold the front's P_CJ
until ``D t / spacing`` is in the hundreds; ``measure`` reports the peak
together with the reference one spacing behind the front and the profile
error between 0.5 and 0.8 D t (docs/validation.md, *Explosives and updated-Lagrangian SPH*).

Outputs: ``summary.json``, ``history.csv``, ``lighting.png`` (t_L against
r/D) and ``pressure.png`` (pressure against radius at ``t_end``, peak
pressure against time).
"""

from __future__ import annotations

import itertools
import os

import jax.numpy as jnp
import numpy as np

from ..config import Key
from ..files import save_figure
from ..materials.explosive import Detonation
from ..solvers import ulsph
from ..sph.ghosts import SymmetryPlane
from ..time.ul_driver import run_ul
from .ul_common import (EXPLOSIVES, UL_RUN_SCHEMA, UL_SPH_SCHEMA, front_speed, pyplot, ul_material_schema, ul_materials,
                        write_outputs)

DESCRIPTION = "22 cm TNT cube lit at its centre (octant, symmetry planes): lighting times, P_CJ (UL-SPH)"
KIND = "ul"  # its own simulate() runs it and writes its run directory

SCHEMA = {
    **{**UL_RUN_SCHEMA, "run.t_end": Key(12.0, "us", "time", "end time of the run", positive=True),
       "run.output_dt": Key(0.5, "us", "time", "interval between recorded outputs", positive=True)},
    **UL_SPH_SCHEMA,
    "sph.spacing": Key(10.0, "mm", "length", "particle spacing (thesis: 1 cm)", positive=True),
    "cube.side": Key(220.0, "mm", "length", "side of the full cube (thesis: 22 cm)", positive=True),
    "cube.material": Key("tnt", doc="explosive", choices=EXPLOSIVES, kind=str),
    **ul_material_schema(),
}


def build(res):
    dtype = jnp.float64 if res["run.dtype"] == "float64" else jnp.float32
    mats = ul_materials(res, dtype)
    mi = EXPLOSIVES.index(res["cube.material"])
    dx, half = res["sph.spacing"], 0.5 * res["cube.side"]
    n1 = int(round(half / dx))
    g = (np.arange(n1) + 0.5) * dx
    X = np.array(list(itertools.product(g, g, g)))
    D = float(mats[mi].eos.D_cj)
    det = Detonation.make(3, points=[(0.0, 0.0, 0.0)], dtype=dtype)
    sim = ulsph.build(X, dx, (mats[mi],), np.zeros(len(X), int), h_factor=res["sph.h_factor"], kernel=res["sph.kernel"],
                      variable_h=res["sph.variable_h"], alpha=res["sph.alpha"], beta=res["sph.beta"], detonation=det,
                      symmetry_planes=tuple(SymmetryPlane(a, 0.0) for a in range(3)), dt=res["run.cfl"] * dx / D,
                      dtype=dtype)
    sim.meta.update(D=D, P_cj=float(mats[mi].eos.P_cj), rho0=float(mats[mi].rho0), X=X)
    return sim


def simulate(sim, res, out=None, cfg_toml=None, argv=None):
    r = run_ul(sim, res["run.t_end"], res["run.output_dt"], chunk_steps=res["run.chunk_steps"])
    summ = measure(r)
    if out is not None:
        write_outputs(out, cfg_toml, r, summ, argv)
        plot(out, r)
    return r, summ


def jwl_isentrope(eos, rho0, D, P_cj, V_max=3.0, n=4000):
    """``(V, p, c)`` on the JWL isentrope through the CJ state (``V_CJ = 1 -
    P_CJ/(ρ0 D²)``, ``E_CJ = E0 + ½ P_CJ (1 - V_CJ)``), ``V`` from ``V_CJ``
    to ``V_max``: ``dE/dV = -p``, ``c² = -V² dp/dV / ρ0``.  numpy, float64."""
    from scipy.integrate import solve_ivp

    A_, B_, R1, R2, w = (float(getattr(eos, k)) for k in ("A", "B", "R1", "R2", "omega"))
    V_cj = 1.0 - P_cj / (rho0 * D**2)
    E_cj = float(eos.E0) + 0.5 * P_cj * (1.0 - V_cj)

    def pr(V, E):
        return A_ * (1 - w / (R1 * V)) * np.exp(-R1 * V) + B_ * (1 - w / (R2 * V)) * np.exp(-R2 * V) + w * E / V

    V = np.linspace(V_cj, V_max, n)
    E = solve_ivp(lambda v, e: [-pr(v, e[0])], [V_cj, V_max], [E_cj], t_eval=V, rtol=1e-11, atol=1e-14).y[0]
    p = pr(V, E)
    c = np.sqrt(np.maximum(-np.gradient(p, V, edge_order=2), 0.0) * V**2 / rho0)
    return V, p, c


def spherical_taylor_wave(eos, rho0, D, P_cj, geom=2, n=2000):
    """The self-similar CJ wave behind a diverging detonation lit at a point
    (``geom`` 2; 1 cylindrical; → 0 the planar Taylor wave) on the JWL
    isentrope (G. I. Taylor 1950, Proc. R. Soc. A 200, 235).  With ``ξ =
    r/t`` and the particle velocity ``u`` as the variable (regular at the CJ
    point, where ``dp/dξ`` is infinite)::

        dξ/du = -ξ (c² - (ξ - u)²) / (geom u c²),   dV/du = -V (ξ - u)/c²

    from ``(ξ, V) = (D, V_CJ)`` down to ``u = 0`` (the stagnant core).
    Returns ``(xi, p)``, ``xi`` increasing; TNT: the core at ξ = 0.471 D
    with 0.201 P_CJ, p = 0.82 P_CJ at ξ = 0.99 D, 0.51 at 0.9 D."""
    from scipy.integrate import solve_ivp

    Vt, pt, ct = jwl_isentrope(eos, rho0, D, P_cj)
    u_cj = D * (1.0 - Vt[0])

    def f(u, y):
        xi, V = y
        c = np.interp(V, Vt, ct)
        return [-xi * (c**2 - (xi - u) ** 2) / (geom * u * c**2), -V * (xi - u) / c**2]

    us = np.linspace(u_cj, 1e-6 * u_cj, n)
    xi, V = solve_ivp(f, [us[0], us[-1]], [D, Vt[0]], t_eval=us, rtol=1e-10, atol=1e-13).y
    o = np.argsort(xi)
    return xi[o], np.interp(V[o], Vt, pt)


def reference_pressure(r, t, eos, rho0, D, P_cj):
    """Pressure of the spherical CJ wave at radii ``r`` and time ``t``: the
    stagnant core inside ``ξ_0 t``, 0 ahead of the front ``D t``."""
    xi, p = spherical_taylor_wave(eos, rho0, D, P_cj)
    s = np.asarray(r) / t
    return np.where(s <= D, np.interp(s, xi, p, left=p[0]), 0.0)


def measure(r):
    sim, meta = r.sim, r.sim.meta
    D, P = meta["D"], meta["P_cj"]
    X = meta["X"]
    tl = np.asarray(sim.params.burn.t_light)
    exact = np.linalg.norm(X, axis=1) / D
    radius = np.linalg.norm(r.x_p_max, axis=1)
    t_end = float(r.time[-1])
    late = r.time >= 0.5 * t_end
    # the spherical CJ wave (JWL isentrope): P_CJ only AT the front, the slope
    # infinite behind it; compare the profile behind the smeared front and the
    # reference one spacing behind the front (what a point-sampled field of
    # this spacing can hold at best)
    st = sim.state
    t = float(st.t)
    dx = float(sim.geom.h0[0]) / sim.static.h_factor
    rc = np.linalg.norm(np.asarray(st.x), axis=1)
    eos, rho0 = sim.params.materials[0].eos, meta["rho0"]
    p_ref = reference_pressure(rc, t, eos, rho0, D, P)
    behind = (rc > 0.5 * D * t) & (rc < 0.8 * D * t)
    p_num = np.asarray(st.p)
    return {
        "problem": "tnt-cube", "n_particles": sim.static.n, "n_ghosts": int(sim.geom.ghost_src.shape[0]),
        "steps": r.steps, "dt_us": sim.dt, "wall_s": r.wall_s, "jit_s": r.jit_s,
        "D_cm_per_us": D, "P_cj_GPa": 100 * P,
        "lighting_time_max_abs_error_us": float(np.max(np.abs(tl - exact))),
        "lighting_time_max_rel_error": float(np.max(np.abs(tl - exact) / exact)),
        "front_speed_cm_per_us": front_speed(r.time, radius, 0.5 * t_end),
        "peak_pressure_GPa": 100 * float(np.max(r.p_max[late])),
        "peak_pressure_over_P_cj": float(np.max(r.p_max[late])) / P,
        "peak_pressure_mean_over_P_cj": float(np.mean(r.p_max[late])) / P,
        "front_radius_over_spacing": D * t / dx,
        "reference_pressure_one_spacing_behind_front_over_P_cj":
            float(reference_pressure(D * t - dx, t, eos, rho0, D, P)) / P,
        "profile_rms_error_over_P_cj": float(np.sqrt(np.mean((p_num[behind] - p_ref[behind]) ** 2))) / P,
        "profile_mean_error_over_P_cj": float(np.mean(p_num[behind] - p_ref[behind])) / P,
        "energy_error": float(r.energy_error[-1]),
        "neighbour_reallocations": r.n_reallocs,
    }


def plot(out, r):
    plt = pyplot()
    sim, meta = r.sim, r.sim.meta
    X, D, P = meta["X"], meta["D"], meta["P_cj"]
    st = sim.state
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    rr = np.linalg.norm(X, axis=1)
    ax[0].plot(rr / D, np.asarray(sim.params.burn.t_light), ".", ms=3)
    ax[0].plot([0, rr.max() / D], [0, rr.max() / D], "k-", lw=1)
    ax[0].set_xlabel("distance / D (µs)")
    ax[0].set_ylabel("lighting time (µs)")
    ax[1].plot(np.linalg.norm(np.asarray(st.x), axis=1), 100 * np.asarray(st.p), ".", ms=2)
    rg = np.linspace(0.0, 1.2 * D * float(st.t), 400)
    ax[1].plot(rg, 100 * reference_pressure(rg, float(st.t), sim.params.materials[0].eos, meta["rho0"], D, P), "k-",
               lw=1, label="spherical CJ wave (JWL)")
    ax[1].axhline(100 * P, color="r", ls=":", label="P_CJ")
    ax[1].axvline(D * float(st.t), color="k", ls="--", lw=1, label="D t")
    ax[1].set_xlabel("radius (cm)")
    ax[1].set_ylabel("pressure (GPa)")
    ax[1].set_title(f"t = {float(st.t):.2f} µs")
    ax[1].legend(fontsize=8)
    ax[2].plot(r.time, 100 * r.p_max, ".-")
    ax[2].axhline(100 * P, color="r", ls=":")
    ax[2].set_xlabel("t (µs)")
    ax[2].set_ylabel("peak pressure (GPa)")
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "pressure.png"), dpi=90)
    plt.close(fig)
