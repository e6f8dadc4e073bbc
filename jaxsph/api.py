"""The Python API.

::

    import jaxsph
    cfg = jaxsph.config_for("panov", dim=1)            # nested dict, documented units
    cfg = jaxsph.set_config(cfg, "flyer.velocity", "300 m/s")
    res = jaxsph.simulate(cfg, out="runs/panov")        # or out=None: nothing written
    t, s = res.time, res.gauge_GPa("pmma_3")             # µs, GPa (compression +)

``build(cfg)`` returns the :class:`~jaxsph.builder.Simulation` (state,
params, geometry, static config as equinox modules) for lower-level use:
``jaxsph.run(sim, t_end, output_dt)``.
"""

from __future__ import annotations

import contextlib
import math
import os

from . import config as C
from . import registry
from .precision import require_float64
from .files import LOCK_NAME, RunLock
from .output import checkpoint as ckpt
from .output.writer import RunWriter, make_writable_dir
from .time.driver import Result, run
from .problems import get as get_problem

__all__ = ["config_for", "set_config", "resolve_config", "damage_section", "build", "simulate", "resume", "estimate",
           "load_config", "config_toml", "check_out", "owned"]


def config_for(problem: str = "panov", **sets) -> dict:
    """Default config of ``problem``; keyword ``a__b=value`` or ``dim=`` overrides.

    It holds no fracture key (:data:`jaxsph.registry.FRACTURE_KEYS`): those
    come from the damaged body's material when the config is resolved
    (:func:`damage_section`), so a ``damage.*`` key in a config is one that
    was set."""
    mod = get_problem(problem)
    cfg = C.defaults({k: v for k, v in mod.SCHEMA.items() if k not in registry.FRACTURE_KEYS})
    cfg["problem"] = problem
    for k, v in sets.items():
        path = "run.dim" if k == "dim" else k.replace("__", ".")
        cfg = set_config(cfg, path, v)
    return cfg


def _schema(cfg):
    return get_problem(cfg.get("problem", "panov")).SCHEMA


def set_config(cfg: dict, path: str, value) -> dict:
    """Copy of ``cfg`` with ``path`` set (unknown keys are an error)."""
    prob = cfg.get("problem", "panov")
    body = {k: v for k, v in cfg.items() if k != "problem"}
    out = C.set_value(body, _schema(cfg), path, value)
    out["problem"] = prob
    return out


def damage_section(cfg: dict):
    """``(values, origins)`` of ``cfg``'s damage section: the keys its law
    reads, in documented units, each defaulting to the damaged body's
    material (the problem's ``fracture_material``) and then to the schema
    (:func:`jaxsph.registry.damage_section`); ``({}, {})`` for a problem
    without damage."""
    from .materials.library import LIBRARY

    schema = _schema(cfg)
    if "damage.model" not in schema:
        return {}, {}
    flat = C.flatten({k: v for k, v in cfg.items() if k != "problem"})
    name = get_problem(cfg.get("problem", "panov")).fracture_material(flat)
    return registry.damage_section(flat, name, LIBRARY.get(name), schema)


def _with_damage(cfg: dict) -> dict:
    """``cfg`` flattened, its fracture keys replaced by its damage section."""
    flat = C.flatten({k: v for k, v in cfg.items() if k != "problem"})
    values, _ = damage_section(cfg)
    return {**{k: v for k, v in flat.items() if k not in registry.FRACTURE_KEYS}, **values}


def resolve_config(cfg: dict) -> dict:
    """Validate and convert to internal units (flat dict); the damage
    section as :func:`damage_section` gives it (the keys its law does not
    read at their schema defaults)."""
    return C.resolve(_with_damage(cfg), _schema(cfg))


def config_toml(cfg: dict) -> str:
    """The full config as TOML (defaults included), units in comments; of
    each material only the keys its chosen EOS and strength model use; of
    the damage section only the keys its law reads, each with where its
    value came from (the config, the material's ``[fracture.<law>]`` table
    or the schema)."""
    schema = _schema(cfg)
    values, origins = damage_section(cfg)
    flat = C.flatten(C.defaults({k: v for k, v in schema.items() if k not in registry.FRACTURE_KEYS}))
    flat.update(_with_damage(cfg))
    order = {k: i for i, k in enumerate(schema)}
    flat = dict(sorted(flat.items(), key=lambda kv: order.get(kv[0], len(order))))  # the schema's order, gauges last
    nested = C._nest(_chosen_material_keys(flat))
    notes = {k: o for k, o in origins.items() if k in registry.FRACTURE_KEYS}
    return f'problem = "{cfg.get("problem", "panov")}"\n\n' + C.to_toml(nested, schema, notes)


