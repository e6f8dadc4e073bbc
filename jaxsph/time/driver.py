"""The TL-SPH driver: chunked jitted scans, checks between chunks, output.

The chunks run in the one chunk loop (:func:`jaxsph.time.loop.run_chunks`,
with :class:`TLSolver`: the jitted :func:`jaxsph.time.scan.advance`, or a
sharded one); between chunks, the loop and this driver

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

import jax.numpy as jnp
import numpy as np

from ..collectives import to_host
from ..damage.base import bond_values
from .checks import NAN_FIELDS
from ..sph import rereference as _rr
from .loop import SimulationError, chunk_capacity, chunk_plan, first_failed_step, grown, run_chunks
from .scan import advance, total_energy
from .step import initial_contact_list

__all__ = ["SimulationError", "Interrupted", "Result", "TLSolver", "run", "chunk_line"]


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


@dataclasses.dataclass
class TLSolver:
    """TL-SPH for the chunk loop (:class:`jaxsph.time.loop.Solver`):
    ``advance_fn`` runs a chunk (default :func:`jaxsph.time.scan.advance`;
    the sharded run passes :func:`jaxsph.parallel.advance_for`), the contact
    list is the list that overflows, and ``allow_growth = False`` turns an
    overflow into a :class:`SimulationError` (frozen capacities)."""

    sim: object
    advance_fn: object = advance
    allow_growth: bool = True
    max_reallocs = 20
    overflow_message = "contact list keeps overflowing; particles are clustering (check the input)"
    record_axis = 0

    def advance(self, carry, n_outer, n_inner, capacity):
        s = self.sim
        return self.advance_fn(carry, s.params, s.geom, s.static, capacity, n_inner,
                               n_active=jnp.asarray(n_outer, jnp.int32))

    def overflowed(self, carry) -> bool:
        return bool(carry.clist.overflow)

    def reallocate(self, start, new):
        """Grow the list that overflowed (:func:`jaxsph.time.loop.grown`) and
        rebuild it at ``start``."""
        if not self.allow_growth:
            raise SimulationError(
                f"contact list overflow at t = {float(start.state.t):.4g} us "
                f"(capacity {self.sim.static.contact_capacity}, needed {int(new.clist.max_count)}); "
                "capacities are frozen in this mode")
        st = self.sim.static
        cap, cell = grown(st.contact_capacity, st.cell_capacity, new.clist.max_count)
        static = dataclasses.replace(st, contact_capacity=cap, cell_capacity=cell)
        clist = initial_contact_list(start.state, self.sim.geom, static)
        carry = type(start)(state=start.state, clist=clist, errors=start.errors, step=start.step)
        return dataclasses.replace(self, sim=dataclasses.replace(self.sim, static=static)), carry

    def first_failure(self, start, new):
        """The first failed check's step and one-line message (particle, body,
        step, time, field)."""
        sim, err = self.sim, new.errors
        dt = sim.dt
        bad = first_failed_step(err)
        if bad < 0:
            return bad, None
        if int(err.nan_step) >= 0 and int(err.nan_step) == bad:
            return bad, (f"non-finite {NAN_FIELDS[int(err.nan_field)]} at particle {int(err.nan_particle)}"
                         f" ({_body_of(sim, int(err.nan_particle))}), step {int(err.nan_step)},"
                         f" t = {(int(err.nan_step) + 1) * dt:.4g} us")
        return bad, (f"CFL violated at particle {int(err.cfl_particle)} ({_body_of(sim, int(err.cfl_particle))}),"
                     f" step {int(err.cfl_step)}, t = {(int(err.cfl_step) + 1) * dt:.4g} us:"
                     f" dt = {dt:.4g} us is {float(err.cfl_ratio):.2f} x the stable step;"
                     " lower run.cfl or set run.dt")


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
    :func:`jaxsph.parallel.advance_for` here.  The chunks are run by
    :func:`jaxsph.time.loop.run_chunks` with :class:`TLSolver`.
    """
    solver = TLSolver(sim, advance if advance_fn is None else advance_fn, allow_growth)
    n_inner, n_out, per_chunk = chunk_plan(sim.dt, t_end, output_dt, chunk_steps)
    if log is None and progress:
        log = _stderr_line
    carry, done, recs = (sim.carry, 0, []) if start is None else (start[0], start[1], list(start[2]))
    t0 = time.perf_counter()
    with _Stop() if handle_signals else contextlib.nullcontext() as stop:
        hooks = _ChunkHooks(sim, carry, n_inner, n_out, writer, log, checkpoint, checkpoint_every, stop, recs, t0)
        lp = run_chunks(solver, carry, n_out, n_inner, per_chunk, done=done, recs=recs, chunk_len=hooks.chunk_len,
                        on_chunk=hooks, capacity=chunk_capacity(n_inner, chunk_steps))
        sim, carry, err_msg = lp.solver.sim, lp.carry, lp.error
        stopped_by = stop.signal if lp.stopped else None
        res = _result(dataclasses.replace(sim, carry=carry), recs, time.perf_counter() - t0, lp.jit_s, lp.reallocs)
        res.status = "stopped" if err_msg else "interrupted" if stopped_by else "completed"
        if writer is not None:
            writer.close(res, error=err_msg, extra={"status": res.status})
        if checkpoint is not None and not err_msg:
            checkpoint(res.sim, carry, lp.done, recs)
    if log is not None:
        log(f"{res.status} at step {int(carry.step)}, t = {float(carry.state.t):.6g} us"
            + (f" ({stopped_by})" if stopped_by else "") + f"; wall {res.wall_s:.1f} s")
    if err_msg:
        raise SimulationError(err_msg)
    if stopped_by:
        raise Interrupted(f"interrupted ({stopped_by}) at step {int(carry.step)}, t = {float(carry.state.t):.6g} us")
    return res


