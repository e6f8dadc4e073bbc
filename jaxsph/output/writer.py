"""The run writer: ``result.h5``, ``gauges.csv`` and ``energy.csv`` as the run goes.

:class:`RunWriter` appends to HDF5 (resizable datasets, flushed) and to the
CSV files after every chunk, so an interrupted or failed run keeps all it
computed.  Use it as a context manager::

    with RunWriter(out, sim, config_toml) as w:
        res = run(sim, t_end, output_dt, writer=w)   # the driver calls w.close(res)

``RunWriter(..., resume={"done": n, "t_us": t})`` reopens a run directory for
:func:`jaxsph.api.resume` (records after the checkpoint cut back).
``close(res)`` writes the final snapshot, the damage and fragment groups,
the problem's own outputs (``sim.post(out_dir, res) -> dict`` of
summary entries, e.g. the Taylor bar's profile), then ``summary.json`` (:mod:`.summary`) and the plots (:mod:`.plots`).  If the
block is left by an exception before ``close``, ``__exit__`` records the
exception in the ``error`` attribute of ``result.h5`` and closes the files;
there is then no summary (there is no result to summarise).

Every HDF5 dataset has a ``units`` attribute.  ``gauges.csv`` has the header
``time_us,<gauge>_<unit>,...`` (units from :data:`.gauges.GAUGE_TABLE`) with
stress in GPa, compression positive, time from the start of the run.
"""

from __future__ import annotations

import os
import sys
import threading

import equinox as eqx
import h5py
import numpy as np

from .._version import __version__
from .gauges import gauge_tables_toml, gauge_units, particle_field
from .plots import plot_run
from .plots import preload as preload_plots
from .summary import damage_model_name, damage_summary, has_damage, mass_unit, write_summary
from .xdmf import write_xdmf


def make_writable_dir(out: str) -> None:
    """Create ``out`` if needed and prove a file can be written there (the
    check every command makes before its work starts); raises ``OSError``."""
    os.makedirs(out, exist_ok=True)
    probe = os.path.join(out, ".jaxsph-write-test")
    with open(probe, "w"):
        pass
    os.remove(probe)

__all__ = ["RunWriter", "ENERGY_COLUMNS"]

from ..time.scan import ENERGY_COLUMNS, total_energy  # noqa: E402
from ..damage.base import bond_values  # noqa: E402
from ..files import atomic_write
# energy unit (result.h5 and energy.csv): Mbar·cm³ (per cm² in 1-D, per cm in
# 2-D); 1 Mbar·cm³ = 1e5 J, so 1 Mbar·cm³/cm² = 1 GJ/m² and 1 Mbar·cm³/cm = 10 MJ/m
_ENERGY_UNIT = {1: "Mbar*cm^3/cm^2", 2: "Mbar*cm^3/cm", 3: "Mbar*cm^3"}
# per-particle fields of a snapshot, besides x, v, the stress tensor, damage_mean,
# fragment and temperature (units from the gauge table)
SNAPSHOT_FIELDS = ("stress_xx", "pressure", "density", "eps_p", "damage")


def _datasets(grp, items):
    """``(name, array, unit)`` items as datasets of ``grp`` with a ``units`` attribute."""
    for name, arr, unit in items:
        ds = grp.create_dataset(name, data=np.asarray(arr))
        ds.attrs["units"] = unit


def _stress_tensor(sig_dd, sig_out, sim):
    """``[N, 3, 3]`` Cauchy stress (internal units, tension positive, q
    included) from the in-plane tensor ``sig_dd [N, d, d]`` and the
    out-of-plane normal components ``sig_out [N, 3 - d]`` (in 1-D/2-D those of
    the uniaxial / plane-strain state, the gauge table's ``stress_zz``)."""
    d = sim.static.dim
    sig = np.zeros((sim.static.n, 3, 3))
    sig[:, :d, :d] = np.asarray(sig_dd)
    for a in range(d, 3):
        sig[:, a, a] = np.asarray(sig_out[a - d])
    return sig


@eqx.filter_jit
def _snapshot_fields(st, geom, params, static):
    """The snapshot's particle fields (internal units) in one compiled call
    (op by op, every snapshot field compiled its own small programs)."""
    values = {name: particle_field(name, st, geom, params, static) for name in SNAPSHOT_FIELDS}
    out = tuple(-particle_field(f"stress_{'xyz'[a]}{'xyz'[a]}", st, geom, params, static)
                for a in range(static.dim, 3))
    return values, st.cauchy(with_q=True), out