def _chosen_material_keys(flat: dict) -> dict:
    """``flat`` without the material keys that the chosen models of each
    material do not use (every key stays accepted on input; the omitted ones
    keep their library defaults, which the chosen models never read)."""
    from .materials.library import model_keys

    def kept(path):
        parts = path.split(".")
        if len(parts) != 3 or parts[0] != "materials":
            return True
        head = f"materials.{parts[1]}"
        return parts[2] in model_keys(flat.get(f"{head}.eos"), flat.get(f"{head}.strength"))

    return {p: v for p, v in flat.items() if kept(p)}


def build(cfg: dict):
    """Build the simulation described by ``cfg``.

    A float64 config (``run.dtype``, the default) enables JAX's float64
    (``jax_enable_x64``, process-wide) here, or raises
    :class:`~jaxsph.precision.PrecisionError` if it cannot; a float32 config
    leaves the flag alone."""
    res = resolve_config(cfg)
    if res["run.dtype"] == "float64":
        require_float64(f"run.dtype = float64 ({cfg.get('problem', 'panov')})")
    sim = get_problem(cfg.get("problem", "panov")).build(res)
    sim.meta["problem"] = cfg.get("problem", "panov")
    sim.meta["resolved"] = res
    if "damage.model" in res:
        sim.meta["damage_model"] = res["damage.model"]
    return sim


# every file a run may write; --force / force=True removes these (and *.xdmf) from a
# run directory before the new run, so none of an earlier run's outputs is left
# beside the new ones (e.g. damage.png when the new run has no damage)
OUTPUT_FILES = ("config.toml", "result.h5", "gauges.csv", "gauges.png", "energy.csv", "summary.json", "damage.png",
                "fragments.png", "profile.png", "run.log", "checkpoint.npz", "checkpoint.npz.tmp", "history.csv",
                "pressure.png", "front.png")


def check_out(out: str, force: bool = False, *, resume: bool = False):
    """Refuse (one-line :class:`ConfigError`) an ``out`` that cannot hold
    the run: not a directory, not writable, or (without ``force``) not
    empty.  Creates it; writes nothing else.  Called before any work (the
    run holds the directory's :class:`~jaxsph.files.RunLock` by then)."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise C.ConfigError(f"output directory {out!r} is a file")
    if not resume and os.path.isdir(out) and not force and [n for n in os.listdir(out) if n != LOCK_NAME]:
        raise C.ConfigError(f"output directory {out!r} exists and is not empty "
                            "(use force=True (CLI: --force) to overwrite)")
    try:
        make_writable_dir(out)
    except OSError as e:
        raise C.ConfigError(f"output directory {out!r}: cannot write there ({e.strerror})") from None


_HELD: dict = {}  # realpath -> [RunLock, depth]: the run directories this process owns


@contextlib.contextmanager
def owned(out: str, argv=None):
    """Hold ``out``'s :class:`~jaxsph.files.RunLock` for the block (created
    if needed; re-entrant within this process: :func:`resume` takes it before
    it reads the checkpoint, :func:`simulate` inside it keeps it).  Another
    process's run in ``out`` is refused with one line naming it."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise C.ConfigError(f"output directory {out!r} is a file")
    key = os.path.realpath(out)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield _HELD[key][0]
        finally:
            _HELD[key][1] -= 1
        return
    lock = RunLock(out, command=" ".join(argv) if argv else "the Python API").acquire()
    _HELD[key] = [lock, 1]
    try:
        yield lock
    finally:
        del _HELD[key]
        lock.release()


def clear_out(out: str):
    """Remove an earlier run's outputs (:data:`OUTPUT_FILES`, ``*.xdmf``) from ``out``."""
    for name in os.listdir(out):
        if name in OUTPUT_FILES or name.endswith(".xdmf"):
            path = os.path.join(out, name)
            if os.path.isfile(path):
                os.remove(path)


def estimate(cfg: dict):
    """The size of ``cfg``'s run (:class:`jaxsph.estimate.Estimate`) without
    building it; validates the config and its time keys first."""
    from . import estimate as E

    res = resolve_config(cfg)
    E.check_times(res)
    E.check_physics(res, _schema(cfg))
    return E.estimate(cfg.get("problem", "panov"), res)


