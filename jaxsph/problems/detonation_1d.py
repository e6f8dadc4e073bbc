"""1-D detonation of a Composition B (or TNT) column (theory §4, §7).

The column ``0 ≤ x ≤ column.length`` is lit at ``x = 0`` at ``t = 0``
(a detonation plane) against a **rigid wall** at ``x = 0`` (a mirror
symmetry plane: the products next to the wall come to rest).  The front
runs in ``+x`` at the programmed-burn velocity D; behind it the products
expand in a centred simple wave (the Taylor wave) down to the stagnant
state at the wall.

Reference solution (``taylor_wave``): the CJ state on the Rayleigh line of
the published D and P_CJ (``V_CJ = 1 - P_CJ/(ρ0 D²)``, ``u_CJ = D (1 -
V_CJ)``, ``E_CJ = E0 + ½ P_CJ (1 - V_CJ)`` per reference volume), the exact
JWL isentrope through it (``dE/dV = -p``, RK4), its sound speed ``c² =
-(V²/ρ0) dp/dV|_s``, and the simple-wave relations of a centred
rarefaction following the front (Fickett & Davis, *Detonation*, 1979,
§2A; Zel'dovich & Raizer 1967, ch. I §11): along it the C⁻ invariant
``u - ∫ c dρ/ρ`` is constant, so ``u(V) = u_CJ - ∫_{V_CJ}^{V} c/V' dV'``,
and ``x/t = u + c``; the stagnant region (``u = 0``) fills
``x < c_s t``.  (For a polytropic gas ``γ = ρ0 D²/P_CJ - 1`` this is
``c = (γ-1)/(γ+1) x/t + D/(γ+1) ... `` with ``c_s = D/2`` at γ = 3.)

Summary: measured front speed (least-squares slope of the pressure peak's
position over the second half of the run), the peak pressure, the CJ
values, and the RMS profile error against the reference.  Plot:
``profile.png`` (pressure and velocity against x at ``t_end``, with the
reference) and ``front.png`` (front position and peak pressure vs time).
"""

from __future__ import annotations

import os

import jax.numpy as jnp
import numpy as np

from ..config import ConfigError, Key
from ..files import save_figure
from ..materials.explosive import Detonation
from ..solvers import ulsph
from ..sph.ghosts import SymmetryPlane
from ..time.ul_driver import run_ul
from .ul_common import (EXPLOSIVES, UL_RUN_SCHEMA, UL_SPH_SCHEMA, front_speed, pyplot, ul_material_schema, ul_materials,
                        write_outputs)

DESCRIPTION = "1-D Comp B detonation lit at a rigid wall: CJ state, front speed, Taylor wave (UL-SPH)"
KIND = "ul"  # its own simulate() runs it and writes its run directory

SCHEMA = {
    **{**UL_RUN_SCHEMA, "run.t_end": Key(10.0, "us", "time", "end time of the run", positive=True)},
    **UL_SPH_SCHEMA,
    "sph.spacing": Key(0.5, "mm", "length", "particle spacing", positive=True),
    "column.length": Key(100.0, "mm", "length", "length of the explosive column", positive=True),
    "column.material": Key("comp_b", doc="explosive", choices=EXPLOSIVES, kind=str),
    "column.lit_face": Key("wall", doc="boundary at the lit face x = 0: rigid wall (mirror plane) or free",
                           choices=("wall", "free"), kind=str),
    **ul_material_schema(),
}


def build(res):
    dtype = jnp.float64 if res["run.dtype"] == "float64" else jnp.float32
    mats = ul_materials(res, dtype)
    mi = EXPLOSIVES.index(res["column.material"])
    dx, L = res["sph.spacing"], res["column.length"]
    if L < 10 * dx:
        raise ConfigError(f"column.length = {L * 10:g} mm: need at least 10 particles")
    if float(getattr(mats[mi].eos, "D_cj", 0.0)) <= 0:
        raise ConfigError(f"materials.{res['column.material']}: det_velocity and p_cj are needed for a detonation")
    X = (np.arange(int(round(L / dx))) + 0.5)[:, None] * dx
    det = Detonation.make(1, planes=[((0.0,), (1.0,))], dtype=dtype)
    D = float(mats[mi].eos.D_cj)
    planes = (SymmetryPlane(0, 0.0),) if res["column.lit_face"] == "wall" else ()
    sim = ulsph.build(X, dx, (mats[mi],), np.zeros(len(X), int), h_factor=res["sph.h_factor"], kernel=res["sph.kernel"],
                      variable_h=res["sph.variable_h"], alpha=res["sph.alpha"], beta=res["sph.beta"], detonation=det,
                      symmetry_planes=planes, dt=res["run.cfl"] * dx / D, dtype=dtype)
    sim.meta.update(D=D, P_cj=float(mats[mi].eos.P_cj), rho0=float(mats[mi].rho0), material=mats[mi])
    return sim


