"""The one run loop: the block scan every solver's chunk is made of, and the
chunk loop every driver runs.

A run is ``n_out`` records, one after every ``n_inner`` steps, computed in
jitted chunks of up to ``per_chunk`` records (:func:`chunk_plan`).  Inside a
chunk, :func:`block_scan` runs ``n_outer`` blocks of ``n_inner`` steps
(the solver's pure ``step``, then its ``record`` of the block).  The
driver's chunks are compiled for a fixed *capacity* of blocks
(:func:`chunk_capacity`) with the number of blocks traced, so a shorter
chunk (the last one, one cut at a snapshot or a reference update, another
``t_end``) runs the same program: the run's length and its output times do
not multiply compilations.  Between
chunks, :func:`run_chunks` (the host side, the only Python loop) asks the
solver (:class:`Solver`)

- whether a fixed-capacity list **overflowed** during the chunk; then it
  **reallocates** (grows the capacities, rebuilds the lists at the chunk's
  saved start) and re-runs the chunk, so no pair is ever dropped (the model
  is jax-md's neighbour list: a capacity, ``did_buffer_overflow``,
  ``allocate``);
- for its **first failure** (a failed CFL or finite-value check); the
  records after it are cut off and the loop stops after handing over what
  was computed.

Solvers differ only in what they step, record, grow and report, not in the
loop (the model is diffrax's one ``loop`` around ``AbstractSolver.step``):
TL-SPH (:class:`jaxsph.time.driver.TLSolver`, also the sharded run through
its chunk function), UL-SPH (:class:`jaxsph.time.ul_driver.ULSolver`) and the
coupled run (:class:`jaxsph.solvers.coupling.CoupledSolver`) and the
ensemble (:class:`jaxsph.ensemble.EnsembleSolver`, whose members' failures
are reported, not stopped on).

The module holds no physics and imports nothing of the package, so every
solver can build its chunk from :func:`block_scan`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["SimulationError", "Solver", "Loop", "chunk_plan", "chunk_capacity", "block_scan", "grown",
           "first_failed_step", "keep_records", "run_chunks"]


class SimulationError(RuntimeError):
    """A run stopped on a violated check; the message is one line."""


class Solver(Protocol):
    """What :func:`run_chunks` needs of a solver (host side; the traced
    ``step`` and ``record`` are the arguments its ``advance`` gives
    :func:`block_scan`).

    ``advance(carry, n_outer, n_inner, capacity) -> (carry, records)``: one
    jitted chunk of ``n_outer`` blocks, compiled for ``capacity`` blocks
    (``n_outer`` traced: the records past it are padding, cut off on the
    host along the solver's ``record_axis``, 0 but for a batch of runs).
    ``overflowed(carry) -> bool``: a list of the chunk's end
    overflowed.  ``reallocate(start, new) -> (solver, carry)``: the solver
    with grown capacities and ``start`` with its lists rebuilt (may raise
    :class:`SimulationError` when growth is not allowed).
    ``first_failure(start, new) -> (step, message)``: the first failed
    check of the chunk (``step < 0``: none).  ``max_reallocs`` and
    ``overflow_message``: when to give up re-allocating, and the message."""

    max_reallocs: int
    overflow_message: str
    record_axis: int

    def advance(self, carry, n_outer: int, n_inner: int, capacity: int): ...

    def overflowed(self, carry) -> bool: ...

    def reallocate(self, start, new): ...

    def first_failure(self, start, new) -> tuple[int, str | None]: ...


def chunk_plan(dt, t_end, output_dt, chunk_steps):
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


def chunk_capacity(n_inner: int, chunk_steps: int) -> int:
    """Blocks a driver's chunk program is compiled for: ``chunk_steps //
    n_inner`` (at least 1), whatever the run's length (:func:`block_scan`
    with ``n_active``)."""
    return max(1, chunk_steps // n_inner)


def block_scan(step: Callable, record: Callable, carry, n_outer: int, n_inner: int, *, unroll: int = 1,
               checkpoint: bool = False, n_active=None):
    """``n_outer`` blocks of ``n_inner`` steps (traced, not jitted).

    ``step(carry) -> (carry, out)`` is one step; ``record(carry, outs) ->
    record`` makes a block's record from its end carry and the stacked
    ``outs`` of its steps.  Returns ``(carry, records)`` with records stacked
    over the blocks.  ``unroll``: steps of a block unrolled;
    ``checkpoint``: each block rematerialised in the backward pass
    (``jax.checkpoint`` on the block), so reverse-mode memory is one carry
    per block plus one block's steps.

    ``n_active`` (a traced integer ≤ ``n_outer``): only the first
    ``n_active`` blocks run (a ``while_loop``; forward mode only), the
    records after them are zeros: one program for every chunk length up to
    the capacity ``n_outer``."""

    def inner(c, _):
        return step(c)

    def block(c, _):
        c, outs = lax.scan(inner, c, None, length=n_inner, unroll=unroll)
        return c, record(c, outs)

    if n_active is not None:
        return _while_blocks(block, carry, n_outer, n_active)
    body = jax.checkpoint(block) if checkpoint else block
    return lax.scan(body, carry, None, length=n_outer)


def _while_blocks(block, carry, capacity: int, n_active):
    shapes = jax.eval_shape(lambda c: block(c, None)[1], carry)
    buf = jax.tree_util.tree_map(lambda s: jnp.zeros((capacity,) + s.shape, s.dtype), shapes)

    def body(val):
        i, c, buf = val
        c, r = block(c, None)
        buf = jax.tree_util.tree_map(lambda b, x: lax.dynamic_update_index_in_dim(b, x, i, 0), buf, r)
        return i + 1, c, buf

    _, carry, buf = lax.while_loop(lambda v: v[0] < n_active, body, (jnp.zeros((), jnp.int32), carry, buf))
    return carry, buf


def grown(capacity: int, cell_capacity: int, max_count: int, extra: int = 4):
    """``(capacity, cell_capacity)`` after an overflow: the partner capacity
    with a margin when more partners were seen than fit (``max_count``),
    else twice the hash-bucket (cell) capacity."""
    need = int(max_count)
    if need > capacity:
        return need + max(extra, need // 2), cell_capacity
    return capacity, 2 * cell_capacity


def first_failed_step(errors) -> int:
    """The first step at which a check of ``errors``
    (:class:`jaxsph.time.checks.Errors`-like: ``cfl_step``, ``nan_step``)
    failed; -1 when none did."""
    return min([s for s in (int(errors.cfl_step), int(errors.nan_step)) if s >= 0], default=-1)


def keep_records(rec, start_step: int, bad_step: int, n_inner: int):
    """The records of a chunk that started at ``start_step`` before its
    first failed step ``bad_step`` (all of them when ``bad_step < 0``)."""
    if bad_step < 0:
        return rec
    keep = max(0, (bad_step - start_step) // n_inner)
    return jax.tree_util.tree_map(lambda a: a[:keep], rec)


@dataclasses.dataclass
class Loop:
    """What :func:`run_chunks` returns: the solver (grown capacities, any
    change ``on_chunk`` made), the last accepted carry, the records (one
    host pytree per chunk), records done, re-allocations, the first chunk's
    wall time (its compilation included), the first failure's message and
    whether ``on_chunk`` asked to stop."""

    solver: object
    carry: object
    recs: list
    done: int
    reallocs: int
    jit_s: float
    error: str | None
    stopped: bool


def run_chunks(solver: Solver, carry, n_out: int, n_inner: int, per_chunk: int, *, done: int = 0, recs=None,
               chunk_len: Callable | None = None, on_chunk: Callable | None = None,
               capacity: int | None = None) -> Loop:
    """Run chunks until ``n_out`` records are done (from ``done``), a check
    fails, or ``on_chunk`` asks to stop.

    Every chunk runs the program compiled for ``capacity`` blocks (default
    ``per_chunk``; drivers pass :func:`chunk_capacity`), whatever its length.

    ``chunk_len(done, m) -> m`` may shorten the next chunk (the writer's
    snapshots, an updated reference).  After each accepted chunk
    ``on_chunk(solver, carry, rec, done, error) -> (solver, carry, stop)``
    sees it (output, log, monitors) and may replace the solver and carry
    (an updated reference); with ``error`` set the loop stops after it."""
    recs = [] if recs is None else recs
    cap = max(per_chunk, capacity or 0)
    reallocs, jit_s, error, stop = 0, None, None, False
    while done < n_out:
        m = min(per_chunk, n_out - done)
        if chunk_len is not None:
            m = chunk_len(done, m)
        tc = time.perf_counter()
        new, rec = solver.advance(carry, m, n_inner, cap)
        cut = (slice(None),) * solver.record_axis + (slice(0, m),)
        rec = jax.tree_util.tree_map(lambda a: np.asarray(a)[cut], rec)
        jit_s = time.perf_counter() - tc if jit_s is None else jit_s
        if solver.overflowed(new):
            solver, carry = solver.reallocate(carry, new)
            reallocs += 1
            if reallocs > solver.max_reallocs:
                raise SimulationError(solver.overflow_message)
            continue  # re-run this chunk with the larger lists
        bad, error = solver.first_failure(carry, new)
        if bad >= 0:
            rec = keep_records(rec, int(carry.step), bad, n_inner)
        recs.append(rec)
        carry = new
        done += m
        if on_chunk is not None:
            solver, carry, stop = on_chunk(solver, carry, rec, done, error)
        if error or stop:
            break
    return Loop(solver=solver, carry=carry, recs=recs, done=done, reallocs=reallocs, jit_s=jit_s or 0.0,
                error=error, stopped=bool(stop) and not error)