def simulate(cfg: dict, out: str | None = None, *, progress: bool = False, force: bool = False,
             argv=None, sim=None, warn=None, handle_signals: bool = False, devices=None, _resume=None) -> Result:
    """Build and run ``cfg``; write the run directory ``out`` if given.

    Before anything is built: the config, its time keys and its size are
    checked (:func:`estimate`; a run that cannot fit this machine's memory
    is refused), and ``out`` is checked (:func:`check_out`: an existing
    non-empty ``out`` is refused unless ``force``).  ``warn(line)`` gets the
    notes (default: stdout) and the long-run warning (default: stderr).  With ``force`` the
    earlier run's outputs are removed once the simulation is built.

    ``out/run.log`` gets one line per chunk (also on stderr with
    ``progress``).  A checkpoint (``out/checkpoint.npz``) is written every
    ``run.checkpoint_every`` µs, at the end and on an interrupt;
    :func:`resume` continues from it.  With ``handle_signals`` (the CLI),
    SIGINT/SIGTERM stop at the end of the current chunk, write everything
    (``"status": "interrupted"``) and raise
    :class:`~jaxsph.time.driver.Interrupted`.  On a failed check the outputs
    so far are written and :class:`SimulationError` raised; on any other
    exception the files written so far are closed and kept (see
    :class:`~jaxsph.output.writer.RunWriter`).  A float64 config enables
    JAX's float64 as :func:`build` does.

    ``devices`` (an int, a list of devices, or None: one device) shards the
    particle arrays over that many devices (:mod:`jaxsph.parallel`); outputs
    are in the original particle order.  On CPU the host must have been
    started with that many devices (the CLI's ``--devices``).  In a run of
    several processes (:func:`jaxsph.parallel.initialize`) every process
    calls this alike; process 0 writes ``out``, the others run the same
    writer in a scratch directory that is removed at the end (each write
    gathers the state from every process).
    """
    import sys

    from .estimate import check_fits

    # notes (e.g. a t_end that is not a multiple of output_dt) on stdout, the long-run warning on stderr
    warn = warn or (lambda line: print(line, file=sys.stderr if line.startswith("warning:") else sys.stdout))
    est = estimate(cfg)
    long_run = check_fits(est)
    if out is None:
        return _simulate(cfg, None, est, long_run, warn, sim, progress, False, argv, handle_signals, devices, None)
    import jax

    if jax.process_count() > 1:
        if _resume is not None:
            raise C.ConfigError("--resume of a run of several processes is not supported: resume it in one process")
        if jax.process_index() > 0:
            import shutil
            import tempfile

            scratch = tempfile.mkdtemp(prefix=f"jaxsph-process{jax.process_index()}-")
            try:
                return _simulate(cfg, scratch, est, long_run, lambda line: None, sim, False, False, argv,
                                 handle_signals, devices, None)
            finally:
                shutil.rmtree(scratch, ignore_errors=True)
    with owned(out, argv):  # before anything is written, and before force clears anything
        check_out(out, force, resume=_resume is not None)
        return _simulate(cfg, out, est, long_run, warn, sim, progress, force, argv, handle_signals, devices, _resume)


def _simulate(cfg, out, est, long_run, warn, sim, progress, force, argv, handle_signals, devices, _resume):
    """:func:`simulate` after its checks (``out`` owned by this process)."""
    for line in [f"note: {n}" for n in est.notes] + ([long_run] if long_run else []):
        warn(line)
    sim = sim if sim is not None else build(cfg)
    res = sim.meta["resolved"]
    mod = get_problem(cfg.get("problem", "panov"))
    if res["run.dtype"] == "float64":
        require_float64("run.dtype = float64")
    start = None
    if out is not None and _resume is not None:  # every file checked before anything on disk changes
        sim, carry, done, recs, _ = ckpt.load(out, sim)  # (resume() compared the configuration's fingerprint)
        ckpt.check_outputs(out, sim, done)
        start = (carry, done, recs)
    if out is not None and force and _resume is None:
        clear_out(out)
    if mod.KIND == "ul":  # updated-Lagrangian problems write their own run directory
        return mod.simulate(sim, res, out, config_toml(cfg), argv)[0]
    args = (sim, res["run.t_end"], res["run.output_dt"])
    kw = dict(chunk_steps=res["run.chunk_steps"], progress=progress, handle_signals=handle_signals)
    runner = run
    if devices is not None and devices != 1:
        from . import parallel

        runner = lambda *a, **k: parallel.run(*a, devices=devices, **k)  # noqa: E731
    if out is None:
        return runner(*args, **kw)
    from .output.runlog import RunLog

    n_out = int(math.ceil(res["run.t_end"] / res["run.output_dt"] - 1e-9))
    # a resumed run changes nothing on disk until its first chunk is done (the log and the writer wait for it)
    log = RunLog(os.path.join(out, "run.log"), screen=progress, append=start is not None, lazy=start is not None)
    log.header(est, resumed=None if start is None else float(start[0].state.t))
    extra = {}
    # the context manager closes the files on an exception (Ctrl-C, overflow), keeping what was written
    with RunWriter(out, sim, config_toml(cfg), snapshots=res["run.snapshots"], n_out_expected=n_out,
                   argv=argv, resume=None if start is None else {"done": start[1], "t_us": float(start[0].state.t)}) \
            as writer, log:
        # the fingerprint of config.toml as a resume will read it (its gauge tables included)
        extra["config_hash"] = _resume["config_hash"] if start is not None else \
            config_fingerprint(load_config(os.path.join(out, "config.toml")))
        return runner(*args, writer=writer, log=log, start=start,
                      checkpoint=lambda s, c, d, r: ckpt.save(out, s, c, d, r, extra=extra),
                      checkpoint_every=res.get("run.checkpoint_every", 0.0), **kw)