def cj_state(eos, rho0, D, P_cj):
    """``(V_CJ, u_CJ, E_CJ)`` on the Rayleigh line of ``D``, ``P_CJ``."""
    V = 1.0 - P_cj / (rho0 * D**2)
    return V, D * (1.0 - V), float(eos.E0) + 0.5 * P_cj * (1.0 - V)


def taylor_wave(eos, rho0, D, P_cj, n=4000):
    """Reference isentrope tables through the CJ state: ``(V, p, u, c, xi)``
    with ``xi = u + c`` decreasing from ≈ D, down to the stagnant state
    (``u = 0``, last entry).  numpy, float64."""
    A_, B_, R1, R2, w = (float(getattr(eos, k)) for k in ("A", "B", "R1", "R2", "omega"))

    def coef(V):
        a1, a2 = np.exp(-R1 * V), np.exp(-R2 * V)
        return A_ * (1 - w / (R1 * V)) * a1 + B_ * (1 - w / (R2 * V)) * a2, w / V

    def dpdV(V, E):  # along the isentrope dE = -p dV: dp/dV = A' + B' E - B p
        a1, a2 = np.exp(-R1 * V), np.exp(-R2 * V)
        dA = A_ * (w / (R1 * V**2) - R1 * (1 - w / (R1 * V))) * a1 + B_ * (w / (R2 * V**2) - R2 * (1 - w / (R2 * V))) * a2
        A, B = coef(V)
        p = A + B * E
        return dA - w / V**2 * E - B * p, p

    if True:
        V_cj, u_cj, E_cj = cj_state(eos, rho0, D, P_cj)
        Vs, ps, us, cs = [V_cj], [], [u_cj], []
        E, V, u = E_cj, V_cj, u_cj
        dV = 2e-4
        while True:
            g, p = dpdV(V, E)
            c = np.sqrt(max(-g, 0.0) * V**2 / rho0)
            ps.append(p)
            cs.append(c)
            if u <= 0 or len(Vs) > 50 * n:
                break

            def f(V_, E_):
                A, B = coef(V_)
                return -(A + B * E_)

            k1 = f(V, E)
            k2 = f(V + dV / 2, E + dV / 2 * k1)
            k3 = f(V + dV / 2, E + dV / 2 * k2)
            k4 = f(V + dV, E + dV * k3)
            E_new = E + dV / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            g2, _ = dpdV(V + dV, E_new)
            c2 = np.sqrt(max(-g2, 0.0) * (V + dV) ** 2 / rho0)
            u = u - 0.5 * (c / V + c2 / (V + dV)) * dV
            V, E = V + dV, E_new
            Vs.append(V)
            us.append(u)
    V, p, u, c = map(np.asarray, (Vs, ps, us, cs))
    # interpolate the last step to u = 0 exactly
    if u[-1] < 0:
        w = u[-2] / (u[-2] - u[-1])
        for a in (V, p, c):
            a[-1] = a[-2] + w * (a[-1] - a[-2])
        u[-1] = 0.0
    return V, p, u, c, u + c


def reference_profile(x, t, tab, D):
    """``(p, u)`` at positions ``x`` at time ``t`` (wall at 0, front at D t)."""
    V, p, u, c, xi = tab
    s = np.asarray(x) / t
    order = np.argsort(xi)
    pp = np.interp(s, xi[order], p[order], left=p[-1], right=0.0)
    uu = np.interp(s, xi[order], u[order], left=0.0, right=0.0)
    ahead = s > D
    return np.where(ahead, 0.0, pp), np.where(ahead, 0.0, uu)


def simulate(sim, res, out=None, cfg_toml=None, argv=None):
    """Run, measure and (with ``out``) write the run directory."""
    r = run_ul(sim, res["run.t_end"], res["run.output_dt"], chunk_steps=res["run.chunk_steps"])
    summ = measure(r)
    if out is not None:
        write_outputs(out, cfg_toml, r, summ, argv)
        plot(out, r, summ)
    return r, summ


