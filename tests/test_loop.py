"""The one chunk loop (:mod:`jaxsph.time.loop`) with a toy solver: the
chunk plan, a re-run after an overflow from the chunk's saved start, the
records cut at the first failure, the hooks, and giving up on a list that
keeps overflowing."""

import dataclasses

import numpy as np
import pytest

from jaxsph.time.loop import SimulationError, block_scan, chunk_capacity, chunk_plan, grown, run_chunks


@dataclasses.dataclass(frozen=True)
class Carry:
    step: int
    x: float


@dataclasses.dataclass
class Toy:
    """Steps ``x += 1``; the chunk overflows while the step passes
    ``capacity``; a check fails at ``fail_at``."""

    capacity: int = 1000
    fail_at: int = -1
    max_reallocs = 3
    overflow_message = "keeps overflowing"
    calls: list = dataclasses.field(default_factory=list)
    capacities: set = dataclasses.field(default_factory=set)

    record_axis = 0

    def advance(self, c, n_outer, n_inner, capacity):
        """``n_outer`` blocks; the records padded with zeros to ``capacity``
        (what a program compiled for ``capacity`` blocks returns)."""
        assert n_outer <= capacity
        self.calls.append((c.step, n_outer))
        self.capacities.add(capacity)
        pad = np.zeros(capacity - n_outer)
        steps = np.concatenate([c.step + n_inner * np.arange(1, n_outer + 1), pad])
        new = Carry(step=c.step + n_outer * n_inner, x=c.x + n_outer * n_inner)
        return new, (steps, np.concatenate([c.x + n_inner * np.arange(1, n_outer + 1), pad]))

    def overflowed(self, c):
        return c.step > self.capacity

    def reallocate(self, start, new):
        return dataclasses.replace(self, capacity=self.capacity + 10), start

    def first_failure(self, start, new):
        bad = self.fail_at if start.step <= self.fail_at < new.step else -1
        return bad, (f"failed at {bad}" if bad >= 0 else None)


def test_chunk_plan_prefers_a_divisor():
    assert chunk_plan(1.0, 100.0, 2.0, 20) == (2, 50, 10)
    assert chunk_plan(1.0, 7.0, None, 1000) == (1, 7, 7)
    assert grown(10, 4, 12) == (18, 4) and grown(10, 4, 8) == (10, 8) and grown(10, 4, 12, extra=8) == (20, 4)


def test_overflow_reruns_the_chunk_from_its_start():
    toy = Toy(capacity=20)
    lp = run_chunks(toy, Carry(0, 0.0), n_out=12, n_inner=2, per_chunk=4)
    assert lp.error is None and lp.done == 12 and lp.reallocs == 1
    assert [c[0] for c in toy.calls] == [0, 8, 16, 16]  # the chunk from step 16 overflowed and ran again
    assert lp.solver.capacity == 30 and lp.carry.step == 24
    np.testing.assert_array_equal(np.concatenate([r[0] for r in lp.recs]), 2 * np.arange(1, 13))


def test_records_cut_at_the_first_failure():
    seen = []

    def on_chunk(solver, carry, rec, done, error):
        seen.append((done, error))
        return solver, carry, False

    lp = run_chunks(Toy(fail_at=13), Carry(0, 0.0), n_out=12, n_inner=2, per_chunk=4, on_chunk=on_chunk)
    assert lp.error == "failed at 13" and not lp.stopped
    assert seen == [(4, None), (8, "failed at 13")]  # the hook sees the failed chunk, then the loop stops
    np.testing.assert_array_equal(np.concatenate([r[0] for r in lp.recs]), [2, 4, 6, 8, 10, 12])


def test_hooks_shorten_chunks_and_stop():
    def chunk_len(done, m):
        return min(m, 3)

    def on_chunk(solver, carry, rec, done, error):
        return solver, carry, done >= 6

    lp = run_chunks(Toy(), Carry(0, 0.0), n_out=12, n_inner=1, per_chunk=4, chunk_len=chunk_len, on_chunk=on_chunk)
    assert lp.stopped and lp.done == 6 and [len(r[0]) for r in lp.recs] == [3, 3]


def test_gives_up_on_a_list_that_keeps_overflowing():
    @dataclasses.dataclass
    class Stuck(Toy):
        def reallocate(self, start, new):
            return self, start

    with pytest.raises(SimulationError, match="keeps overflowing"):
        run_chunks(Stuck(capacity=5), Carry(0, 0.0), n_out=12, n_inner=2, per_chunk=4)


def test_every_chunk_runs_one_program_of_fixed_capacity():
    """Chunks of 4, 4, 4 and a last one of 2 records (and chunks cut short by
    a hook) all run the program compiled for the capacity; the padding
    records are cut off."""
    toy = Toy()
    lp = run_chunks(toy, Carry(0, 0.0), n_out=14, n_inner=2, per_chunk=4, capacity=chunk_capacity(2, 20),
                    chunk_len=lambda done, m: min(m, 3) if done == 4 else m)
    assert chunk_capacity(2, 20) == 10 and chunk_capacity(50, 20) == 1
    assert toy.capacities == {10} and [c[1] for c in toy.calls] == [4, 3, 4, 3]
    np.testing.assert_array_equal(np.concatenate([r[0] for r in lp.recs]), 2 * np.arange(1, 15))


def test_active_blocks_equal_a_scan_of_that_length():
    """block_scan with ``n_active`` blocks of a capacity runs exactly the
    steps of a scan of ``n_active`` blocks: the same carry and records, bit
    for bit, and zeros after them."""
    import jax
    import jax.numpy as jnp

    def step(c):
        c = c * 1.000001 + jnp.sin(c)
        return c, c.sum()

    def record(c, outs):
        return c.sum() + outs[-1], jnp.max(outs)

    x0 = jnp.linspace(0.1, 1.0, 7)
    c_ref, r_ref = block_scan(step, record, x0, 3, 5)
    c, r = jax.jit(lambda x, k: block_scan(step, record, x, 8, 5, n_active=k))(x0, jnp.int32(3))
    np.testing.assert_array_equal(np.asarray(c), np.asarray(c_ref))
    for a, b in zip(r, r_ref):
        np.testing.assert_array_equal(np.asarray(a)[:3], np.asarray(b))
        assert np.all(np.asarray(a)[3:] == 0)