def config_fingerprint(cfg: dict) -> str:
    """SHA-256 of ``cfg``'s resolved values, less :data:`RESUME_KEYS`: a
    checkpoint records it, and a resume refuses a ``config.toml`` that was
    changed since (anything but the run's length and chunking)."""
    import hashlib
    import json

    flat = {k: v for k, v in resolve_config(cfg).items() if k not in RESUME_KEYS}
    text = json.dumps({"problem": cfg.get("problem", "panov"), **flat}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


# keys a resumed run may change: how far and how it is chunked, not the physics
RESUME_KEYS = ("run.t_end", "run.chunk_steps", "run.checkpoint_every")


def resume(out: str, sets=(), *, progress: bool = False, argv=None, warn=None, handle_signals: bool = False,
           devices=None) -> Result:
    """Continue the run in ``out`` from ``out/checkpoint.npz`` with
    ``out/config.toml``, appending to its outputs; ``sets`` (``(key,
    value)`` pairs, only :data:`RESUME_KEYS`) e.g. extend ``run.t_end``.
    Bit for bit the same as an uninterrupted run on the same device and dtype
    (``tests/test_bad_input.py``)."""
    if not os.path.isdir(out):
        raise C.ConfigError(f"--resume {out!r}: not a run directory")
    with owned(out, argv):  # nobody else writes here while the checkpoint and the outputs are read
        if not os.path.isfile(os.path.join(out, "config.toml")):
            raise C.ConfigError(f"--resume {out!r}: no config.toml there (not a run directory)")
        cfg = load_config(os.path.join(out, "config.toml"))
        for path, value in sets:
            if path not in RESUME_KEYS:
                raise C.ConfigError(f"--resume: {path} cannot change in a resumed run (only {', '.join(RESUME_KEYS)})")
            cfg = set_config(cfg, path, value)
        if get_problem(cfg.get("problem", "panov")).KIND == "ul":
            raise C.ConfigError(f"--resume: problem {cfg.get('problem')!r} (updated-Lagrangian) writes no checkpoint")
        if float(resolve_config(cfg).get("taylor.reference_update", 0.0) or 0.0) > 0:
            raise C.ConfigError("--resume: a run with taylor.reference_update > 0 re-bonds as it goes, and its "
                                "checkpoint does not hold the updated reference; rerun it (or set it to 0)")
        meta = ckpt.read_meta(out)
        if meta.get("config_hash") != config_fingerprint(cfg):
            raise C.ConfigError(f"--resume {out!r}: config.toml is not the configuration that wrote "
                                f"{ckpt.CHECKPOINT} (edited since, or another run's); only "
                                f"{', '.join(RESUME_KEYS)} may change, with --set")
        t_end = resolve_config(cfg)["run.t_end"]
        if t_end < meta["t_us"] - 1e-9:
            raise C.ConfigError(f"--resume: run.t_end = {t_end:g} us is before the checkpoint's "
                                f"t = {meta['t_us']:.6g} us")
        return simulate(cfg, out, progress=progress, argv=argv, warn=warn, handle_signals=handle_signals,
                        devices=devices, _resume=meta)


def load_config(path: str) -> dict:
    """A config from a TOML file (:func:`jaxsph.config.load_toml`), checked
    against its problem's schema."""
    raw = C.load_toml(path)
    prob = raw.pop("problem", "panov")
    cfg = config_for(prob)
    for p, v in C.flatten(raw).items():
        cfg = set_config(cfg, p, v)
    return cfg