def _warm_snapshots(sim) -> threading.Thread:
    """A thread that imports scipy's graph module (:func:`~jaxsph.damage.fragments.find_fragments`) and
    compiles :func:`_snapshot_fields` for ``sim``'s state (the chunks' states
    have its shapes and types), so that both overlap the compilation of the
    first chunk instead of following it.  :meth:`RunWriter.snapshot` joins it."""
    def warm():
        try:
            import scipy.sparse.csgraph  # noqa: F401  (find_fragments imports it on first use)

            _snapshot_fields(sim.carry.state, sim.geom, sim.params, sim.static)
        except Exception:  # noqa: BLE001 - only a warm-up: the snapshot itself raises what matters
            pass

    thread = threading.Thread(target=warm, name="jaxsph-snapshot-warm-up", daemon=True)
    thread.start()
    return thread


class RunWriter:
    """Incremental writer for one run directory (HDF5 and CSV streaming).

    ``snapshots`` full-state snapshots are spread over the ``n_out_expected``
    output records (plus the final state at ``close``); ``argv`` is the
    command line recorded in the provenance.
    """

    def __init__(self, out_dir, sim, config_toml: str | None = None, snapshots: int = 5,
                 n_out_expected: int | None = None, argv=None, resume: dict | None = None):
        os.makedirs(out_dir, exist_ok=True)
        preload_plots()  # matplotlib's import overlaps the run (the plots come at close)
        self._warm = _warm_snapshots(sim)  # so do the snapshot's compilation and scipy's import
        self.dir = out_dir
        self.sim = sim
        self.argv = argv
        self.closed = False
        self._config = None if config_toml is None else \
            config_toml + gauge_tables_toml(sim.gauge_specs, config_toml)
        self.scales = [gauge_units(gg.field) for gg in sim.gauges]
        self.snap_every = max(1, (n_out_expected or 1) // max(snapshots, 1)) if snapshots else None
        self.e0 = float(sim.initial_energy)
        self.last_snap_t = None
        self.n_written = 0
        self.n_snap = 0  # snapshot groups written (scheduled ones and the final states)
        self.n_sched = 0  # scheduled snapshots taken
        self.h5 = None
        self._pending = None
        if resume is not None:  # nothing on disk changes until the resumed run's first chunk
            self._pending = (resume["done"], resume["t_us"])
            self.n_written = resume["done"]
            return
        self._write_config()
        self.h5 = h5py.File(os.path.join(out_dir, "result.h5"), "w")
        self._create_h5()
        self.gcsv = open(os.path.join(out_dir, "gauges.csv"), "w")
        self.gcsv.write("time_us," + ",".join(f"{gg.name}_{sc[1]}" for gg, sc in zip(sim.gauges, self.scales)) + "\n")
        self.ecsv = open(os.path.join(out_dir, "energy.csv"), "w")
        eu = _ENERGY_UNIT[sim.static.dim]
        self.ecsv.write("time_us," + ",".join(f"{c}_{eu}" for c in ENERGY_COLUMNS + ("total", "balance_error"))
                        + ",balance_error_rel_1\n")
        self.h5.flush()

    def _write_config(self):
        if self._config is not None:
            with atomic_write(os.path.join(self.dir, "config.toml")) as f:
                f.write(self._config)

    def _open(self):
        """A resumed run's files, opened and cut back to the checkpoint (at its first chunk)."""
        if self._pending is not None:
            done, t_us = self._pending
            self._pending = None
            self._write_config()
            self._reopen(done, t_us)

    def _reopen(self, done, t_us):
        """Continue a run directory from a checkpoint after ``done`` outputs at
        ``t_us``: the time series and CSV files cut back to ``done`` records
        (a later checkpoint-less stretch is recomputed), snapshots after
        ``t_us`` and the end-of-run groups (damage, fragments) removed."""
        h = self.h5 = h5py.File(os.path.join(self.dir, "result.h5"), "a")
        self.t, self.e, self.m = h["time"], h["energy"], h["momentum"]
        self.g = {gg.name: h["gauges"][gg.name] for gg in self.sim.gauges}
        for ds in (self.t, self.e, self.m, *self.g.values()):
            ds.resize((done,) + ds.shape[1:])
        for grp in ("damage", "fragments"):
            if grp in h:
                del h[grp]
        self.snap = h["snapshots"]
        for k in list(self.snap):
            if float(self.snap[k].attrs["time_us"]) > t_us + 1e-9:
                del self.snap[k]
        times = [float(self.snap[k].attrs["time_us"]) for k in self.snap]
        self.n_snap = len(times)
        self.last_snap_t = max(times) if times else None
        self.n_written = done
        self.n_sched = done // self.snap_every if self.snap_every else 0
        if "error" in h.attrs:
            del h.attrs["error"]
        for name in ("gauges.csv", "energy.csv"):
            path = os.path.join(self.dir, name)
            with open(path) as f:
                lines = f.readlines()[: 1 + done]
            with open(path, "w") as f:
                f.writelines(lines)
        self.gcsv = open(os.path.join(self.dir, "gauges.csv"), "a")
        self.ecsv = open(os.path.join(self.dir, "energy.csv"), "a")
        h.flush()

    def _create_h5(self):
        """The resizable time series, the reference geometry and the snapshot group."""
        sim, h = self.sim, self.h5
        d = sim.static.dim
        h.attrs["jaxsph_version"] = __version__
        h.attrs["dim"] = d
        self.t = h.create_dataset("time", (0,), maxshape=(None,), dtype="f8")
        self.t.attrs["units"] = "us"
        grp = h.create_group("gauges")
        self.g = {}
        for gg, (_, unit) in zip(sim.gauges, self.scales):
            ds = grp.create_dataset(gg.name, (0,), maxshape=(None,), dtype="f8")
            ds.attrs["units"] = unit
            ds.attrs["field"] = gg.field
            ds.attrs["particles"] = np.asarray(gg.particles)
            self.g[gg.name] = ds
        nc = len(ENERGY_COLUMNS)
        self.e = h.create_dataset("energy", (0, nc), maxshape=(None, nc), dtype="f8")
        self.e.attrs["units"] = _ENERGY_UNIT[d]
        self.e.attrs["columns"] = ",".join(ENERGY_COLUMNS)
        self.m = h.create_dataset("momentum", (0, d), maxshape=(None, d), dtype="f8")
        self.m.attrs["units"] = "g*cm/us" + {1: " per cm^2", 2: " per cm", 3: ""}[d]
        n = sim.static.n
        body = np.zeros(n, np.int32)
        for k, (a, z, _) in enumerate(sim.static.body_slices):
            body[a:z] = k
        ref = h.create_group("reference")
        _datasets(ref, (("X", np.asarray(sim.geom.X, float), "cm"),
                        ("mass", np.asarray(sim.geom.mass, float)[:n], mass_unit(d)),
                        ("spacing", np.asarray(sim.geom.spacing[:n], float), "cm"),
                        ("body", body, "index"), ("index", np.arange(n, dtype=np.int32), "index")))
        ref["body"].attrs["names"] = ",".join(name for name, _, _ in sim.body_ranges())
        self.snap = h.create_group("snapshots")

    # ---- context manager ----

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self.closed:
            self._close_files(f"{exc_type.__name__}: {exc}" if exc_type is not None
                              else "run writer left without close()")
        return False  # never swallow the exception

    def _close_files(self, error):
        """Record ``error`` in ``result.h5`` and close the three files (once)."""
        if self.closed:
            return
        self.closed = True
        self._warm.join()
        if self.h5 is None:  # a resume that never ran a chunk: its files were not touched
            return
        try:
            self.h5.attrs["error"] = error or ""
        finally:
            self.h5.close()
            self.gcsv.close()
            self.ecsv.close()

    # ---- streaming ----

    @staticmethod
    def _grow(ds, k):
        ds.resize((ds.shape[0] + k,) + ds.shape[1:])

    def append(self, t, g, e, m, carry):
        """Append ``k`` records: times ``t [k]`` (µs), gauge readings
        ``g [k, Ng]`` and energies ``e [k, 6]`` (internal units), momentum
        ``m [k, dim]``; snapshot ``carry`` when one is due.  Flushes all files."""
        k = len(t)
        if k == 0:
            return
        self._open()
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
            tot = float(total_energy(e[row]))
            bal = tot - self.e0
            rel = bal / self.e0 if self.e0 else 0.0
            self.ecsv.write(f"{t[row]:.6f}," + ",".join(f"{x:.8g}" for x in e[row]) + f",{tot:.8g},{bal:.4g},{rel:.4g}\n")
        self.n_written += k
        if self.snap_every and (self.n_written // self.snap_every) > self.n_sched:
            self.n_sched = self.n_written // self.snap_every
            self.snapshot(carry)
        self.gcsv.flush()
        self.ecsv.flush()
        self.h5.flush()

    def snapshot(self, carry):
        """Group ``snapshots/NNNN`` of ``carry.state`` (output units): positions
        ``x [N, dim]`` (and ``x_xyz [N, 3]``, zero-padded, in 1-D/2-D),
        velocities ``v``, :data:`SNAPSHOT_FIELDS`, the Cauchy stress tensor
        ``stress [N, 3, 3]`` (GPa, tension positive, q included), ``damage_mean``
        (mean of a particle's bonds' D), ``fragment`` (id over intact bonds) and
        ``temperature`` where the state carries it; then rewrites ``result.xmf``
        (:mod:`.xdmf`)."""
        from ..damage.fragments import find_fragments

        self._open()
        self._warm.join()
        st = carry.state
        sim = self.sim
        n, d = sim.static.n, sim.static.dim
        name = f"{self.n_snap:04d}"
        if name in self.snap:  # a resumed run: never overwrite an earlier snapshot
            name = f"{max(int(k) for k in self.snap) + 1:04d}"
        grp = self.snap.create_group(name)
        grp.attrs["time_us"] = float(st.t)
        self.last_snap_t = float(st.t)
        x = (np.asarray(sim.geom.X) + np.asarray(st.u)).astype(float)  # (numpy: no compiled add)
        fields = [("x", x, "cm"), ("v", np.asarray(st.v) * 1e4, "m/s")]
        if d < 3:
            fields.append(("x_xyz", np.pad(x, ((0, 0), (0, 3 - d))), "cm"))
        values, sig_dd, sig_out = _snapshot_fields(st, sim.geom, sim.params, sim.static)
        for name in SNAPSHOT_FIELDS:
            sc, unit = gauge_units(name)
            fields.append((name, np.asarray(values[name]) * sc, unit))
        fields.append(("stress", _stress_tensor(sig_dd, sig_out, sim) * 100.0, "GPa"))
        mask = np.asarray(sim.geom.mask)[:n]
        D = bond_values(np.asarray(st.D), np.asarray(sim.geom.mask), "D")[:n]
        fields.append(("damage_mean", np.where(mask, D, 0.0).sum(1) / np.maximum(mask.sum(1), 1), "1"))
        fr = find_fragments(sim.geom.nbr, sim.geom.mask, st.D, sim.geom.ghost_src, sim.geom.mass, st.v, n_real=n)
        fields.append(("fragment", fr.labels.astype(np.int32), "index"))
        if "temperature" in st.history:
            fields.append(("temperature", np.asarray(st.history["temperature"], float), "K"))
        _datasets(grp, fields)
        self.n_snap += 1
        write_xdmf(self.h5)

    # ---- the end of the run ----

    def _write_damage(self, sim):
        """Bond damage and fragments of the final state into ``result.h5``;
        returns the :class:`~jaxsph.damage.fragments.Fragments`."""
        from ..damage.fragments import fragments_of, mott_curve
        from .plots import particle_damage_np

        st = sim.carry.state
        grp = self.h5.create_group("damage")
        grp.attrs["model"] = damage_model_name(sim)
        _datasets(grp, (("D", st.D, "1"), ("flag", st.flag, "1"), ("S", st.S, "cm"),
                        ("t_break", st.t_break, "us"), ("nbr", sim.geom.nbr, "index"),
                        ("mask", sim.geom.mask, "1"),
                        ("particle_damage", particle_damage_np(st.D, sim.geom.mask), "1")))
        fr = fragments_of(sim)
        fg = self.h5.create_group("fragments")
        _datasets(fg, (("labels", fr.labels, "index"), ("mass", fr.mass, mass_unit(sim.static.dim)),
                       ("count", fr.count, "1"),
                       ("velocity", fr.velocity * 1e4, "m/s")))
        mm, nn = mott_curve(fr.mass)
        ds = fg.create_dataset("mott", data=np.stack([mm, nn], 1))
        ds.attrs["columns"] = "mass,number_with_mass_ge"
        ds.attrs["units"] = f"{mass_unit(sim.static.dim)},1"
        return fr

    def close(self, res, error=None, extra=None):
        """Finish the run directory for the driver's ``Result`` ``res``: the
        final snapshot, damage and fragments, ``summary.json`` (with ``error``
        and ``extra`` entries), the plots.  A failure in the damage outputs or
        the plots is a warning: it never loses the rest."""
        sim = res.sim
        self._open()
        # the final state (the last good one after a failed check), unless it
        # is the last snapshot already
        if self.n_written and float(sim.carry.state.t) != self.last_snap_t:
            self.snapshot(sim.carry)
        fr, dmg = None, {"damage_model": "none"}
        if has_damage(sim):
            try:
                fr = self._write_damage(sim)
                dmg = damage_summary(sim, fr)
            except Exception as exc:  # noqa: BLE001 - never lose the rest of the output
                print(f"warning: damage outputs failed: {exc}", file=sys.stderr)
                dmg = {}
        post = {}
        if sim.post is not None:  # the problem's own measurements and plots
            try:
                post = sim.post(self.dir, res)
            except Exception as exc:  # noqa: BLE001 - never lose the rest of the output
                print(f"warning: problem outputs failed: {exc}", file=sys.stderr)
        extra = {**dmg, **sim.summary_extra, **post, **(extra or {})}
        self._close_files(error)
        write_summary(self.dir, res, error, extra, self.argv)
        try:
            plot_run(self.dir, res, fr)
        except Exception as exc:  # noqa: BLE001 - a plot must never lose results
            print(f"warning: plot failed: {exc}", file=sys.stderr)
