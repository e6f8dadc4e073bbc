"""Swegle tension-instability test (thesis §5.1.2, theory §8).

2-D fluid block with a linear polynomial EOS, uniform initial relative volume
(1.05 and 1.01 tension, 0.999 compression) held by fixed boundary rows, no
viscosity, a 1e-9 km/s perturbation on the centre particle.  Eulerian SPH
is unstable in tension (the "total velocity" sqrt(2 KE / m) grows by orders
of magnitude); TL-SPH is not: with energy conserved, the perturbation's
kinetic energy can only be exchanged with elastic energy, so the total
velocity stays bounded by its initial value (tolerance 1.5x for the
leapfrog's half-step kinetic energy).

Two set-ups: the thesis' (fixed boundary rows, uncorrected gradients — with
the correction, a uniform stress is not an equilibrium next to the fixed
rows because ``L_j`` differs there), and jaxsph's default corrected scheme
with mirror symmetry planes on all four sides (an unbounded uniform state).
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder
from jaxsph.materials import LinearPolynomial
from jaxsph.time.scan import advance
from jaxsph.materials import Material
from jaxsph.materials import Fluid


@pytest.mark.parametrize("setup", ["thesis", "corrected"])
@pytest.mark.parametrize("rel_volume", [1.05, 1.01, 0.999])
def test_tlsph_stable_in_tension(rel_volume, setup):
    K, rho0, dx, n = 1.385, 8.924, 0.01, 20
    # pre-stressed state at J_material = rel_volume, linearised about it
    mu0 = 1.0 / rel_volume - 1.0
    z = jnp.zeros(())
    eos = LinearPolynomial(C0=jnp.asarray(K * mu0), C1=jnp.asarray(K / rel_volume), C2=z, C3=z, C4=z, C5=z, C6=z)
    mat = Material(rho0=jnp.asarray(rho0 / rel_volume), eos=eos, strength=Fluid(), name="fluid")
    X = builder.lattice_block([0, 0], [n * dx, n * dx], dx, 2)
    ij = np.round(X / dx - 0.5).astype(int)
    edge = np.nonzero((ij.min(1) < 2) | (ij.max(1) > n - 3))[0]
    from jaxsph.sph.ghosts import SymmetryPlane
    if setup == "thesis":
        kw = dict(numerics=builder.Numerics(q1=0.0, q2=0.0, correction=False),
                  velocity_bcs=[(edge, 0, 0.0), (edge, 1, 0.0)])
    else:
        kw = dict(numerics=builder.Numerics(q1=0.0, q2=0.0),
                  symmetry_planes=[SymmetryPlane(a, w) for a in (0, 1) for w in (0.0, n * dx)])
    sim = builder.assemble([builder.Body("b", X, dx, 0)], (mat,), dim=2, particle_contact=False, **kw)
    centre = int(np.argmin(np.linalg.norm(X - n * dx / 2 - dx / 2, axis=1)))
    st = sim.state
    st = type(st)(**{**st.__dict__, "v": st.v.at[centre, 0].set(1e-10),
                     "p": jnp.full_like(st.p, K * mu0)})
    carry = type(sim.carry)(state=st, clist=sim.carry.clist, errors=sim.carry.errors, step=sim.carry.step)
    m = float(jnp.sum(sim.geom.mass))
    v0 = np.sqrt(float(sim.geom.mass[centre]) * 1e-20 / m)
    _, rec = advance(carry, sim.params, sim.geom, sim.static, 100, 20)  # 2000 steps, ~40 transit times
    ke = rec[2][:, 0]
    vtot = np.sqrt(2 * np.asarray(ke) / m)
    assert np.all(np.isfinite(vtot))
    assert vtot.max() < 1.5 * v0
    assert vtot[-1] > 0.1 * v0  # the perturbation is still there (not damped away)
