"""Checkpoints: everything a run needs to continue, in ``DIR/checkpoint.npz``.

The file holds

- ``carry``: the driver's :class:`~jaxsph.time.step.Carry` (state with bond
  damage, flags, the energy ledger and material history; the contact list;
  the error record; the step counter) serialised with
  ``equinox.tree_serialise_leaves`` (bytes as a ``uint8`` array);
- ``time``, ``gauges``, ``energy``, ``momentum``: the records so far in
  internal units (the summary of a resumed run covers the whole run);
- ``meta``: JSON — outputs done, step, time, Δt, the contact-list and
  hash-cell capacities (the list may have grown during the run; the carry's
  shapes depend on them), the snapshot counters, the jaxsph version.

There is no random state to save: the only random numbers (flaw scatter,
ring perturbation) are drawn from the config's seeds at build time.
Writes go to a temporary file renamed over the old one, so a kill during
a write leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os

import equinox as eqx
import numpy as np

from ..config import ConfigError

__all__ = ["CHECKPOINT", "save", "load", "read_meta"]

CHECKPOINT = "checkpoint.npz"


def save(out_dir, sim, carry, done: int, recs, extra=None):
    """Write ``out_dir/checkpoint.npz`` for ``carry`` after ``done`` outputs;
    ``recs`` is the list of ``(t, g, e, m)`` record chunks so far."""
    from .._version import __version__

    buf = io.BytesIO()
    eqx.tree_serialise_leaves(buf, carry)
    cat = [np.concatenate([r[k] for r in recs]) if recs else np.zeros((0,)) for k in range(4)]
    meta = {"done": int(done), "step": int(carry.step), "t_us": float(carry.state.t), "dt_us": float(sim.dt),
            "contact_capacity": int(sim.static.contact_capacity), "cell_capacity": int(sim.static.cell_capacity),
            "n_particles": int(sim.static.n), "jaxsph_version": __version__, **(extra or {})}
    path = os.path.join(out_dir, CHECKPOINT)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.savez(f, carry=np.frombuffer(buf.getvalue(), np.uint8), time=cat[0], gauges=cat[1], energy=cat[2],
                 momentum=cat[3], meta=np.array(json.dumps(meta)))
    os.replace(tmp, path)
    return path


def read_meta(out_dir) -> dict:
    """The ``meta`` record of ``out_dir``'s checkpoint (``ConfigError`` if none)."""
    path = os.path.join(out_dir, CHECKPOINT)
    if not os.path.exists(path):
        raise ConfigError(f"{out_dir}: no {CHECKPOINT} to resume from (set run.checkpoint_every, or interrupt "
                          "a run with Ctrl-C / SIGTERM, to get one)")
    try:
        with np.load(path) as z:
            return json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"{path}: not a readable checkpoint ({e})") from None


def load(out_dir, sim):
    """``(sim, carry, done, recs, meta)``: ``sim`` with the checkpoint's
    capacities and its carry; ``recs`` the saved records as one chunk."""
    from ..time.step import initial_contact_list

    meta = read_meta(out_dir)
    if meta["n_particles"] != sim.static.n or abs(meta["dt_us"] - sim.dt) > 1e-12 * sim.dt:
        raise ConfigError(f"{out_dir}: the checkpoint ({meta['n_particles']} particles, dt {meta['dt_us']:.6g} us) "
                          f"does not match its config.toml ({sim.static.n} particles, dt {sim.dt:.6g} us)")
    static = dataclasses.replace(sim.static, contact_capacity=meta["contact_capacity"],
                                 cell_capacity=meta["cell_capacity"])
    like = type(sim.carry)(state=sim.carry.state, clist=initial_contact_list(sim.carry.state, sim.geom, static),
                           errors=sim.carry.errors, step=sim.carry.step)
    with np.load(os.path.join(out_dir, CHECKPOINT)) as z:
        carry = eqx.tree_deserialise_leaves(io.BytesIO(z["carry"].tobytes()), like)
        recs = [tuple(np.asarray(z[k]) for k in ("time", "gauges", "energy", "momentum"))]
    sim = dataclasses.replace(sim, static=static, carry=carry)
    return sim, carry, meta["done"], (recs if len(recs[0][0]) else []), meta