class _ChunkHooks:
    """The TL driver's side of the chunk loop: chunk lengths that end on the
    writer's snapshots and the reference-update checks; after each chunk
    the writer, the run log, the updated reference, the checkpoints and the
    stop signal."""

    def __init__(self, sim, carry, n_inner, n_out, writer, log, checkpoint, checkpoint_every, stop, recs, t0):
        self.n_inner, self.n_out, self.writer, self.log, self.stop, self.recs, self.t0 = \
            n_inner, n_out, writer, log, stop, recs, t0
        self.checkpoint, self.checkpoint_every = checkpoint, checkpoint_every
        self.next_ckpt = self._next(carry) if checkpoint_every > 0 else math.inf
        # updated reference configuration (jaxsph.sph.rereference; off unless the problem sets it)
        ru = sim.reference_update
        self.update = float(ru.threshold) if ru is not None else 0.0
        self.update_every = max(1, int(round(float(ru.interval_us if ru is not None else 1.0) / (n_inner * sim.dt))))
        self.steps0, self.first = int(carry.step), None  # first: (wall, step) at the end of the first chunk

    def _next(self, carry):
        return (math.floor(float(carry.state.t) / self.checkpoint_every + 1e-9) + 1) * self.checkpoint_every

    def chunk_len(self, done, m):
        every = getattr(self.writer, "snap_every", None)
        if every:
            # end the chunk on the next snapshot's output, so snapshots are
            # taken at their own times (a chunk's end is the only state seen)
            m = min(m, (done // every + 1) * every - done)
        if self.update:  # short chunks: the reference update is checked between chunks
            m = min(m, self.update_every)
        return m

    def __call__(self, solver, carry, rec, done, error):
        sim, writer = solver.sim, self.writer
        if writer is not None:
            writer.append(*rec, carry)
        wall = time.perf_counter() - self.t0
        self.first = (wall, int(carry.step)) if self.first is None else self.first
        if self.log is not None:
            since = self.first if self.first[1] < int(carry.step) else (0.0, self.steps0)
            self.log(chunk_line(sim, carry, rec, wall, (self.n_out - done) * self.n_inner, since))
        if error:
            return solver, carry, False
        if self.update and done < self.n_out and _rr.needs_update(sim, carry, self.update):
            sim = _rr.rereference(sim, carry)
            carry = sim.carry
            solver = dataclasses.replace(solver, sim=sim)
            if writer is not None and hasattr(writer, "sim"):
                writer.sim = sim  # snapshots read the bond arrays (damage) of the current reference
        if self.checkpoint is not None and float(carry.state.t) >= self.next_ckpt - 1e-9 * sim.dt \
                and done < self.n_out:
            self.checkpoint(dataclasses.replace(sim, carry=carry), carry, done, self.recs)
            self.next_ckpt = self._next(carry)
        return solver, carry, self.stop is not None and self.stop.signal is not None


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
    mask = to_host(sim.geom.mask)
    broken = int(np.count_nonzero((bond_values(to_host(st.D), mask, "D") >= 1.0) & mask)) // 2
    contact = int(np.count_nonzero(to_host(carry.clist.valid)))
    step = int(carry.step)
    eta = f"{steps_left * (wall - since[0]) / (step - since[1]):7.1f} s" if step > since[1] and since[0] > 0 \
        else ("      0 s" if steps_left == 0 else "      ? s")  # the first chunk's rate includes the compilation
    return (f"step {step:7d}  t {float(st.t):9.4f} us  dt {sim.dt:.3e} us  energy err {err:>9s}  "
            f"broken bonds {broken:6d}  contact {contact:7d}  wall {wall:7.1f} s  ETA {eta}")


def _stderr_line(line):
    print(line, file=sys.stderr, flush=True)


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
