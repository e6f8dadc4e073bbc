"""Updated-Lagrangian SPH (jaxsph/solvers/ulsph.py; theory §7, thesis §3.2, §5)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import builder
from jaxsph.materials import Fluid, LinearPolynomial, Material
from jaxsph.materials.eos import IdealGas
from jaxsph.solvers import ulsph
from jaxsph.time.ul_driver import run_ul

from riemann import sample as riemann_sample, star as riemann_star


def _swegle(eps, steps=300):
    """The set-up of tests/test_swegle.py for UL-SPH: 2-D, 20 x 20 particles,
    linear polynomial EOS about the stretched state (relative volume 1.05),
    two fixed boundary rows, 1e-10 cm/µs on the centre particle, no
    viscosity, h = 1.3 spacing (fixed h)."""
    K, rho0, dx, n, rv = 1.385, 8.924, 0.01, 20, 1.05
    mu0 = 1.0 / rv - 1.0
    z = jnp.zeros(())
    eos = LinearPolynomial(C0=jnp.asarray(K * mu0), C1=jnp.asarray(K / rv), C2=z, C3=z, C4=z, C5=z, C6=z)
    mat = Material(rho0=jnp.asarray(rho0 / rv), eos=eos, strength=Fluid(), name="fluid")
    X = builder.lattice_block([0, 0], [n * dx, n * dx], dx, 2)
    ij = np.round(X / dx - 0.5).astype(int)
    edge = (ij.min(1) < 2) | (ij.max(1) > n - 3)
    centre = int(np.argmin(np.linalg.norm(X - n * dx / 2 - dx / 2, axis=1)))
    v = np.zeros_like(X)
    v[centre, 0] = 1e-10
    stress = ulsph.MonaghanRepulsion(epsilon=jnp.asarray(eps)) if eps > 0 else None
    sim = ulsph.build(X, dx, (mat,), velocity=v, alpha=0.0, beta=0.0, fixed=edge, stress=stress, variable_h=False)
    m = float(jnp.sum(sim.geom.mass))
    v0 = np.sqrt(float(sim.geom.mass[centre]) * 1e-20 / m)
    _, rec = ulsph.advance(sim.carry, sim.params, sim.geom, sim.static, steps // 20, 20)
    return np.sqrt(2 * np.asarray(rec[1][:, 0]) / m) / v0


def test_swegle_ul_unstable_in_tension_mrf_reduces_growth():
    """Thesis §5.1.2–5.1.4: plain UL-SPH is unstable in tension — the total
    velocity sqrt(2 KE/m) grows by orders of magnitude (measured 10^5.9 in
    180 steps, 10^9.5 at saturation); Monaghan's repulsive force (ε = 0.2,
    n = 4) slows the growth (measured 10^2.8 at 180 steps) but, as the thesis
    found, does not remove it in this test (ε = 0.5, 1, 2 grew as fast or
    faster: README, *UL-SPH*).  Tolerances: plain > 10^4 at 180 steps; MRF
    at least 100x below plain there."""
    plain = _swegle(0.0, 180)
    mrf = _swegle(0.2, 180)
    assert plain[-1] > 1e4
    assert mrf[-1] < 1e-2 * plain[-1]
    assert np.all(np.isfinite(mrf))


def test_swegle_ul_stable_in_compression():
    """The same test at relative volume 0.999 (compression) stays bounded
    (thesis §3.3.1: the cubic spline at h = 1.3 Δx is stable in compression);
    tolerance: total velocity below 1.5 v0 over 300 steps (measured 0.88).
    This is the regression test for the leapfrog's continuity with v^{n+½}:
    with v^n it grew 10^3."""
    K, rho0, dx, n, rv = 1.385, 8.924, 0.01, 20, 0.999
    mu0 = 1.0 / rv - 1.0
    z = jnp.zeros(())
    eos = LinearPolynomial(C0=jnp.asarray(K * mu0), C1=jnp.asarray(K / rv), C2=z, C3=z, C4=z, C5=z, C6=z)
    mat = Material(rho0=jnp.asarray(rho0 / rv), eos=eos, strength=Fluid(), name="fluid")
    X = builder.lattice_block([0, 0], [n * dx, n * dx], dx, 2)
    ij = np.round(X / dx - 0.5).astype(int)
    edge = (ij.min(1) < 2) | (ij.max(1) > n - 3)
    centre = int(np.argmin(np.linalg.norm(X - n * dx / 2 - dx / 2, axis=1)))
    v = np.zeros_like(X)
    v[centre, 0] = 1e-10
    sim = ulsph.build(X, dx, (mat,), velocity=v, alpha=0.0, beta=0.0, fixed=edge, variable_h=False)
    m = float(jnp.sum(sim.geom.mass))
    v0 = np.sqrt(float(sim.geom.mass[centre]) * 1e-20 / m)
    _, rec = ulsph.advance(sim.carry, sim.params, sim.geom, sim.static, 15, 20)
    vt = np.sqrt(2 * np.asarray(rec[1][:, 0]) / m) / v0
    assert vt.max() < 1.5 and vt[-1] > 0.1


def _sod(dtype=jnp.float64, dxl=0.0025):
    """Sod (1978) tube, γ = 1.4: (ρ, p) = (1, 1) | (0.125, 0.1) at rest,
    equal-mass particles (spacing ratio 8), the jump smoothed over half a
    right-hand spacing (tanh), free ends far away (x = ±1), α = 1, β = 2,
    CFL 0.15; t = 0.2."""
    g = 1.4
    mat = Material(rho0=jnp.asarray(1.0, dtype), eos=IdealGas(gamma=jnp.asarray(g, dtype), E0=jnp.asarray(2.5, dtype)),
                   strength=Fluid(), name="gas")
    w = 0.5 * 8 * dxl
    xs = np.linspace(-1, 1, 200001)
    prof = lambda a, b: b + (a - b) / (1 + np.exp(np.clip(xs / w, -50, 50)))  # noqa: E731
    rs = prof(1.0, 0.125)
    cm = np.concatenate([[0], np.cumsum(0.5 * (rs[1:] + rs[:-1]) * np.diff(xs))])
    m = dxl
    n = int(round(cm[-1] / m))
    X = np.interp((np.arange(n) + 0.5) * m, cm, xs)[:, None]
    rho = np.interp(X[:, 0], xs, rs)
    p = np.interp(X[:, 0], xs, prof(1.0, 0.1))
    sim = ulsph.build(X, m / rho, (mat,), rho=rho, E=p / rho / (g - 1), alpha=1.0, beta=2.0, cfl=0.15, dtype=dtype)
    return run_ul(sim, 0.2, 0.02)


def test_sod_against_exact_riemann_and_conservation():
    """Sod tube against the exact Riemann solution (Toro 2009 ch. 4,
    tests/riemann.py) at t = 0.2: the mean density, velocity and pressure on
    the star plateaus (ξ = x/t in [0.0, 0.6] left of the contact, [1.05, 1.65]
    right of it) within 5 % (measured ≤ 4 %: left ρ 0.410 vs 0.426, p 0.291
    vs 0.303; windows chosen off the contact dip).  Conservation: momentum (internal forces only) stays below
    1e-12 of the momentum scale Σ m |v|; total energy (kinetic + internal)
    within 0.1 % (measured 1.7e-4: the time-centring of p dV); mass is fixed
    per particle, and the continuity density agrees with the summation
    density Σ m_j W_ij inside the left plateau within 5 % (measured 3.7 %: the
    summation is the smoother estimate near the contact)."""
    res = _sod()
    st = res.sim.state
    x = np.asarray(st.x[:, 0])
    xi = x / float(st.t)
    ex = riemann_sample(xi, 1.0, 0.0, 1.0, 0.125, 0.0, 0.1, 1.4)
    for lo, hi in ((0.0, 0.6), (1.05, 1.65)):
        sel = (xi > lo) & (xi < hi)
        assert sel.sum() > 10
        for sim_v, ex_v in zip((np.asarray(st.rho), np.asarray(st.v[:, 0]), np.asarray(st.p)), ex):
            assert np.mean(sim_v[sel]) == pytest.approx(np.mean(ex_v[sel]), rel=0.05)
    scale = float(np.sum(np.asarray(res.sim.geom.mass) * np.abs(np.asarray(st.v[:, 0]))))
    assert np.max(np.abs(res.momentum)) < 1e-12 * scale
    assert np.max(np.abs(res.energy_error)) < 1e-3
    # summation density in the left plateau from the final positions
    h = np.asarray(st.h)
    k = res.sim.params.kernel
    sel = np.nonzero((xi > 0.3) & (xi < 0.7))[0]
    dx = x[sel, None] - x[None, :]
    Wsum = np.asarray(k.w(jnp.abs(jnp.asarray(dx)), 0.5 * (h[sel, None] + h[None, :])))
    rho_sum = (Wsum * np.asarray(res.sim.geom.mass)[None]).sum(1)
    assert np.mean(rho_sum) == pytest.approx(np.mean(np.asarray(st.rho)[sel]), rel=0.05)


def test_corrected_gradient_exact_for_linear_field_and_conserves_momentum():
    """CorrectedGradient (Randles & Libersky 1996; Bonet & Lok 1999): on a
    jittered 2-D particle set, Σ_j V_j (f_j - f_i) L_i ∇W_ij recovers the
    gradient of f = 3x - 2y at every interior particle to 1e-10; the
    symmetrised pair gradient keeps the pair force antisymmetric, so the
    total force Σ m a vanishes to 1e-12 of Σ m |a| with a pressure field."""
    rng = np.random.default_rng(0)
    dx, n = 0.1, 12
    X = builder.lattice_block([0, 0], [n * dx, n * dx], dx, 2) + rng.uniform(-0.15, 0.15, (n * n, 2)) * dx
    z = jnp.zeros(())
    eos = LinearPolynomial(C0=z, C1=jnp.asarray(1.0), C2=z, C3=z, C4=z, C5=z, C6=z)
    mat = Material(rho0=jnp.asarray(1.0), eos=eos, strength=Fluid(), name="f")
    rho = 1.0 + 0.1 * np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1])
    sim = ulsph.build(X, dx, (mat,), rho=rho, gradient=ulsph.CorrectedGradient(), variable_h=False)
    st, nl, geom = sim.state, sim.carry.nl, sim.geom
    xe = np.asarray(st.x)
    j = np.asarray(nl.idx)
    valid = np.asarray(nl.valid)
    dxp = jnp.where(nl.valid[..., None], st.x[:, None] - st.x[nl.idx], 0.0)
    gW = sim.params.kernel.grad(dxp, st.h[:, None]) * nl.valid[..., None].astype(dxp.dtype)
    V = geom.mass / st.rho
    M = jnp.einsum("nc,nca,ncb->nab", V[nl.idx], gW, -dxp)
    from jaxsph.sph.linalg import safe_inverse
    Lg = jnp.einsum("nab,ncb->nca", safe_inverse(M), gW)
    f = 3 * xe[:, 0] - 2 * xe[:, 1]
    grad = np.einsum("nc,nc,nca->na", np.asarray(V)[j] * valid, f[j] - f[:, None], np.asarray(Lg))
    interior = np.all((X > 3 * dx) & (X < (n - 3) * dx), axis=1)
    assert np.allclose(grad[interior], [3.0, -2.0], atol=1e-10)
    r = ulsph.rates(st, nl, sim.params, geom, sim.static)
    fa = np.asarray(geom.mass)[:, None] * np.asarray(r.accel)
    assert np.max(np.abs(fa.sum(0))) < 1e-12 * np.abs(fa).sum()


def test_sod_float32():
    """The Sod tube in float32 (coarser, 0.005 spacing): the state stays
    float32, the star-plateau pressure left of the contact within 6 % of the
    exact one, total energy within 0.5 % (float32 round-off over ~250
    steps)."""
    res = _sod(jnp.float32, dxl=0.005)
    st = res.sim.state
    assert st.p.dtype == jnp.float32 and st.x.dtype == jnp.float32
    x = np.asarray(st.x[:, 0], float)
    xi = x / float(st.t)
    sel = (xi > 0.0) & (xi < 0.6)
    ps = riemann_star(1.0, 0.0, 1.0, 0.125, 0.0, 0.1, 1.4)[0]
    assert np.mean(np.asarray(st.p, float)[sel]) == pytest.approx(ps, rel=0.06)
    assert np.max(np.abs(res.energy_error)) < 5e-3
