"""Convergence and continuity of a fracture model on Panov 1-D (issue #11 item 6).

For one damage model (the defaults plus ``--set KEY=VALUE`` settings) runs the
1-D Panov case at each spacing and prints one table:

- ``min``: the pull-back minimum of ``pmma_3`` (GPa, 0.05 µs running mean)
  over [arrival + 0.5, arrival + 2.9] µs, and ``t_min`` its time after arrival;
- ``reload``: the first time after the minimum (µs after arrival) at which
  the smoothed trace has risen half-way from the minimum to its maximum
  before arrival + 3.5 µs (the spall reload);
- ``rms_finer``: RMS difference (GPa) over the spall part
  [arrival + 1.5, arrival + 2.9] µs against the next finer spacing, the two
  traces aligned at their own 20 % arrival;
- ``S+0.1%``, ``S+5%``: RMS change of the same part when Σ is raised by
  0.1 % and 5 % (same spacing; continuity: the first should be well under a
  tenth of the second);
- ``dt/2``: RMS change of the same part when ``run.dt`` is halved;
- ``E``: the largest |energy balance| over the run, relative to the initial
  (kinetic) energy;
- ``spall``: where the target's bonds broke (D ≥ 1, bond midpoints, mm from
  the impact face: first–last), and the span of bonds with D > 0.01.

Runs are cached in ``--cache`` (npz per run), so a second table with other
columns reuses them::

    python benchmarks/fracture_convergence.py --set damage.model=cochran-banner \
        --spacings 0.1,0.05,0.025,0.0125 --sig-at 0.025,0.0125 --dt-at 0.0125 --plot fc.png

``--sig-at`` / ``--dt-at``: the spacings at which the Σ and Δt columns are
measured (``all``, or a comma list; empty = none).  1-D runs: seconds at
0.1 mm, about a minute at 0.0125 mm (one core).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxsph import api  # noqa: E402

PART = (1.5, 2.9)


def _value(v):
    try:
        return float(v)
    except ValueError:
        return {"true": True, "false": False}.get(v.lower(), v)


def run_case(spacing_mm, settings, sigma_factor=1.0, dt_factor=1.0, t_end=8.0, cache=None):
    """``dict(t, y, energy_rel, dt, spall, zone)`` for one run (cached)."""
    sig = 1.2
    kv = dict(settings)
    if "damage.spall_strength" in kv:
        sig = float(str(kv.pop("damage.spall_strength")).split()[0])
    key = json.dumps([spacing_mm, sorted(kv.items()), sig, sigma_factor, dt_factor, t_end], default=str)
    h = hashlib.sha1(key.encode()).hexdigest()[:16]
    path = os.path.join(cache, h + ".npz") if cache else None
    if path and os.path.exists(path):
        z = np.load(path, allow_pickle=True)
        return {k: z[k] for k in z.files}
    cfg = api.config_for("panov", dim=1)
    base = [("sph.spacing", f"{spacing_mm} mm"), ("run.output_dt", "0.002 us"), ("run.t_end", f"{t_end} us"),
            ("damage.spall_strength", f"{sig * sigma_factor!r} GPa")]
    for k, v in base + list(kv.items()):
        cfg = api.set_config(cfg, k, v)
    if dt_factor != 1.0:
        dt0 = api.build(cfg).dt
        cfg = api.set_config(cfg, "run.dt", f"{dt0 * dt_factor!r} us")
    r = api.simulate(cfg)
    sim = r.sim
    eb = np.asarray(r.energy_balance) / r.initial_energy
    st, g = sim.carry.state, sim.geom
    D = np.asarray(st.D)
    mask = np.asarray(g.mask)
    X = np.asarray(g.X)[:, 0]
    n = X.shape[0]
    Xe = np.concatenate([X, X[np.asarray(g.ghost_src)]]) if g.ghost_src.shape[0] else X
    mid = 0.5 * (X[:, None] + Xe[np.asarray(g.nbr)])
    sl = sim.meta["bodies"][1]["slice"]
    tgt = np.zeros(n, bool)
    tgt[sl[0]:sl[1]] = True
    tm = mask & tgt[:, None]
    br = mid[tm & (D >= 1.0)] * 10.0
    zn = mid[tm & (D > 0.01)] * 10.0
    out = dict(t=np.asarray(r.time), y=np.asarray(r.gauge_GPa("pmma_3")), energy_rel=eb, dt=sim.dt,
               spall=np.array([br.min(), br.max(), br.size // 2] if br.size else [np.nan, np.nan, 0]),
               zone=np.array([zn.min(), zn.max()] if zn.size else [np.nan, np.nan]),
               dmax_x=np.array(mid[tm][np.argmax(D[tm])] * 10.0), wall=np.array(r.wall_s))
    if path:
        os.makedirs(cache, exist_ok=True)
        np.savez(path, **out)
    return out


def arrival(t, y, frac=0.2):
    lev = frac * y.max()
    k = int(np.argmax(y >= lev))
    return float(t[k - 1] + (lev - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))


def features(t, y, smooth_us=0.05):
    """Pull-back minimum and reload of a trace smoothed by a ``smooth_us``
    running mean (the minimum over [arrival + 0.5, arrival + 2.9] µs; the
    reload time: first half-way rise from it to the maximum before arrival + 3.5 µs)."""
    ta = arrival(t, y)
    nb = max(1, int(round(smooth_us / (t[1] - t[0]))))
    ys = np.convolve(y, np.ones(nb) / nb, mode="same")
    sel = (t >= ta + 0.5) & (t <= ta + 2.9)
    k = np.argmax(np.where(sel, -ys, -np.inf))
    ymin, tmin = float(ys[k]), float(t[k])
    after = (t >= tmin) & (t <= ta + 3.5)
    ymax = float(ys[after].max())
    half = ymin + 0.5 * (ymax - ymin)
    j = int(np.argmax(after & (ys >= half)))
    return dict(ta=ta, ymin=ymin, tmin=tmin - ta, reload=float(t[j]) - ta, ymax=ymax)


def part_rms(t, y, t2, y2, align=True):
    """RMS of ``y2 - y`` over the spall part of ``(t, y)``; ``y2`` aligned at its own arrival."""
    ta = arrival(t, y)
    sh = arrival(t2, y2) - ta if align else 0.0
    sel = (t >= ta + PART[0]) & (t <= ta + PART[1])
    d = np.interp(t[sel] + sh, t2, y2) - y[sel]
    return float(np.sqrt(np.mean(d**2)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config setting of every run")
    ap.add_argument("--spacings", default="0.1,0.05,0.025,0.0125", help="spacings (mm), coarse to fine")
    ap.add_argument("--sig-at", default="all", help="spacings for the Σ columns (all, or a list, or '')")
    ap.add_argument("--dt-at", default="all", help="spacings for the Δt/2 column (all, or a list, or '')")
    ap.add_argument("--t-end", type=float, default=8.0, help="run end time (µs)")
    ap.add_argument("--cache", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", "fc_cache"))
    ap.add_argument("--plot", default=None, help="PNG of the traces overlaid (aligned at arrival)")
    ap.add_argument("--json", default=None, help="write the table as JSON")
    ap.add_argument("--label", default=None, help="name of the model in the table")
    a = ap.parse_args(argv)
    settings = []
    for kv in a.set:
        k, v = kv.split("=", 1)
        settings.append((k, _value(v)))
    sp = [float(s) for s in a.spacings.split(",")]

    def pick(spec):
        if spec == "all":
            return set(sp)
        return {float(s) for s in spec.split(",") if s}

    sig_at, dt_at = pick(a.sig_at), pick(a.dt_at)
    runs = {s: run_case(s, settings, t_end=a.t_end, cache=a.cache) for s in sp}
    rows = []
    for i, s in enumerate(sp):
        r = runs[s]
        t, y = r["t"], r["y"]
        f = features(t, y)
        row = dict(spacing=s, **f, E=float(np.max(np.abs(r["energy_rel"]))), E_end=float(r["energy_rel"][-1]),
                   spall=[float(x) for x in r["spall"]], zone=[float(x) for x in r["zone"]], wall=float(r["wall"]),
                   dt=float(r["dt"]))
        if i + 1 < len(sp):
            r2 = runs[sp[i + 1]]
            row["rms_finer"] = part_rms(t, y, r2["t"], r2["y"])
        if s in sig_at:
            for eps in (1e-3, 5e-2):
                rs = run_case(s, settings, sigma_factor=1 + eps, t_end=a.t_end, cache=a.cache)
                row[f"sig{eps:g}"] = part_rms(t, y, rs["t"], rs["y"], align=False)
        if s in dt_at:
            rd = run_case(s, settings, dt_factor=0.5, t_end=a.t_end, cache=a.cache)
            row["dt2"] = part_rms(t, y, rd["t"], rd["y"], align=False)
        rows.append(row)

    label = a.label or (" ".join(a.set) or "default")
    print(f"Panov 1-D, pmma_3, model: {label}; spall part [arr+{PART[0]}, arr+{PART[1]}] us; GPa, us after arrival")
    hdr = (f"{'dx mm':>7} {'arr':>6} {'min':>7} {'t_min':>6} {'reload':>6} {'rms_finer':>9} {'S+0.1%':>8} {'S+5%':>8}"
           f" {'dt/2':>8} {'|E|max':>8} {'spall (broken) mm':>19} {'D>0.01 mm':>13} {'wall s':>6}")
    print(hdr)
    fmt = lambda row, k: f"{row[k]:.4f}" if k in row else "-"  # noqa: E731
    for row in rows:
        s0, s1, nb = row["spall"]
        sp_txt = f"{s0:.2f}-{s1:.2f} ({int(nb)})" if nb else "none"
        z0, z1 = row["zone"]
        print(f"{row['spacing']:>7g} {row['ta']:>6.3f} {row['ymin']:>7.4f} {row['tmin']:>6.3f} {row['reload']:>6.3f}"
              f" {fmt(row, 'rms_finer'):>9} {fmt(row, 'sig0.001'):>8} {fmt(row, 'sig0.05'):>8} {fmt(row, 'dt2'):>8}"
              f" {100 * row['E']:>7.3f}% {sp_txt:>19} {z0:>6.2f}-{z1:<6.2f} {row['wall']:>6.1f}")
    sys.stdout.flush()
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(dict(label=label, settings=a.set, rows=rows), fh, indent=1)
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
        for s in sp:
            t, y = runs[s]["t"], runs[s]["y"]
            ta = arrival(t, y)
            for k in range(2):
                ax[k].plot(t - ta, y, lw=1, label=f"{s} mm")
        ax[0].set_xlim(-0.5, 6)
        ax[1].set_xlim(0.5, 3.2)
        lo = min(features(runs[s]["t"], runs[s]["y"])["ymin"] for s in sp)
        ax[1].set_ylim(lo - 0.05, 1.1)
        for k in range(2):
            ax[k].axvspan(*PART, color="0.9")
            ax[k].set_xlabel("t - arrival (us)")
            ax[k].set_ylabel("pmma_3 (GPa)")
            ax[k].legend()
        fig.suptitle(label, fontsize=9)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=90)


if __name__ == "__main__":
    main()
