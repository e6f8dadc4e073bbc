"""Command line: ``jaxsph run|plot|fit|problems|materials|show|point``.

    jaxsph run PROBLEM [--dim 1|2|3] [--damage none] [--set KEY=VALUE]... --out DIR [--force]
    jaxsph run CONFIG.toml --out DIR
    jaxsph plot DIR [--field damage] [--time T] [--animate]   # particle snapshots of result.h5
    jaxsph fit --trace CSV --out DIR [...]  # calibration/fit_spall.py (same options)
    jaxsph --version
    jaxsph problems
    jaxsph materials                      # the material database (materials/data/*.toml)
    jaxsph show PROBLEM [--dim N] [--set ...]
    jaxsph show MATERIAL [--eos MODEL] [--strength MODEL] [--fracture LAW]   # one set's values, units, sources

Errors in the input or a failed run check print one line (``error: ...``)
and exit with status 2 (input) or 3 (run stopped; outputs so far are kept).
``main`` enables JAX's float64 for the run (float64 is the default
``run.dtype``; a float32 config runs in float32).
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def _version():
    """The installed package's version (package metadata), else ``jaxsph.__version__``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxsph")
    except PackageNotFoundError:  # run from a source tree that is not installed
        from . import __version__

        return __version__


def _parser():
    p = argparse.ArgumentParser(prog="jaxsph", description="Differentiable TL-SPH for metals under shock")
    p.add_argument("--version", action="version", version=f"jaxsph {_version()}")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a problem or a config file")
    r.add_argument("target", help="problem name (see `jaxsph problems`) or CONFIG.toml")
    r.add_argument("--dim", type=int, choices=(1, 2, 3),
                   help="spatial dimension, run.dim (default: the problem's, 1 for panov, 2 for ring, 3 for taylor)")
    r.add_argument("--damage", metavar="LAW",
                   help="damage growth law, damage.model: none, cochran-banner, cochran-banner-nonlocal, linear, ... "
                        "(default: the damaged body's material's, cochran-banner-nonlocal for copper in panov, "
                        "cochran-banner for the ring; `jaxsph show PROBLEM` lists the choices)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key, repeatable, e.g. --set flyer.velocity='300 m/s' "
                        "(default: none; keys and units: `jaxsph show PROBLEM`)")
    r.add_argument("--out", help="output directory (required, except with --resume)")
    r.add_argument("--force", action="store_true", help="overwrite a non-empty --out, removing its earlier outputs "
                   "(default: refuse)")
    r.add_argument("--no-progress", action="store_true", help="no run-log lines on stderr (default: one per chunk; "
                   "DIR/run.log has them either way)")
    r.add_argument("--dry-run", action="store_true", help="print the size estimate (particles, bonds, memory, steps) "
                   "and exit without running")
    r.add_argument("--resume", action="store_true", help="continue the run in DIR (the target) from its checkpoint; "
                   "--set run.t_end=... extends it")
    r.add_argument("--devices", type=int, default=None, metavar="N",
                   help="shard the particles over N devices (jaxsph.parallel; on CPU, N host devices are made; "
                        "default: one device)")
    r.add_argument("--processes", type=int, default=None, metavar="P",
                   help="run as P processes on this machine (jax.distributed; --devices N spans all of them, "
                        "N/P per process; process 0 writes DIR); on several machines set JAXSPH_COORDINATOR, "
                        "JAXSPH_NUM_PROCESSES and JAXSPH_PROCESS_ID instead (default: one process)")
    sub.add_parser("problems", help="list problems")
    sub.add_parser("materials", help="list the material database")
    s = sub.add_parser("show", help="print a problem's full config as TOML, or a material's values")
    s.add_argument("target", help="problem name, CONFIG.toml or material (see `jaxsph materials`)")
    s.add_argument("--dim", type=int, choices=(1, 2, 3), help="problem: run.dim (default: the problem's)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="problem: override one config key, repeatable (default: none)")
    s.add_argument("--eos", help="material: the EOS set to show (default: the file's default)")
    s.add_argument("--strength", help="material: the strength set to show (default: the file's default)")
    s.add_argument("--fracture", help="material: the fracture law whose table to show (default: the file's default)")
    pt = sub.add_parser("point", help="drive one material along a strain path (no SPH): flow curve CSV and plot")
    pt.add_argument("material", help="library name (see `jaxsph materials`)")
    pt.add_argument("--path", default="uniaxial-stress", choices=("uniaxial-strain", "uniaxial-stress", "pure-shear"),
                    help="strain path (default: uniaxial-stress)")
    pt.add_argument("--rate", default="-1e3 1/s", help="strain rate with its unit; < 0 compresses (default: -1e3 1/s)")
    pt.add_argument("--strain", type=float, default=0.3, help="final logarithmic strain magnitude (default: 0.3)")
    pt.add_argument("--T0", help="initial temperature, e.g. '500 K' (default: the material's T0)")
    pt.add_argument("--isothermal", action="store_true", help="hold the temperature at T0 (default: adiabatic)")
    pt.add_argument("--steps", type=int, default=400, help="time steps (default: 400)")
    pt.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a material value in its documented unit, e.g. --set jc_A=100")
    pt.add_argument("--out", required=True, help="output directory (point.csv, point.png)")
    pt.add_argument("--force", action="store_true", help="overwrite existing point.csv/point.png in --out")
    pl = sub.add_parser("plot", help="draw particle snapshots of a run directory (result.h5), or an animation")
    pl.add_argument("dir", help="run directory (holds result.h5)")
    pl.add_argument("--field", default="damage",
                    help="colour by this snapshot field: damage, damage_mean, pressure, stress_xx, density, eps_p, "
                         "fragment, body, velocity (magnitude), velocity_x|y|z, temperature (default: damage)")
    pl.add_argument("--time", type=float, default=None,
                    help="time in µs: the snapshot nearest to it (default: the last snapshot)")
    pl.add_argument("--animate", action="store_true",
                    help="an animated GIF of every snapshot instead of one picture (default: one PNG)")
    pl.add_argument("--out", default=None,
                    help="output file (default: DIR/snapshot_FIELD_NNNN.png, or DIR/snapshots_FIELD.gif)")
    f = sub.add_parser("fit", help="calibrate Σ, D_crit and a time shift to a gauge trace "
                                   "(calibration/fit_spall.py; `jaxsph fit --help` for its options)",
                       add_help=False)
    f.add_argument("args", nargs=argparse.REMAINDER, help="the options of python -m calibration.fit_spall")
    return p


def _plot(args):
    """``jaxsph plot``: one snapshot picture or an animation (:mod:`.output.snapshots`)."""
    from .output.snapshots import animate, plot_snapshot

    import math

    if args.time is not None and not math.isfinite(args.time):
        from .config import ConfigError

        raise ConfigError(f"--time {args.time}: not a finite number (µs)")
    if args.animate:
        if args.time is not None:
            from .config import ConfigError

            raise ConfigError("--time picks one snapshot; --animate draws them all: give one of them")
        path = animate(args.dir, args.field, out=args.out)
    else:
        path = plot_snapshot(args.dir, args.field, time=args.time, out=args.out)
    print(f"wrote {path}")


def _point(args):
    """``jaxsph point``: the material-point driver to ``DIR/point.csv`` and ``DIR/point.png``."""
    from .config import ConfigError, parse_set
    from .materials.driver import drive_si
    from .materials.library import LIBRARY
    from .output.writer import make_writable_dir

    if args.material not in LIBRARY:
        raise ConfigError(f"unknown material {args.material!r}; materials: {', '.join(LIBRARY)}")
    over = {}
    for item in args.set:
        k, v = parse_set(item)
        if k not in LIBRARY[args.material]:
            raise ConfigError(f"--set {k}: not a key of {args.material} (see `jaxsph show {args.material}`)")
        over[k] = v
    csv, png = os.path.join(args.out, "point.csv"), os.path.join(args.out, "point.png")
    if not args.force and (os.path.exists(csv) or os.path.exists(png)):
        raise ConfigError(f"{args.out} already holds point.csv/point.png; use --force to overwrite")
    try:
        make_writable_dir(args.out)
    except OSError as e:
        raise ConfigError(f"--out {args.out!r}: cannot write there ({e.strerror})") from None
    r = drive_si(args.material, args.path, args.rate, args.strain, T0=args.T0, isothermal=args.isothermal,
                 steps=args.steps, overrides=over)
    import numpy as np

    cols = ["t_us", "strain", "sxx_MPa", "syy_MPa", "sxy_MPa", "seq_MPa", "p_MPa", "eps_p", "T_K", "E_MPa", "J"]
    np.savetxt(csv, np.column_stack([r[c] for c in cols]), delimiter=",", header=",".join(cols), comments="")
    from .output.plots import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(np.abs(r["strain"]), r["seq_MPa"])
    ax.set_xlabel("|logarithmic strain|" if args.path != "pure-shear" else "shear strain γ")
    ax.set_ylabel("von Mises stress (MPa)")
    ax.set_title(f"{args.material}, {args.path}, {args.rate}", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    T = r["T_K"][-1]
    print(f"done: {args.material} {args.path} to strain {r['strain'][-1]:.3g}: von Mises {r['seq_MPa'][-1]:.1f} MPa, "
          f"eps_p {r['eps_p'][-1]:.3g}" + ("" if np.isnan(T) else f", T {T:.1f} K") + f"; wrote {args.out}/")


def _list_materials():
    """One line per library entry: name, default models, the file's sets, variants, title."""
    from .materials.library import LIBRARY

    for name, e in LIBRARY.items():
        sets = "; ".join(f"{kind}: {', '.join(e.sets[kind])}" for kind in ("eos", "strength"))
        if e.variant is None:
            tags = [n for n, v in LIBRARY.items() if v.file == e.file and v.variant is not None]
            var = f"variants: {', '.join(tags)}" if tags else "variants: none"
        else:
            var = f"variant of {e.file}"
        print(f"{name:26s} eos={e['eos']:10s} strength={e['strength']:16s} [{sets}] [{var}]  {e.title}")


def _show_material(name, eos=None, strength=None, fracture=None):
    """The values of one set of ``name`` (only the keys of the chosen EOS,
    strength and thermal block, and of its fracture law), each with its unit
    and source."""
    from .config import ConfigError
    from .materials.library import EOS_MODELS, LIBRARY, STRENGTH_MODELS, THERMAL_KEYS, material_keys
    from .registry import DAMAGE_SCHEMA

    e, keys = LIBRARY[name], material_keys()
    chosen = {"eos": eos or e["eos"], "strength": strength or e["strength"]}
    for kind, model in chosen.items():
        if model not in e.sets[kind]:
            raise ConfigError(f"material {name!r} has no {kind} set {model!r}; its sets: {', '.join(e.sets[kind])}")
    src = e.sources

    def lines(ks):
        out = []
        for k in ks:
            unit, _, doc = keys[k]
            out.append(f"  {k:16s} = {e[k]!s:12s} {unit:10s} # {doc}")
        for s_ in dict.fromkeys(src.get(k, "library default") for k in ks):
            which = [k for k in ks if src.get(k, "library default") == s_]
            label = "source" if len(which) == len(ks) else f"source of {', '.join(which)}"
            out.append(f"  {label}: {s_}")
        return out

    print(f"{name}: {e.title}" + (f" (variant of {e.file})" if e.variant else ""))
    if e.note:
        print(f"note: {e.note}")
    print(f"eos = {chosen['eos']} (sets: {', '.join(e.sets['eos'])}); "
          f"strength = {chosen['strength']} (sets: {', '.join(e.sets['strength'])})")
    print("\n".join(lines(["rho0"])))
    for kind, table in (("eos", EOS_MODELS), ("strength", STRENGTH_MODELS)):
        ks = list(table[chosen[kind]].PARAMS)
        print(f"[{kind}.{chosen[kind]}]" + ("" if ks else "  (no parameters)"))
        if ks:
            print("\n".join(lines(ks)))
        else:
            print(f"  source: {e.set_sources[f'{kind}.{chosen[kind]}']}")
    if float(e["cp"]) > 0:
        print("[thermal]")
        print("\n".join(lines(list(THERMAL_KEYS))))
    else:
        print("[thermal]  none (cp = 0: temperature is not particle state)")
    law = fracture or e.fracture_law
    if law is None:
        print("[fracture]  none (a run's damage.* keys take the schema's defaults)")
        return
    if law not in e.fracture:
        raise ConfigError(f"material {name!r} has no fracture table {law!r}; its tables: "
                          f"{', '.join(e.fracture) or 'none'}")
    print(f"[fracture.{law}]  (the damage.* defaults of a run with damage.model = {law}; "
          f"tables: {', '.join(e.fracture)}; default: {e.fracture_law})")
    for k, v in e.fracture[law].items():
        key = DAMAGE_SCHEMA[f"damage.{k}"]
        print(f"  {k:16s} = {v!s:12s} {key.unit:10s} # {key.doc}")
    for s_ in dict.fromkeys(e.fracture_sources[law].values()):
        which = [k for k, x in e.fracture_sources[law].items() if x == s_]
        label = "source" if len(which) == len(e.fracture[law]) else f"source of {', '.join(which)}"
        print(f"  {label}: {s_}")


def _config(target, dim, sets, damage=None):
    from . import api, config as C

    if target.endswith(".toml") or os.path.isfile(target):
        cfg = api.load_config(target)
    else:
        cfg = api.config_for(target)
    if dim is not None:
        cfg = api.set_config(cfg, "run.dim", dim)
    if damage is not None:
        cfg = api.set_config(cfg, "damage.model", damage)
    for item in sets:
        path, v = C.parse_set(item)
        cfg = api.set_config(cfg, path, v)
    api.resolve_config(cfg)  # validate now: errors before any work
    return cfg


def _run(args, argv):
    """``jaxsph run``: the config, then --dry-run / --resume / a new run.
    SIGTERM before the chunk loop is a ``KeyboardInterrupt`` (exit 130);
    inside it the driver stops at the chunk boundary."""
    import signal

    from . import api
    from .config import ConfigError

    def _term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    try:
        return _run_inner(args, argv)
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_inner(args, argv):
    from . import api
    from .config import ConfigError

    kw = dict(progress=not args.no_progress, argv=["jaxsph"] + list(argv), handle_signals=True)
    if args.devices is not None:
        if args.devices < 1:
            raise ConfigError(f"--devices {args.devices}: at least 1")
        kw["devices"] = args.devices
    if args.resume:
        if args.out not in (None, args.target):
            raise ConfigError("--resume continues the run in its own directory (the target); drop --out")
        if args.dim is not None or args.damage is not None:
            raise ConfigError("--resume takes its config from DIR/config.toml; only --set run.t_end=... may change")
        from .config import parse_set

        args.out = args.target
        return api.resume(args.target, [parse_set(x) for x in args.set], **kw)
    cfg = _config(args.target, args.dim, args.set, args.damage)
    if args.dry_run:
        print("\n".join(api.estimate(cfg).lines()))
        return None
    if args.out is None:
        raise ConfigError("--out DIR is required (the run directory)")
    return api.simulate(cfg, out=args.out, force=args.force, **kw)


def _launch(args, argv):
    """``--processes P``: P copies of this command (less the option) joined
    by jax.distributed on this machine; the exit status is the worst of them."""
    import socket
    import subprocess

    if args.cmd != "run" or args.processes < 1:
        print("error: --processes P (P >= 1) goes with `jaxsph run`", file=sys.stderr)
        return 2
    devices = args.devices or args.processes
    if devices % args.processes:
        print(f"error: --devices {devices} is not a multiple of --processes {args.processes}", file=sys.stderr)
        return 2
    rest, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--processes":
            skip = True
        elif not a.startswith("--processes="):
            rest.append(a)
    if args.devices is None:
        rest += ["--devices", str(devices)]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    procs = []
    for i in range(args.processes):
        env = dict(os.environ, JAXSPH_COORDINATOR=f"127.0.0.1:{port}", JAXSPH_NUM_PROCESSES=str(args.processes),
                   JAXSPH_PROCESS_ID=str(i))
        env["XLA_FLAGS"] = without_device_count(env.get("XLA_FLAGS", ""))
        quiet = {} if i == 0 else {"stdout": subprocess.DEVNULL}
        cmd = [sys.executable, "-c", "import sys; from jaxsph.cli import main; sys.exit(main())"] + rest
        procs.append(subprocess.Popen(cmd, env=env, **quiet))
    codes = [p.wait() for p in procs]
    return max(codes, key=abs)


def without_device_count(flags):
    """``XLA_FLAGS`` less any ``--xla_force_host_platform_device_count``: each
    process of a multi-process run sets its own device count
    (``jax_num_cpu_devices``); the other flags pass through."""
    return " ".join(f for f in flags.split() if not f.startswith("--xla_force_host_platform_device_count"))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["fit"]:  # every option is fit_spall's own (its parser prints their help)
        from calibration import fit_spall

        return fit_spall.main(list(argv[1:]), prog="jaxsph fit")
    args = _parser().parse_args(argv)
    if getattr(args, "processes", None) is not None:
        return _launch(args, argv)
    if os.environ.get("JAXSPH_COORDINATOR"):  # one process of several (before JAX's backend starts)
        from .parallel import initialize

        n = int(os.environ.get("JAXSPH_NUM_PROCESSES", "1"))
        initialize(local_devices=max(1, (getattr(args, "devices", None) or n) // n))
    elif getattr(args, "devices", None):
        from .parallel import set_host_devices

        set_host_devices(args.devices)  # before JAX's backend starts (CPU host devices)
    from . import api
    from .config import ConfigError
    from .time.driver import Interrupted, SimulationError
    from .problems import PROBLEMS
    from .precision import PrecisionError

    try:
        if args.cmd == "plot":
            _plot(args)
            return 0
        if args.cmd == "problems":
            for name, mod in PROBLEMS.items():
                print(f"{name:10s} {mod.DESCRIPTION}")
            return 0
        if args.cmd == "point":
            _point(args)
            return 0
        if args.cmd == "materials":
            _list_materials()
            return 0
        if args.cmd == "show":
            from .materials.library import LIBRARY

            if args.target in LIBRARY and args.target not in PROBLEMS:
                _show_material(args.target, args.eos, args.strength, args.fracture)
                return 0
            if not args.target.endswith(".toml") and args.target not in PROBLEMS:
                raise ConfigError(f"unknown problem or material {args.target!r}; problems: {', '.join(PROBLEMS)}; "
                                  f"materials: {', '.join(LIBRARY)}")
            if args.eos or args.strength or args.fracture:
                raise ConfigError("--eos/--strength choose a material's set (--fracture its fracture table); "
                                  "for a problem use --set materials.NAME.eos=... or --set damage.model=...")
            print(api.config_toml(_config(args.target, args.dim, args.set)), end="")
            return 0
        res = _run(args, argv)
        if res is None:
            return 0
    except (ConfigError, ValueError, PrecisionError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"error: run stopped: {e} (outputs so far kept in {args.out})", file=sys.stderr)
        return 3
    except Interrupted as e:
        print(f"error: {e}; outputs, summary and checkpoint in {args.out}; continue with "
              f"`jaxsph run {args.out} --resume`", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("error: interrupted before the run started; nothing written", file=sys.stderr)
        return 130
    with open(os.path.join(args.out, "summary.json")) as f:
        summ = json.load(f)
    if "gauges" not in summ:  # updated-Lagrangian problems (detonation-1d, tnt-cube)
        keys = [k for k in summ if k.startswith(("front_speed", "peak_pressure", "lighting", "wall_velocity_m_s",
                                                 "fracture_time", "n_fragments")) and summ[k] is not None]
        print(f"done: {res.steps} steps of {res.sim.dt:.4g} us in {res.wall_s:.1f} s; "
              + ", ".join(f"{k} {summ[k]:.4g}" for k in keys) + f"; wrote {args.out}/")
        return 0
    print(f"done: {res.steps} steps of {res.sim.dt:.4g} us in {res.wall_s:.1f} s; {_headline(summ)}; "
          f"wrote {args.out}/")
    return 0


def _headline(summ: dict) -> str:
    """The end-of-run line's findings: the problem's ``headline(summary)``
    where it has one, else every gauge's peak in its unit."""
    from .problems import PROBLEMS

    fn = getattr(PROBLEMS.get(summ.get("problem")), "headline", None)
    text = fn(summ) if fn is not None else ""
    if not text:
        peaks = [f"{k} {val:.4g} {u.removeprefix('peak_')}" for k, v in summ["gauges"].items()
                 for u, val in v.items() if val is not None]
        text = "peaks: " + (", ".join(peaks) if peaks else "no gauges")
    return text


if __name__ == "__main__":
    sys.exit(main())