def measure(r):
    sim, meta = r.sim, r.sim.meta
    D, P = meta["D"], meta["P_cj"]
    t_end = float(r.time[-1])
    x_front = r.x_p_max[:, 0]
    late = r.time >= 0.5 * t_end
    st = sim.state
    x = np.asarray(st.x[:, 0])
    tab = taylor_wave(meta["material"].eos, meta["rho0"], D, P)
    p_ref, u_ref = reference_profile(x, float(st.t), tab, D)
    # profile error behind the front (outside 3 h of it, where the burn spreads the front)
    h = float(np.max(np.asarray(st.h)))
    behind = x < D * float(st.t) - 3 * h
    return {
        "problem": "detonation-1d", "n_particles": sim.static.n, "spacing_mm": float(sim.geom.h0[0]) / sim.static.h_factor * 10,
        "steps": r.steps, "dt_us": sim.dt, "wall_s": r.wall_s, "jit_s": r.jit_s,
        "D_cm_per_us": D, "P_cj_GPa": 100 * P,
        "front_speed_cm_per_us": front_speed(r.time, x_front, 0.5 * t_end),
        "front_speed_error": front_speed(r.time, x_front, 0.5 * t_end) / D - 1.0,
        "peak_pressure_GPa": 100 * float(np.mean(r.p_max[late])),
        "peak_pressure_over_P_cj": float(np.mean(r.p_max[late])) / P,
        "peak_pressure_final_over_P_cj": float(np.mean(r.p_max[r.time >= 0.9 * t_end])) / P,
        "stagnant_pressure_GPa_reference": 100 * float(tab[1][-1]),
        "stagnant_pressure_GPa": 100 * float(np.mean(np.asarray(st.p)[x < 0.25 * D * float(st.t)])),
        "profile_rms_error_over_P_cj": float(np.sqrt(np.mean((np.asarray(st.p)[behind] - p_ref[behind]) ** 2)) / P),
        "velocity_rms_error_over_u_cj": float(np.sqrt(np.mean((np.asarray(st.v[:, 0])[behind] - u_ref[behind]) ** 2))
                                              / (D - D * (1 - P / (meta["rho0"] * D**2)))),
        "energy_error": float(r.energy_error[-1]),
        "momentum_final": float(r.momentum[-1, 0]),
        "neighbour_reallocations": r.n_reallocs,
    }


def plot(out, r, summ):
    plt = pyplot()
    st, meta = r.sim.state, r.sim.meta
    x = np.asarray(st.x[:, 0])
    t = float(st.t)
    tab = taylor_wave(meta["material"].eos, meta["rho0"], meta["D"], meta["P_cj"])
    xs = np.linspace(0, x.max(), 2000)
    p_ref, u_ref = reference_profile(xs, t, tab, meta["D"])
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(x, 100 * np.asarray(st.p), ".", ms=3, label="UL-SPH")
    ax[0].plot(xs, 100 * p_ref, "k-", lw=1, label="CJ + Taylor wave (JWL isentrope)")
    ax[0].axhline(100 * meta["P_cj"], color="r", ls=":", lw=1, label="P_CJ")
    ax[0].set_xlabel("x (cm)")
    ax[0].set_ylabel("pressure (GPa)")
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"t = {t:.2f} µs, spacing {summ['spacing_mm']:.3g} mm")
    ax[1].plot(x, 1e4 * np.asarray(st.v[:, 0]), ".", ms=3)
    ax[1].plot(xs, 1e4 * u_ref, "k-", lw=1)
    ax[1].set_xlabel("x (cm)")
    ax[1].set_ylabel("particle velocity (m/s)")
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "profile.png"), dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(r.time, r.x_p_max[:, 0], ".", ms=3, label="pressure peak")
    ax[0].plot(r.time, meta["D"] * r.time, "k-", lw=1, label="D t")
    ax[0].set_xlabel("t (µs)")
    ax[0].set_ylabel("front position (cm)")
    ax[0].legend(fontsize=8)
    ax[1].plot(r.time, 100 * r.p_max, ".-", ms=3)
    ax[1].axhline(100 * meta["P_cj"], color="r", ls=":")
    ax[1].set_xlabel("t (µs)")
    ax[1].set_ylabel("peak pressure (GPa)")
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "front.png"), dpi=100)
    plt.close(fig)
