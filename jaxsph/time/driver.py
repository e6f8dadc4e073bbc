"""Python driver: chunked jitted scans, checks between chunks, output.

The driver is the only place with Python loops.  It runs the jitted
:func:`jaxsph.time.scan.advance` chunk by chunk and, between chunks,

- re-allocates the contact list and **re-runs the chunk** from its saved start
  when the list overflowed (never drops pairs);
- stops with :class:`SimulationError` (after writing everything computed so
  far) on the first CFL violation or non-finite value, naming the particle,
  the step, the time and the field;
- hands records to a writer (HDF5/CSV flushed after every chunk, so an
  interrupted run keeps its output) and writes one run-log line per chunk;
- writes checkpoints, and stops cleanly at a chunk boundary on SIGINT/SIGTERM.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import sys
import threading
import time

import jax
import numpy as np

from .checks import NAN_FIELDS
from ..sph import rereference as _rr
from .scan import advance, total_energy
from .step import initial_contact_list

__all__ = ["SimulationError", "Interrupted", "Result", "run", "chunk_line"]


class SimulationError(RuntimeError):
    """A run stopped on a violated check; the message is one line."""


@dataclasses.dataclass
class Result:
    """Time histories (internal units) and the final simulation.

    ``time [T]`` µs; ``gauges[name] [T]``; ``energy [T, 6]`` (kinetic,
    internal, contact, hourglass, boundary work, damage work:
    :data:`jaxsph.time.scan.ENERGY_COLUMNS`); ``momentum [T, d]``.
    """

    time: np.ndarray
    gauges: dict
    energy: np.ndarray
    momentum: np.ndarray
    sim: object
    steps: int
    wall_s: float
    jit_s: float
    n_rebuild_reallocs: int = 0
    status: str = "completed"  # completed | interrupted | stopped (a failed check)

    @property
    def energy_balance(self) -> np.ndarray:
        """Total energy (:func:`jaxsph.time.scan.total_energy`) minus its initial value."""
        tot = total_energy(self.energy)
        return tot - self.initial_energy

    initial_energy: float = 0.0

    def gauge_GPa(self, name: str) -> np.ndarray:
        """A stress gauge in GPa (compression positive)."""
        if name not in self.gauges:
            from ..config import ConfigError

            raise ConfigError(f"unknown gauge {name!r}; this run's gauges: {', '.join(self.gauges) or 'none'}")
        return self.gauges[name] * 100.0


def _reallocate(sim, carry, overflowed):
    """Grow the list that overflowed: the partner capacity if more partners
    were seen than fit, else the hash-bucket (cell) capacity."""
    need = int(overflowed.max_count)
    if need > sim.static.contact_capacity:
        static = dataclasses.replace(sim.static, contact_capacity=need + max(4, need // 2))
    else:
        static = dataclasses.replace(sim.static, cell_capacity=2 * sim.static.cell_capacity)
    clist = initial_contact_list(carry.state, sim.geom, static)
    return static, type(carry)(state=carry.state, clist=clist, errors=carry.errors, step=carry.step)


class Interrupted(RuntimeError):
    """The run stopped on SIGINT/SIGTERM at a chunk boundary; the outputs,
    the summary (``"status": "interrupted"``) and the checkpoint are written."""


class _Stop:
    """SIGINT/SIGTERM handlers for the chunk loop: the first signal asks the
    loop to stop after the current chunk; a second one raises
    ``KeyboardInterrupt`` at once (the writer still closes its files)."""

    def __init__(self):
        self.signal = None
        self._old = {}

    def _handler(self, signum, frame):
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def run(sim, t_end: float, output_dt: float | None = None, *, chunk_steps: int = 2000,
        writer=None, progress: bool = False, allow_growth: bool = True, log=None, start=None,
        checkpoint=None, checkpoint_every: float = 0.0, handle_signals: bool = False, advance_fn=None) -> Result:
    """Run ``sim`` to ``t_end`` (µs), recording every ``output_dt`` (µs).

    ``writer`` (optional) gets ``writer.append(t, gauges, energy, momentum,
    carry)`` after each chunk and ``writer.close(...)``.  Returns a
    :class:`Result`; raises :class:`SimulationError` on a failed check after
    the writer has received everything computed so far.

    ``log(line)`` (optional) gets one line per chunk (:func:`chunk_line`);
    ``progress`` prints the same lines on stderr when no ``log`` is given.
    ``start = (carry, done, recs)`` continues a run (``recs`` the records so
    far).  ``checkpoint(sim, carry, done, recs)`` is called at the end of the
    first chunk reaching each multiple of ``checkpoint_every`` µs (0: never
    during the run), at the end and on an interrupt.  With
    ``handle_signals``, SIGINT/SIGTERM stop the run at the end of the current
    chunk: the writer is closed (``status = "interrupted"``), the checkpoint
    written, and :class:`Interrupted` raised.  ``advance_fn`` (default
    :func:`jaxsph.time.scan.advance`) runs one chunk: the sharded run passes
    :func:`jaxsph.parallel.advance_for` here.
    """
    advance_fn = advance if advance_fn is None else advance_fn
    dt = sim.dt
    n_inner, n_out, per_chunk = _chunk_plan(dt, t_end, output_dt, chunk_steps)
    if log is None and progress:
        log = _stderr_line
    carry, done, recs = (sim.carry, 0, []) if start is None else (start[0], start[1], list(start[2]))
    reallocs, jit_s, err_msg, stopped_by = 0, None, None, None
    next_ckpt = (math.floor(float(carry.state.t) / checkpoint_every + 1e-9) + 1) * checkpoint_every \
        if checkpoint_every > 0 else math.inf
    # updated reference configuration (jaxsph.sph.rereference; off unless the problem sets it)
    ru = sim.reference_update
    update = float(ru.threshold) if ru is not None else 0.0
    update_every = max(1, int(round(float(ru.interval_us if ru is not None else 1.0) / (n_inner * dt))))
    t0 = time.perf_counter()
    steps0, first = int(carry.step), None  # first: (wall, step) at the end of the first chunk
    with _Stop() if handle_signals else contextlib.nullcontext() as stop:
        while done < n_out:
            m = min(per_chunk, n_out - done)
            every = getattr(writer, "snap_every", None)
            if every:
                # end the chunk on the next snapshot's output, so snapshots are
                # taken at their own times (a chunk's end is the only state seen)
                m = min(m, (done // every + 1) * every - done)
            if update:  # short chunks: the reference update is checked between chunks
                m = min(m, update_every)
            tc = time.perf_counter()
            new, rec = advance_fn(carry, sim.params, sim.geom, sim.static, m, n_inner)
            rec = jax.tree_util.tree_map(np.asarray, rec)
            jit_s = time.perf_counter() - tc if jit_s is None else jit_s
            if bool(new.clist.overflow):
                if not allow_growth:
                    raise SimulationError(
                        f"contact list overflow at t = {float(carry.state.t):.4g} us "
                        f"(capacity {sim.static.contact_capacity}, needed {int(new.clist.max_count)}); "
                        "capacities are frozen in this mode")
                static, carry = _reallocate(sim, carry, new.clist)
                sim = dataclasses.replace(sim, static=static)
                reallocs += 1
                if reallocs > 20:
                    raise SimulationError("contact list keeps overflowing; particles are clustering (check the input)")
                continue  # re-run this chunk with the larger list
            rec, err_msg = _keep_valid(sim, carry, new.errors, rec, n_inner)
            recs.append(rec)
            if writer is not None:
                writer.append(*rec, new)
            carry = new
            done += m
            wall = time.perf_counter() - t0
            first = (wall, int(carry.step)) if first is None else first
            if log is not None:
                log(chunk_line(sim, carry, rec, wall, (n_out - done) * n_inner, first if first[1] < int(carry.step)
                               else (0.0, steps0)))
            if err_msg:
                break
            if update and done < n_out and _rr.needs_update(sim, carry, update):
                sim = _rr.rereference(sim, carry)
                carry = sim.carry
                if writer is not None and hasattr(writer, "sim"):
                    writer.sim = sim  # snapshots read the bond arrays (damage) of the current reference
            if checkpoint is not None and float(carry.state.t) >= next_ckpt - 1e-9 * dt and done < n_out:
                checkpoint(dataclasses.replace(sim, carry=carry), carry, done, recs)
                next_ckpt = (math.floor(float(carry.state.t) / checkpoint_every + 1e-9) + 1) * checkpoint_every
            if stop is not None and stop.signal is not None:
                stopped_by = stop.signal
                break
        res = _result(dataclasses.replace(sim, carry=carry), recs, time.perf_counter() - t0, jit_s or 0.0, reallocs)
        res.status = "stopped" if err_msg else "interrupted" if stopped_by else "completed"
        if writer is not None:
            writer.close(res, error=err_msg, extra={"status": res.status})
        if checkpoint is not None and not err_msg:
            checkpoint(res.sim, carry, done, recs)
    if log is not None:
        log(f"{res.status} at step {int(carry.step)}, t = {float(carry.state.t):.6g} us"
            + (f" ({stopped_by})" if stopped_by else "") + f"; wall {res.wall_s:.1f} s")
    if err_msg:
        raise SimulationError(err_msg)
    if stopped_by:
        raise Interrupted(f"interrupted ({stopped_by}) at step {int(carry.step)}, t = {float(carry.state.t):.6g} us")
    return res


def chunk_line(sim, carry, rec, wall, steps_left, since=(0.0, 0)) -> str:
    """One run-log line: step, t, Δt, relative energy-balance error, broken
    bonds, contact-list entries, wall time and the estimated time left at
    the rate since ``since = (wall, step)`` (the end of the first chunk, so
    that the compilation does not count)."""
    st = carry.state
    e = rec[2]
    err = ""
    e0 = _initial_energy_from(sim)
    if len(e):
        tot = float(total_energy(e[-1]))
        err = f"{(tot - e0) / e0:+.2e}" if e0 else f"{tot - e0:+.2e}"
    # counted on the host (op by op, each count compiled its own small programs)
    broken = int(np.count_nonzero((np.asarray(st.D) >= 1.0) & np.asarray(sim.geom.mask))) // 2
    contact = int(np.count_nonzero(np.asarray(carry.clist.valid)))
    step = int(carry.step)
    eta = f"{steps_left * (wall - since[0]) / (step - since[1]):7.1f} s" if step > since[1] and since[0] > 0 \
        else ("      0 s" if steps_left == 0 else "      ? s")  # the first chunk's rate includes the compilation
    return (f"step {step:7d}  t {float(st.t):9.4f} us  dt {sim.dt:.3e} us  energy err {err:>9s}  "
            f"broken bonds {broken:6d}  contact {contact:7d}  wall {wall:7.1f} s  ETA {eta}")


def _stderr_line(line):
    print(line, file=sys.stderr, flush=True)


def _chunk_plan(dt, t_end, output_dt, chunk_steps):
    """``(n_inner, n_out, per_chunk)``: steps per output, outputs, outputs per
    jitted chunk (preferring a chunk length that divides ``n_out``: one
    compilation)."""
    n_steps = int(math.ceil(t_end / dt - 1e-6))
    n_inner = max(1, int(round((output_dt or dt) / dt)))
    n_out = int(math.ceil(n_steps / n_inner))
    per_chunk = max(1, min(n_out, chunk_steps // n_inner))
    for c in range(per_chunk, max(1, per_chunk // 2) - 1, -1):
        if n_out % c == 0:
            return n_inner, n_out, c
    return n_inner, n_out, per_chunk


def _keep_valid(sim, carry, err, rec, n_inner):
    """The records before the first failed check of a chunk, and its message
    (``None`` when every check passed)."""
    dt = sim.dt
    bad_step = min([s for s in (int(err.cfl_step), int(err.nan_step)) if s >= 0], default=-1)
    if bad_step < 0:
        return rec, None
    keep = max(0, (bad_step - int(carry.step)) // n_inner)
    rec = jax.tree_util.tree_map(lambda a: a[:keep], rec)
    if int(err.nan_step) >= 0 and int(err.nan_step) == bad_step:
        return rec, (f"non-finite {NAN_FIELDS[int(err.nan_field)]} at particle {int(err.nan_particle)}"
                     f" ({_body_of(sim, int(err.nan_particle))}), step {int(err.nan_step)},"
                     f" t = {(int(err.nan_step) + 1) * dt:.4g} us")
    return rec, (f"CFL violated at particle {int(err.cfl_particle)} ({_body_of(sim, int(err.cfl_particle))}),"
                 f" step {int(err.cfl_step)}, t = {(int(err.cfl_step) + 1) * dt:.4g} us:"
                 f" dt = {dt:.4g} us is {float(err.cfl_ratio):.2f} x the stable step;"
                 " lower run.cfl or set run.dt")


def _result(sim, recs, wall, jit_s, reallocs):
    def cat(k, shape):
        return np.concatenate([r[k] for r in recs]) if recs else np.zeros(shape)
    g = cat(1, (0, len(sim.gauges)))
    return Result(time=cat(0, (0,)), gauges={gg.name: g[:, k] for k, gg in enumerate(sim.gauges)},
                  energy=cat(2, (0, 5)), momentum=cat(3, (0, sim.static.dim)), sim=sim,
                  steps=int(sim.carry.step), wall_s=wall, jit_s=jit_s, n_rebuild_reallocs=reallocs,
                  initial_energy=_initial_energy_from(sim))


def _initial_energy_from(sim):
    return float(sim.initial_energy)


def _body_of(sim, i):
    for name, a, z in sim.body_ranges():
        if a <= i < z:
            return f"{name} particle {i - a}, X = {np.asarray(sim.geom.X[i]).round(6).tolist()} cm"
    return "?"
