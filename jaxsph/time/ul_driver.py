"""Python driver of the updated-Lagrangian SPH solver (:mod:`jaxsph.solvers.ulsph`).

As :mod:`jaxsph.time.driver` does for TL-SPH: the jitted
:func:`~jaxsph.solvers.ulsph.advance` runs chunk by chunk in the one chunk
loop (:func:`jaxsph.time.loop.run_chunks`, with :class:`ULSolver`); after a chunk
whose neighbour list overflowed the driver grows the capacity (partners, or
the hash-bucket size) and **re-runs the chunk** from its saved start, so no
pair is dropped; the first failed check (CFL, non-finite field) stops the
run with :class:`~jaxsph.time.loop.SimulationError`.
"""

from __future__ import annotations

import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from ..solvers import ulsph
from .loop import SimulationError, chunk_capacity, chunk_plan, first_failed_step, grown, run_chunks

__all__ = ["ULResult", "ULSolver", "run_ul"]


@dataclasses.dataclass
class ULResult:
    """Time histories: ``time [T]`` µs, ``energy [T, 3]`` (kinetic, internal,
    artificial-stress work; Mbar·cm³), ``momentum [T, d]``, ``p_max [T]``
    (Mbar) and ``x_p_max [T, d]`` (cm, where it is); the final simulation."""

    time: np.ndarray
    energy: np.ndarray
    momentum: np.ndarray
    p_max: np.ndarray
    x_p_max: np.ndarray
    sim: ulsph.ULSimulation
    steps: int
    wall_s: float
    jit_s: float
    n_reallocs: int
    initial_energy: float

    @property
    def energy_error(self) -> np.ndarray:
        """``(total - total at t=0) / total at t=0`` per record."""
        return (self.energy.sum(1) - self.initial_energy) / abs(self.initial_energy)


@dataclasses.dataclass
class ULSolver:
    """UL-SPH for the chunk loop (:class:`jaxsph.time.loop.Solver`): the
    jitted :func:`~jaxsph.solvers.ulsph.advance`, the neighbour list the list
    that overflows."""

    sim: ulsph.ULSimulation
    max_reallocs = 20
    overflow_message = "neighbour list keeps overflowing; particles are clustering"
    record_axis = 0

    def advance(self, carry, n_outer, n_inner, capacity):
        s = self.sim
        return ulsph.advance(carry, s.params, s.geom, s.static, capacity, n_inner, jnp.asarray(n_outer, jnp.int32))

    def overflowed(self, carry) -> bool:
        return bool(carry.nl.overflow)

    def reallocate(self, start: ulsph.ULCarry, new: ulsph.ULCarry):
        """Grow the capacity that overflowed (:func:`jaxsph.time.loop.grown`)
        and rebuild the list at ``start``."""
        sim, st = self.sim, self.sim.static
        cap, cell = grown(st.capacity, st.cell_capacity, new.nl.max_count)
        st = dataclasses.replace(st, capacity=cap, cell_capacity=cell)
        nl, r = ulsph.build_neighbours_jit(start.state.x, start.state.h, sim.params.kernel, sim.geom, st)
        carry = ulsph.ULCarry(state=start.state, nl=nl, r_build=r, errors=start.errors, step=start.step)
        return dataclasses.replace(self, sim=dataclasses.replace(sim, static=st)), carry

    def first_failure(self, start, new):
        err, dt = new.errors, self.sim.dt
        bad = first_failed_step(err)
        if bad < 0:
            return bad, None
        if int(err.nan_step) == bad:
            return bad, (f"non-finite {ulsph.UL_FIELDS[int(err.nan_field)]} at particle {int(err.nan_particle)},"
                         f" step {bad}, t = {(bad + 1) * dt:.4g} us")
        return bad, (f"CFL violated at particle {int(err.cfl_particle)}, step {bad}, t = {(bad + 1) * dt:.4g}"
                     f" us: dt = {dt:.4g} us is {float(err.cfl_ratio):.2f} x the stable step")


def run_ul(sim: ulsph.ULSimulation, t_end: float, output_dt: float | None = None, *, chunk_steps: int = 2000):
    """Run to ``t_end`` (µs), a record every ``output_dt``; returns
    :class:`ULResult`, or raises :class:`SimulationError` on a failed check."""
    n_inner, n_out, per_chunk = chunk_plan(sim.dt, t_end, output_dt, chunk_steps)
    st0 = sim.carry.state
    ke0 = 0.5 * float(np.sum(np.asarray(sim.geom.mass)[:, None] * np.asarray(st0.v) ** 2))
    e0 = float(np.sum(np.asarray(ulsph.energies(st0, ke0, sim.geom))))
    t0 = time.perf_counter()
    lp = run_chunks(ULSolver(sim), sim.carry, n_out, n_inner, per_chunk, capacity=chunk_capacity(n_inner, chunk_steps))
    cat = lambda k: np.concatenate([r[k] for r in lp.recs])  # noqa: E731
    sim = dataclasses.replace(lp.solver.sim, carry=lp.carry)
    res = ULResult(time=cat(0), energy=cat(1), momentum=cat(2), p_max=cat(3), x_p_max=cat(4), sim=sim,
                   steps=int(lp.carry.step), wall_s=time.perf_counter() - t0, jit_s=lp.jit_s, n_reallocs=lp.reallocs,
                   initial_energy=e0)
    if lp.error:
        raise SimulationError(lp.error)
    return res
