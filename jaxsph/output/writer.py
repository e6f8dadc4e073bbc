"""Run outputs: ``result.h5``, ``gauges.csv``, ``energy.csv``, ``gauges.png``,
``summary.json``; with damage also ``damage.png`` (per-particle damage
against reference position at the end of the run) and ``fragments.png``
(cumulative number against mass, the Mott plot).

The :class:`RunWriter` appends to HDF5 (resizable datasets, flushed) and to
the CSV files after every chunk, so an interrupted or failed run keeps all it
computed.  Every HDF5 dataset has a ``units`` attribute.  ``gauges.csv`` has
the header ``time_us,<gauge>_<unit>,...`` with stress in GPa, compression
positive, time from the start of the run.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import h5py
import jax
import numpy as np

from .. import __version__
from .gauges import particle_field

__all__ = ["RunWriter", "gauge_units", "provenance"]

ENERGY_COLUMNS = ("kinetic", "internal", "contact", "hourglass", "boundary_work")
# internal energy unit: Mbar·cm³ (per cm² in 1-D, per cm in 2-D); 1 Mbar·cm³ = 1e5 J
_ENERGY_UNIT = {1: "Mbar*cm^3/cm^2", 2: "Mbar*cm^3/cm", 3: "Mbar*cm^3"}


def gauge_units(field):
    """(scale from internal, unit label) for a gauge field."""
    if field.startswith("stress_") or field == "pressure":
        return 100.0, "GPa"
    if field.startswith("velocity_"):
        return 1e4, "m/s"
    if field == "displacement_x":
        return 10.0, "mm"
    if field == "density":
        return 1.0, "g/cc"
    if field == "internal_energy":
        return 100.0, "GJ/m3"
    return 1.0, "1"


def provenance(argv=None):
    try:
        git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=os.path.dirname(__file__), timeout=5).stdout.strip() or None
    except Exception:  # noqa: BLE001 - provenance is best effort
        git = None
    dev = jax.devices()[0]
    return {
        "jaxsph_version": __version__, "git_hash": git, "jax_version": jax.__version__,
        "python": platform.python_version(), "device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}",
        "command_line": " ".join(argv if argv is not None else sys.argv),
    }


class RunWriter:
    """Incremental writer for one run directory."""

    def __init__(self, out_dir, sim, config_toml: str | None = None, snapshots: int = 5,
                 n_out_expected: int | None = None, argv=None):
        os.makedirs(out_dir, exist_ok=True)
        self.dir = out_dir
        self.sim = sim
        self.argv = argv
        if config_toml is not None:
            with open(os.path.join(out_dir, "config.toml"), "w") as f:
                f.write(config_toml)
        self.h5 = h5py.File(os.path.join(out_dir, "result.h5"), "w")
        d = sim.static.dim
        h = self.h5
        h.attrs["jaxsph_version"] = __version__
        h.attrs["dim"] = d
        self.t = h.create_dataset("time", (0,), maxshape=(None,), dtype="f8")
        self.t.attrs["units"] = "us"
        grp = h.create_group("gauges")
        self.g = {}
        self.scales = []
        for gg in sim.gauges:
            sc, unit = gauge_units(gg.field)
            ds = grp.create_dataset(gg.name, (0,), maxshape=(None,), dtype="f8")
            ds.attrs["units"] = unit
            ds.attrs["field"] = gg.field
            ds.attrs["particles"] = np.asarray(gg.particles)
            self.g[gg.name] = ds
            self.scales.append((sc, unit))
        self.e = h.create_dataset("energy", (0, 5), maxshape=(None, 5), dtype="f8")
        self.e.attrs["units"] = _ENERGY_UNIT[d]
        self.e.attrs["columns"] = ",".join(ENERGY_COLUMNS)
        self.m = h.create_dataset("momentum", (0, d), maxshape=(None, d), dtype="f8")
        self.m.attrs["units"] = "g*cm/us" + {1: " per cm^2", 2: " per cm", 3: ""}[d]
        geo = h.create_group("reference")
        for name, arr, unit in (("X", sim.geom.X, "cm"), ("mass", sim.geom.mass, "g"),
                                ("spacing", sim.geom.spacing[: sim.static.n], "cm")):
            ds = geo.create_dataset(name, data=np.asarray(arr, float))
            ds.attrs["units"] = unit
        self.snap = h.create_group("snapshots")
        self.last_snap_t = None
        self.snap_every = max(1, (n_out_expected or 1) // max(snapshots, 1)) if snapshots else None
        self.n_written = 0
        self.n_snap = 0
        self.gcsv = open(os.path.join(out_dir, "gauges.csv"), "w")
        self.gcsv.write("time_us," + ",".join(f"{gg.name}_{sc[1]}" for gg, sc in zip(sim.gauges, self.scales)) + "\n")
        self.ecsv = open(os.path.join(out_dir, "energy.csv"), "w")
        self.ecsv.write("time_us," + ",".join(ENERGY_COLUMNS) + ",total,balance_error,balance_error_rel\n")
        self.e0 = float(sim.meta.get("initial_energy", 0.0))
        self.h5.flush()

    def _grow(self, ds, k):
        ds.resize((ds.shape[0] + k,) + ds.shape[1:])

    def append(self, t, g, e, m, carry):
        k = len(t)
        if k == 0:
            return
        for ds, val in ((self.t, t), (self.e, e), (self.m, m)):
            self._grow(ds, k)
            ds[-k:] = val
        for j, gg in enumerate(self.sim.gauges):
            ds = self.g[gg.name]
            self._grow(ds, k)
            ds[-k:] = g[:, j] * self.scales[j][0]
        for row in range(k):
            vals = ",".join(f"{g[row, j] * self.scales[j][0]:.8g}" for j in range(g.shape[1]))
            self.gcsv.write(f"{t[row]:.6f},{vals}\n")
            tot = float(e[row, :4].sum() - e[row, 4])
            bal = tot - self.e0
            rel = bal / self.e0 if self.e0 else 0.0
            self.ecsv.write(f"{t[row]:.6f}," + ",".join(f"{x:.8g}" for x in e[row]) + f",{tot:.8g},{bal:.4g},{rel:.4g}\n")
        self.n_written += k
        if self.snap_every and (self.n_written // self.snap_every) > self.n_snap:
            self.snapshot(carry)
        self.gcsv.flush()
        self.ecsv.flush()
        self.h5.flush()

    def snapshot(self, carry):
        st = carry.state
        grp = self.snap.create_group(f"{self.n_snap:04d}")
        grp.attrs["time_us"] = float(st.t)
        self.last_snap_t = float(st.t)
        sim = self.sim
        fields = {
            "x": (np.asarray(sim.geom.X + st.u), "cm"),
            "v": (np.asarray(st.v) * 1e4, "m/s"),
            "stress_xx": (np.asarray(particle_field("stress_xx", st, sim.geom, sim.params, sim.static)) * 100, "GPa"),
            "pressure": (np.asarray(st.p) * 100, "GPa"),
            "density": (np.asarray(particle_field("density", st, sim.geom, sim.params, sim.static)), "g/cc"),
            "eps_p": (np.asarray(st.eps_p), "1"),
            "damage": (np.asarray(particle_field("damage", st, sim.geom, sim.params, sim.static)), "1"),
        }
        for name, (arr, unit) in fields.items():
            ds = grp.create_dataset(name, data=arr)
            ds.attrs["units"] = unit
        self.n_snap += 1

    MAX_FRAGMENTS_LISTED = 200

    def _damage_outputs(self, res):
        """Bond damage and fragments into ``result.h5``; summary entries."""
        from ..damage.bonds import particle_damage
        from ..damage.fragments import first_break_plane, fragments_of, mott_curve

        sim = res.sim
        if sim.static.damage == "none":
            return {"damage_model": "none"}
        st = sim.carry.state
        h = self.h5
        grp = h.create_group("damage")
        grp.attrs["model"] = sim.static.damage
        for name, arr, unit in (("D", st.D, "1"), ("flag", st.flag, "1"), ("S", st.S, "cm"),
                                ("t_break", st.t_break, "us"), ("nbr", sim.geom.nbr, "index"),
                                ("mask", sim.geom.mask, "1"),
                                ("particle_damage", particle_damage(st.D, sim.geom.mask), "1")):
            ds = grp.create_dataset(name, data=np.asarray(arr))
            ds.attrs["units"] = unit
        fr = fragments_of(sim)
        fg = h.create_group("fragments")
        for name, arr, unit in (("labels", fr.labels, "index"), ("mass", fr.mass, "g"), ("count", fr.count, "1"),
                                ("velocity", fr.velocity * 1e4, "m/s")):
            ds = fg.create_dataset(name, data=np.asarray(arr))
            ds.attrs["units"] = unit
        mm, nn = mott_curve(fr.mass)
        ds = fg.create_dataset("mott", data=np.stack([mm, nn], 1))
        ds.attrs["columns"] = "mass_g,number_with_mass_ge"
        ds.attrs["units"] = "g,1"
        self._fragments = fr
        out = {"damage_model": sim.static.damage, "n_fragments": int(fr.n),
               "n_fragments_10plus": int(np.sum(np.asarray(fr.count) >= 10)),
               "fragment_masses_g": [float(m) for m in fr.mass[: self.MAX_FRAGMENTS_LISTED]],
               "fragment_masses_listed": int(min(fr.n, self.MAX_FRAGMENTS_LISTED)),
               "mean_fragment_mass_g": float(fr.mass.mean()),
               "n_broken_bonds": int(np.sum(np.asarray(st.D >= 1.0) & np.asarray(sim.geom.mask)) // 2)}
        body = sim.meta.get("spall_body")
        if body is not None:
            x, t = first_break_plane(sim, body)
            out["spall_plane_mm"] = None if x is None else round(10.0 * x, 4)
            out["spall_time_us"] = t
        return out

    def close(self, res, error=None, extra=None):
        # the final state (the last good one after a failed check), unless it
        # is the last snapshot already
        if self.n_written and float(res.sim.carry.state.t) != self.last_snap_t:
            self.snapshot(res.sim.carry)
        try:
            dmg = self._damage_outputs(res)
        except Exception as exc:  # noqa: BLE001 - never lose the rest of the output
            print(f"warning: damage outputs failed: {exc}", file=sys.stderr)
            dmg = {}
        extra = {**dmg, **res.sim.meta.get("summary_extra", {}), **(extra or {})}
        self.h5.attrs["error"] = error or ""
        self.h5.close()
        self.gcsv.close()
        self.ecsv.close()
        self.write_summary(res, error, extra)
        try:
            self.plot(res)
        except Exception as exc:  # noqa: BLE001 - a plot must never lose results
            print(f"warning: plot failed: {exc}", file=sys.stderr)

    def write_summary(self, res, error=None, extra=None):
        sim = res.sim
        peaks = {}
        for gg in sim.gauges:
            sc, unit = gauge_units(gg.field)
            vals = res.gauges[gg.name] * sc
            peaks[gg.name] = {f"peak_{unit}": float(vals.max()) if len(vals) else None}
        bal = res.energy_balance
        summary = {
            "problem": sim.meta.get("problem"),
            "impact_time_us": sim.meta.get("impact_time_us"),
            "steps": res.steps, "dt_us": sim.dt, "t_end_us": float(res.time[-1]) if len(res.time) else 0.0,
            "n_particles": sim.meta["n_particles"], "n_ghosts": sim.meta["n_ghosts"],
            "n_bonds": sim.meta["n_bonds"], "dim": sim.static.dim,
            "wall_s": round(res.wall_s, 3), "jit_s": round(res.jit_s, 3),
            "gauges": peaks,
            **{f"{k}_peak_GPa": v.get("peak_GPa") for k, v in peaks.items() if "peak_GPa" in v},
            "energy_balance_max_rel": float(np.max(np.abs(bal)) / res.initial_energy) if len(bal) and res.initial_energy else None,
            "contact_reallocations": res.n_rebuild_reallocs,
            "error": error,
            "provenance": {**provenance(self.argv), "dtype": sim.meta["dtype"]},
        }
        if extra:
            summary.update(extra)
        with open(os.path.join(self.dir, "summary.json"), "w") as f:
            json.dump(summary, f, indent=2)

    def plot(self, res):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.2))
        # the stress gauges; a problem without any (the ring) plots the gauges of its first field instead
        gauges = [(gg, *gauge_units(gg.field)) for gg in res.sim.gauges]
        stress = [g for g in gauges if g[2] == "GPa"]
        shown = stress or [g for g in gauges if g[2] == gauges[0][2]]
        for gg, sc, _ in shown:
            ax.plot(res.time, res.gauges[gg.name] * sc, label=gg.name, lw=1.2)
        ax.set_xlabel("time (µs, from the start of the run)")
        if stress or not shown:
            ax.set_ylabel("longitudinal stress (GPa, compression +)")
        else:
            ax.set_ylabel(f"{shown[0][0].field.replace('_', ' ')} ({shown[0][2]})")
        ax.set_title(f"jaxsph {res.sim.meta.get('problem', '')} — {res.sim.static.dim}-D")
        ax.grid(alpha=0.3)
        if ax.lines:  # a problem without gauges gets an empty frame, not a legend warning
            ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(self.dir, "gauges.png"), dpi=120)
        plt.close(fig)
        if res.sim.static.damage != "none":
            self._plot_damage(res, plt)

    def _plot_damage(self, res, plt):
        from ..damage.bonds import particle_damage

        sim = res.sim
        pd = np.asarray(particle_damage(sim.carry.state.D, sim.geom.mask))
        X = np.asarray(sim.geom.X[:, 0]) * 10.0
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for b in sim.meta["bodies"]:
            a, z = b["slice"]
            xs = np.unique(np.round(X[a:z], 9))
            # mean over each layer (2-D/3-D extrusions)
            lay = np.searchsorted(xs, np.round(X[a:z], 9))
            ax.plot(xs, np.bincount(lay, weights=pd[a:z]) / np.bincount(lay), lw=1.2, label=b["name"])
        body = sim.meta.get("spall_body")
        if body is not None:
            from ..damage.fragments import first_break_plane
            x, t = first_break_plane(sim, body)
            if x is not None:
                ax.axvline(10 * x, color="k", ls="--", lw=0.8, label=f"first break {10 * x:.2f} mm at {t:.2f} µs")
        ax.set_xlabel("reference position x (mm)")
        ax.set_ylabel("particle damage (fraction of bonds broken)")
        ax.set_title(f"damage at t = {float(sim.carry.state.t):.2f} µs ({sim.static.damage})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(self.dir, "damage.png"), dpi=120)
        plt.close(fig)
        fr = getattr(self, "_fragments", None)
        if fr is not None and fr.n:
            from ..damage.fragments import mott_curve
            m, nn = mott_curve(fr.mass)
            fig, ax = plt.subplots(figsize=(5, 3.6))
            ax.step(m, nn, where="post")
            ax.set_xscale("log")
            ax.set_yscale("log")
            unit = {1: "g/cm²", 2: "g/cm", 3: "g"}[sim.static.dim]
            ax.set_xlabel(f"fragment mass m ({unit})")
            ax.set_ylabel("number of fragments with mass ≥ m")
            ax.set_title(f"{fr.n} fragments")
            ax.grid(alpha=0.3, which="both")
            fig.tight_layout()
            fig.savefig(os.path.join(self.dir, "fragments.png"), dpi=120)
            plt.close(fig)
